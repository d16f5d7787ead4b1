//! The goal planner (model §15) on the built-in plant: a goal reached through face changes,
//! transits that never touch the slider, bad input refused.

use pushcore::counting::{self, Counting};
use pushcore::goal::{GoalPusher, Phase, PushGeometry, Settings};
use pushcore::nalgebra::{Vector3, Vector4};
use pushcore::{InputError, Plant, PlantSettings, PusherParams, Slider, SliderParams};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The T of Push-T in metres, pushed by a point finger with friction 0.3 (the plant's and the
/// planner's).
fn tee_plant(pose: [f64; 3]) -> (Plant, PushGeometry) {
    let slider = SliderParams::tee(0);
    let c = Slider::new(slider).unwrap().limit_surface().c();
    let pusher = PusherParams { mu_p: 0.3, ..Default::default() };
    let plant = Plant::new(
        PlantSettings { slider, pusher, ..Default::default() },
        &Vector4::new(pose[0], pose[1], pose[2], 0.0),
    )
    .unwrap();
    let geom = PushGeometry::new(slider.vertices.as_slice(), [0.0, 0.0], c, 0.0, 0.3, Settings::default()).unwrap();
    (plant, geom)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

#[test]
fn an_upside_down_start_is_pushed_to_the_goal_through_face_changes() {
    // The T at the goal's place turned by pi: one face cannot turn it that far.
    let (mut plant, geom) = tee_plant([0.0, 0.0, std::f64::consts::PI]);
    let dt = 0.05;
    let mut pusher = GoalPusher::new(geom, [0.0, 0.0, 0.0], dt, None, None, Some(0.0004)).unwrap();
    let mut phases = Vec::new();
    let mut touched_in_transit = Vec::new();
    let mut allocations = 0;
    for k in 0..1200 {
        let (s, f) = (plant.slider_pose(), plant.pusher_pose());
        let (r, n, _) = counting::counted(|| pusher.step([s.x, s.y, s.z], [f.x, f.y]));
        let r = r.unwrap();
        allocations += n;
        phases.push(r.phase);
        if r.phase == Phase::Done {
            break;
        }
        let v = Vector3::new((r.position[0] - f.x) / dt, (r.position[1] - f.y) / dt, 0.0);
        let info = plant.step(&v, dt).unwrap();
        // Past the step that leaves a face, a transit touches nothing.
        if k > 0 && r.phase == Phase::Transit && phases[k - 1] == Phase::Transit && info.contact.in_contact() {
            touched_in_transit.push(k);
        }
    }
    assert_eq!(phases.last(), Some(&Phase::Done), "not done in 60 s");
    let s = plant.slider_pose();
    assert!(s.x.hypot(s.y) < 0.002 && wrap(s.z).abs() < 2f64.to_radians(), "{s}");
    let changes = phases.windows(2).filter(|w| w[1] == Phase::Transit && w[0] != Phase::Transit).count();
    assert!(changes >= 2, "{changes} face changes");
    assert!(touched_in_transit.is_empty(), "transit steps in contact: {touched_in_transit:?}");
    assert_eq!(allocations, 0, "the planner's steps allocated");
    assert_eq!(counting::counted(|| Vec::<u8>::with_capacity(8)).1, 1, "the counter counts");
}

#[test]
fn a_goal_one_arc_away_is_planned_exactly() {
    let (_, geom) = tee_plant([0.0, 0.0, 0.0]);
    let (k, s) = geom.contacts().nth(3).unwrap();
    let xi = geom.twist(k, s);
    let start = Vector3::new(0.1, -0.05, 0.4);
    let q_goal = pushcore::goal::poly::advance(&geom.to_centre(&start), &xi, 0.06);
    let goal = geom.from_centre(&q_goal);
    let l = geom.size();
    let mut pusher = GoalPusher::new(geom, [goal.x, goal.y, goal.z], 0.05, None, None, None).unwrap();
    let finger = [start.x + 0.3, start.y]; // away from the slider: a transit first
    let plan = pusher.plan([start.x, start.y, start.z], finger).unwrap();
    assert!(plan.error < pusher.tolerance(), "{plan:?}");
    assert!(plan.time < 0.06 / l + 3.0, "{plan:?}");
}

#[test]
fn bad_input_is_refused() {
    let (_, geom) = tee_plant([0.0, 0.0, 0.0]);
    let ws = Some([-0.2, -0.2, 0.2, 0.2]);
    let err = GoalPusher::new(geom.clone(), [0.5, 0.0, 0.0], 0.05, ws, None, None).unwrap_err();
    assert!(err.to_string().contains("outside the workspace"), "{err}");
    // The T through the left wall.
    let err = GoalPusher::new(geom.clone(), [-0.18, 0.0, 0.0], 0.05, ws, None, None).unwrap_err();
    assert!(err.to_string().contains("outside the workspace"), "{err}");
    assert!(GoalPusher::new(geom.clone(), [f64::NAN, 0.0, 0.0], 0.05, None, None, None).is_err());
    assert!(GoalPusher::new(geom.clone(), [0.0, 0.0, 0.0], 0.0, None, None, None).is_err());
    assert!(GoalPusher::new(geom.clone(), [0.0, 0.0, 0.0], 0.05, Some([0.0, 0.0, -1.0, 1.0]), None, None).is_err());
    let mut p = GoalPusher::new(geom, [0.0, 0.0, 0.0], 0.05, ws, None, None).unwrap();
    let e = p.step([0.0, f64::INFINITY, 0.0], [0.1, 0.1]).unwrap_err();
    assert_eq!(e, pushcore::error::PlanError::Input(InputError::NonFinite("goal.pose")));
    assert!(p.step([0.0, 0.0, 0.0], [f64::NAN, 0.1]).is_err());
    // At the goal: done, the finger stays where it is.
    let r = p.step([0.0, 0.0, 0.0], [0.1, 0.1]).unwrap();
    assert_eq!((r.phase, r.position, r.velocity), (Phase::Done, [0.1, 0.1], [0.0, 0.0]));
}

#[test]
fn a_finger_that_reaches_no_face_has_no_plan() {
    // The finger's box far from the slider: no pre-contact point is reachable.
    let (_, geom) = tee_plant([0.0, 0.0, 0.0]);
    let far = Some([5.0, 5.0, 6.0, 6.0]);
    let mut p = GoalPusher::new(geom, [0.0, 0.0, 0.0], 0.05, None, far, None).unwrap();
    let e = p.step([0.05, 0.0, 1.0], [5.5, 5.5]).unwrap_err();
    assert_eq!(e, pushcore::error::PlanError::NoPush);
    assert!(e.to_string().contains("no push keeps the slider in the workspace"));
}
