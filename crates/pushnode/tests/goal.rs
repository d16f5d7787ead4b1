//! A goal message through the node's step (docs/node.md, "Goals"): the built-in plant pushed
//! by the node's own step, without the transport or the clock. A goal outside the workspace
//! or malformed changes nothing; a goal switches the phases to transit and push; a clear
//! goes back to the track, acquired again where the slider is.

use pushcore::controller::{ControllerKind, ControllerSpec};
use pushcore::nalgebra::Vector3;
use pushcore::robot::{Robot, RobotSettings};
use pushcore::task::GoalTask;
use pushcore::{nominal, Plant, PlantSettings, SliderParams, Track};
use pushnode::config::DEFAULT_WORKSPACE;
use pushnode::runtime::{Incoming, Node, WatchdogSettings, PHASE_NAMES};
use pushnode::wire::{Goal, Measurement, GOAL_CLEAR, GOAL_SET, PUSHER_VALID, SLIDER_VALID};

const P: f64 = 0.004;

struct Run {
    node: Node,
    plant: Plant,
    k: u32,
}

impl Run {
    fn new() -> Self {
        let spec = ControllerSpec { kind: ControllerKind::Fom, slider: SliderParams::tee(0), ..Default::default() };
        let (ctrl, _) = spec.build().expect("fom builds for the tee");
        let robot = Robot::new(ctrl, RobotSettings { period: P, ..Default::default() }).expect("robot");
        let track = Track::paper().prepared().expect("track");
        let model = *robot.model();
        let node = Node::new(robot, track.clone(), P, f64::INFINITY, WatchdogSettings::default());
        let (x0, _) = nominal(&model, &track, 0.0);
        let settings = PlantSettings { slider: spec.slider, pusher: spec.pusher, ..Default::default() };
        let plant = Plant::new(settings, &x0).expect("plant");
        Self { node, plant, k: 0 }
    }

    /// One period: measure the plant, step the node, apply its command. Returns the phase.
    fn step(&mut self) -> u32 {
        self.k += 1;
        let now = 10.0 + f64::from(self.k) * P;
        let (s, p) = (self.plant.slider_pose(), self.plant.pusher_pose());
        let m = Measurement {
            seq: self.k,
            stamp: now,
            slider: [s[0], s[1], s[2]],
            pusher: [p[0], p[1], p[2]],
            flags: SLIDER_VALID | PUSHER_VALID,
        };
        let r = self.node.step(now, Some(Incoming { m, arrival: now }));
        let v = r.command.velocity;
        assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
        self.plant.step(&Vector3::new(v[0], v[1], v[2]), P).expect("plant step");
        r.command.phase
    }

    /// A goal message as it comes off the wire.
    fn send(&mut self, g: Goal) -> Result<Option<GoalTask>, String> {
        let msg = Goal::decode(&g.encode()).expect("a goal message decodes");
        let template = GoalTask { workspace: Some(DEFAULT_WORKSPACE), ..Default::default() };
        self.node.apply_goal(&msg, &template)
    }

    fn slider(&self) -> [f64; 3] {
        let s = self.plant.slider_pose();
        [s[0], s[1], s[2]]
    }
}

#[test]
fn a_goal_message_switches_to_transit_and_push_and_a_clear_goes_back() {
    let mut run = Run::new();
    for _ in 0..50 {
        assert!(run.step() <= 1, "tracking");
    }

    // Refused, with a reason, and the node keeps tracking.
    let far = Goal { seq: 1, goal: [2.0, 0.0, 0.0], tolerance: [0.0; 2], action: GOAL_SET };
    let e = run.send(far).unwrap_err();
    assert!(e.contains("outside the workspace"), "{e}");
    let e = run.send(Goal { action: 7, ..far }).unwrap_err();
    assert!(e.contains("unknown action"), "{e}");
    let s = run.slider();
    let bad_tol = Goal { seq: 2, goal: [s[0], s[1], 0.0], tolerance: [f64::NAN, 0.0], action: GOAL_SET };
    assert!(run.send(bad_tol).unwrap_err().contains("tolerance"));
    let nan = Goal { seq: 3, goal: [f64::NAN, 0.0, 0.0], tolerance: [0.0; 2], action: GOAL_SET };
    assert!(run.send(nan).is_err());
    assert!(run.node.goal_task().is_none());
    for _ in 0..10 {
        assert!(run.step() <= 1, "still tracking after refused goals");
    }

    // A goal 3 cm aside, turned 0.4 rad: the pusher leaves the track's face, goes round
    // and pushes.
    let s = run.slider();
    let goal = [s[0] + 0.03, s[1] - 0.02, s[2] + 0.4];
    let t0 = std::time::Instant::now();
    let task = run
        .send(Goal { seq: 4, goal, tolerance: [0.004, 0.05], action: GOAL_SET })
        .expect("accepted")
        .expect("a goal task");
    // Printed with --nocapture: what a goal's arrival costs the loop (its planner's construction).
    println!("goal applied in {:.2} ms", 1e3 * t0.elapsed().as_secs_f64());
    assert_eq!((task.goal, task.tolerance), (goal, [0.004, 0.05]));
    assert!(run.node.goal_task().is_some());
    assert!(run.node.goal_outline().count() >= 8, "the tee's outline");
    let mut seen = [0u32; 10];
    for _ in 0..1500 {
        let ph = run.step() as usize;
        seen[ph.min(9)] += 1;
        if seen[7] > 0 && seen[8] > 0 {
            break;
        }
    }
    let named: Vec<_> = PHASE_NAMES.iter().zip(seen).filter(|(_, c)| *c > 0).collect();
    assert!(seen[7] > 0 || seen[8] > 0, "no goal phase: {named:?}");
    assert!(seen[8] > 0, "never pushed: {named:?}");
    assert_eq!(seen[0] + seen[1], 0, "the track's phases under a goal: {named:?}");

    // Back to the track: acquired again where the slider is.
    let before = run.node.counters.acquisitions;
    assert_eq!(run.send(Goal { seq: 5, goal: [0.0; 3], tolerance: [0.0; 2], action: GOAL_CLEAR }), Ok(None));
    assert!(run.node.goal_task().is_none());
    let ph = run.step();
    assert!(ph <= 1, "tracking again: phase {}", PHASE_NAMES[ph as usize]);
    assert_eq!(run.node.counters.acquisitions, before + 1);
}
