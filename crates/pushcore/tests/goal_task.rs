//! A goal task behind the robot layer (model §12, §15): `Robot` with a goal on the built-in
//! plant reaches it through face changes on the T and the square, its transits never touch
//! the slider, a goal outside the workspace is refused, a NaN measurement is a safe stop.

use pushcore::controller::Controller;
use pushcore::mpc::{Mpc, MpcSettings};
use pushcore::nalgebra::Vector3;
use pushcore::robot::{Phase, Robot, RobotSettings};
use pushcore::sim::{GoalStart, Sim, SimSettings, Trace};
use pushcore::task::{GoalTask, Task};
use pushcore::{Model, Outline, PusherKind, PusherParams, SliderParams, Track};

const TRANSIT: u8 = 7;
const PUSH: u8 = 8;
const DONE: u8 = 9;

fn model(slider: SliderParams) -> Model {
    Model::new(slider, PusherParams { mu_p: 0.3, ..Default::default() }).unwrap()
}

/// A controller the goal task does not run (the robot layer needs one for its model).
fn controller(m: Model) -> Controller {
    Controller::Fom(Mpc::new(m, Track::paper(), MpcSettings::default_for(PusherKind::Point)).unwrap())
}

fn square() -> SliderParams {
    SliderParams::polygon(&Outline::rectangle(0.09, 0.09).unwrap(), 0).unwrap()
}

fn goal_run(slider: SliderParams, start: GoalStart, goal: GoalTask) -> Trace {
    let m = model(slider);
    let mut s = SimSettings { duration: 60.0, rate: 250.0, ..Default::default() };
    s.plant.slider = slider;
    s.plant.pusher = *m.pusher();
    Sim::with_goal(controller(m), goal, start, s).unwrap().run().unwrap()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

/// Reached, within the tolerances, through at least two face changes, with no transit row in
/// contact once the finger has left the face (the first rows of a transit back off it).
fn check_reached(name: &str, tr: &Trace, goal: &GoalTask) {
    let k = tr.goal_reached.unwrap_or_else(|| panic!("{name}: not reached in {} s", tr.t.last().unwrap()));
    assert_eq!(k + 1, tr.len(), "{name}: the run ends at the goal");
    let x = &tr.x[4 * k..4 * k + 4];
    let g = goal.goal;
    assert!((x[0] - g[0]).hypot(x[1] - g[1]) <= goal.tolerance[0], "{name}: {x:?}");
    assert!(wrap(x[2] - g[2]).abs() <= goal.tolerance[1], "{name}: {x:?}");
    assert_eq!(tr.phase[k], DONE);
    let changes = tr.phase.windows(2).filter(|w| w[0] == PUSH && w[1] == TRANSIT).count();
    assert!(changes >= 2, "{name}: {changes} face changes");
    // A transit row is touching when the plant's contact after its period is not -1. The
    // rows of a transit that follow a separated transit row touch nothing.
    let touched: Vec<usize> = (1..tr.len())
        .filter(|&i| tr.phase[i] == TRANSIT && tr.phase[i - 1] == TRANSIT && tr.contact[i - 1] == -1)
        .filter(|&i| tr.contact[i] != -1)
        .collect();
    assert!(touched.is_empty(), "{name}: transit rows in contact after leaving the slider: {touched:?}");
    let transit_rows = tr.phase.iter().filter(|&&p| p == TRANSIT).count();
    let separated = (0..tr.len()).filter(|&i| tr.phase[i] == TRANSIT && tr.contact[i] == -1).count();
    assert!(separated * 10 >= transit_rows * 9, "{name}: {separated} of {transit_rows} transit rows separated");
    // Every command within the robot layer's limits.
    let rs = RobotSettings::default();
    for i in 0..tr.len() {
        let v = &tr.command[3 * i..3 * i + 3];
        assert!(v[0].hypot(v[1]) <= rs.speed_limit * (1.0 + 1e-12), "{name}: row {i} {v:?}");
    }
}

#[test]
fn the_tee_upside_down_is_pushed_to_its_goal_through_face_changes() {
    let goal = GoalTask::new([0.0, 0.0, 0.0]);
    let start = GoalStart { slider: [0.08, -0.05, std::f64::consts::PI], pusher: None, face: 0 };
    let tr = goal_run(SliderParams::tee(0), start, goal);
    check_reached("tee", &tr, &goal);
}

#[test]
fn the_square_turned_and_away_is_pushed_to_its_goal_from_a_finger_off_the_slider() {
    let goal = GoalTask { tolerance: [0.002, 0.035], ..GoalTask::new([0.05, 0.02, 0.3]) };
    let start = GoalStart { slider: [-0.08, 0.1, 0.3 + 3.0], pusher: Some([0.1, 0.2]), face: 0 };
    let tr = goal_run(square(), start, goal);
    check_reached("square", &tr, &goal);
}

#[test]
fn a_goal_outside_the_workspace_is_refused() {
    let m = model(SliderParams::tee(0));
    let ws = Some([-0.2, -0.2, 0.2, 0.2]);
    for g in [[0.5, 0.0, 0.0], [-0.18, 0.0, 0.0]] {
        let task = Task::Goal(GoalTask { workspace: ws, ..GoalTask::new(g) });
        let err = Robot::with_task(controller(m), RobotSettings::default(), &task).unwrap_err();
        assert!(err.to_string().contains("outside the workspace"), "{err}");
    }
    let line = Model::new(SliderParams::tee(0), PusherParams { kind: PusherKind::Line, ..Default::default() });
    let line =
        Controller::Fom(Mpc::new(line.unwrap(), Track::paper(), MpcSettings::default_for(PusherKind::Line)).unwrap());
    let err = Robot::with_task(line, RobotSettings::default(), &Task::Goal(GoalTask::default())).unwrap_err();
    assert!(err.to_string().contains("point pusher"), "{err}");
    // The rectangle: the built-in plant touches only its pushed face.
    let rect = Model::paper(PusherKind::Point);
    let s = SimSettings::default();
    let e = Sim::with_goal(controller(rect), GoalTask::default(), GoalStart::default(), s).unwrap_err();
    assert!(e.to_string().contains("polygon"), "{e}");
}

#[test]
fn a_nan_measurement_holds_then_stops_and_a_track_task_is_the_controllers() {
    let m = model(SliderParams::tee(0));
    let task = Task::Goal(GoalTask::new([0.1, 0.0, 0.0]));
    let mut r = Robot::with_task(controller(m), RobotSettings::default(), &task).unwrap();
    let slider = Vector3::new(0.0, 0.0, 0.0);
    let pusher = Vector3::new(-0.2, 0.1, 0.0);
    let mut out = r.step(0.0, &slider, &pusher);
    assert!(out.goal.unwrap().planned && out.phase == Phase::Transit, "{out:?}");
    for k in 1..20 {
        out = r.step(k as f64 * 0.004, &slider, &pusher);
        assert_eq!(out.goal.unwrap().planned, k % 13 == 0, "step {k}");
    }
    let before = out.command;
    assert!(before.norm() > 0.01, "{before}");
    let nan = Vector3::new(f64::NAN, 0.0, 0.0);
    out = r.step(0.1, &nan, &pusher);
    assert_eq!((out.phase, out.command, out.goal), (Phase::BadMeasurement, before, None));
    for k in 0..100 {
        out = r.step(0.1 + k as f64 * 0.004, &nan, &pusher);
    }
    assert_eq!(out.command.norm(), 0.0);
    // Back to the track it was built for; another track is refused.
    r.set_task(&Task::Track(Track::paper())).unwrap();
    assert!(r.goal_task().is_none());
    assert!(r.set_task(&Task::Track(Track::Line { speed: 0.05, heading: 0.0 })).is_err());
}

/// The pushes driven by the sticking MPC on their faces (`push_tracker = mpc`): the same goals
/// are reached, and the MPC drove part of every push phase (the trace's solver status is set
/// on its rows only).
#[test]
fn pushes_tracked_by_the_mpc_reach_the_goals() {
    let cases = [
        ("tee", SliderParams::tee(0), [0.08, -0.05, std::f64::consts::PI], [0.0, 0.0, 0.0]),
        ("square", square(), [-0.08, 0.1, 3.3], [0.05, 0.02, 0.3]),
    ];
    for (name, slider, start, g) in cases {
        let goal = GoalTask { push_tracker: pushcore::task::PushTracker::Mpc, ..GoalTask::new(g) };
        let tr = goal_run(slider, GoalStart { slider: start, pusher: None, face: 0 }, goal);
        check_reached(name, &tr, &goal);
        let push_rows = tr.phase.iter().filter(|&&p| p == PUSH).count();
        let mpc_rows = (0..tr.len()).filter(|&i| tr.phase[i] == PUSH && tr.qp_solves[i] > 0).count();
        assert!(mpc_rows * 10 >= push_rows, "{name}: the MPC drove {mpc_rows} of {push_rows} push rows");
    }
}

/// The planner beside the loop ([`Robot::plan_beside`]): its replies come `delay` control
/// steps after the requests (as from a thread), and the T still reaches its goal; a reply
/// for another goal is refused.
#[test]
fn a_planner_beside_the_loop_reaches_the_goal_with_late_replies() {
    use pushcore::robot::{PlanReply, PlanRequest};
    use pushcore::{Plant, PlantSettings};
    let slider = SliderParams::tee(0);
    let m = model(slider);
    let task = Task::Goal(GoalTask::new([0.0, 0.0, 0.0]));
    for delay in [1usize, 3, 12, 30] {
        let mut robot = Robot::with_task(controller(m), RobotSettings::default(), &task).unwrap();
        let (mut planner, goal) = robot.plan_beside().unwrap();
        let start = pushcore::nalgebra::Vector4::new(0.08, -0.05, std::f64::consts::PI, 0.0);
        let mut plant =
            Plant::new(PlantSettings { slider, pusher: *m.pusher(), ..Default::default() }, &start).unwrap();
        let dt = RobotSettings::default().period;
        let mut queue: std::collections::VecDeque<(usize, PlanReply)> = Default::default();
        let (mut requests, mut reached) = (0, None);
        for k in 0..15000 {
            while queue.front().is_some_and(|(due, _)| *due <= k) {
                let (_, reply) = queue.pop_front().unwrap();
                assert!(robot.offer_plan(&reply));
            }
            let (s, f) = (plant.slider_pose(), plant.pusher_pose());
            let out = robot.step(k as f64 * dt, &s, &f);
            if let Some(req) = robot.take_plan_request() {
                assert_eq!(req.goal, goal);
                requests += 1;
                queue.push_back((k + delay, PlanReply::compute(&mut planner, req)));
            }
            if out.goal.is_some_and(|g| g.reached) {
                reached = Some(k);
                break;
            }
            plant.step(&Vector3::new(out.command[0], out.command[1], 0.0), dt).unwrap();
        }
        let k = reached.unwrap_or_else(|| panic!("delay {delay}: not reached"));
        assert!(requests > 10 && requests <= k / 13 + 2, "delay {delay}: {requests} requests in {k} steps");
        let stale = PlanRequest { goal: goal + 1, pose: [0.0; 3], finger: [0.0; 2], t: 0.0 };
        assert!(!robot.offer_plan(&PlanReply::compute(&mut planner, stale)), "a reply for another goal");
    }
}
