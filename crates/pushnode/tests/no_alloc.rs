//! The control step allocates nothing once the node is built but Clarabel's one allocation
//! per QP solve (`crates/pushcore/tests/alloc.rs` pins that share): every controller kind,
//! both pushers, through contact, staleness, a re-acquisition and bad measurements.

use pushcore::controller::{ControllerKind, ControllerSpec};
use pushcore::counting::{self as alloc, Counting};
use pushcore::estimator::EstimatorChoice;
use pushcore::robot::{Robot, RobotSettings};
use pushcore::trajectory::{nominal, Track};
use pushcore::{Model, PusherKind};
use pushnode::runtime::{Incoming, Node, WatchdogSettings};
use pushnode::wire::Measurement;
use std::path::PathBuf;

#[global_allocator]
static ALLOC: Counting = Counting;

const P: f64 = 0.004;

fn shipped(kind: PusherKind) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../python/pushpy/models/{}.safetensors", kind.name()))
}

fn measurement(model: &Model, seq: u32, t: f64, arrival: f64) -> Incoming {
    let (x, _) = nominal(model, &Track::paper(), t);
    // Off the nominal (3 mm, 0.02 rad), the pusher touching the face at p.
    let slider = [x[0], x[1] + 0.003, x[2] + 0.02];
    let (s, c) = slider[2].sin_cos();
    let back = -0.045 - 0.0002;
    let pusher = [slider[0] + c * back - s * x[3], slider[1] + s * back + c * x[3], slider[2]];
    Incoming { m: Measurement { seq, stamp: arrival, slider, pusher, flags: 3 }, arrival }
}

fn count_run(kind: ControllerKind, pusher: PusherKind) -> (u64, u64) {
    let mut spec = ControllerSpec { kind, ..Default::default() };
    spec.pusher.kind = pusher;
    if matches!(kind, ControllerKind::Learned | ControllerKind::Miqp) {
        spec.model_path = Some(shipped(pusher));
    }
    if kind == ControllerKind::Miqp {
        spec.search_budget = Some(0.6 * P);
    }
    spec.estimator = EstimatorChoice::On(Default::default());
    let (ctrl, _) = spec.build().expect("builds");
    let model = spec.model().expect("model");
    let robot = Robot::new(ctrl, RobotSettings { period: P, ..Default::default() }).expect("robot");
    let mut node = Node::new(robot, Track::paper(), P, f64::INFINITY, WatchdogSettings::default());
    // The same stretch twice: the first warms up every path (Clarabel builds a solver's
    // timer tree on its first solves; the budgeted search's paths depend on timing), the
    // second is counted.
    let mut now = 100.0;
    let mut seq = 0;
    let stretch = |node: &mut Node, now: &mut f64, seq: &mut u32| {
        let mut solves = 0u64;
        for k in 0..150u32 {
            *seq += 1;
            let t = f64::from(k) * P;
            let mut m = measurement(&model, *seq, t, *now);
            if k % 37 == 36 {
                m.m.slider[0] = f64::NAN;
            }
            // A stale stretch (no new measurement for 5 periods) every 50 steps.
            let fresh = if k % 50 < 45 { Some(m) } else { None };
            solves += u64::from(node.step(*now, fresh).qp_solves);
            *now += P;
        }
        // A long gap: re-acquisition at the start.
        *now += 1.0;
        *seq += 1;
        solves += u64::from(node.step(*now, Some(measurement(&model, *seq, 0.0, *now))).qp_solves);
        *now += P;
        solves
    };
    stretch(&mut node, &mut now, &mut seq);
    alloc::mark(true);
    let before = alloc::count();
    let solves = stretch(&mut node, &mut now, &mut seq);
    let n = alloc::count() - before;
    alloc::mark(false);
    (n, solves)
}

#[test]
fn the_step_allocates_nothing() {
    for pusher in [PusherKind::Point, PusherKind::Line] {
        for kind in [ControllerKind::Learned, ControllerKind::Miqp, ControllerKind::Fom, ControllerKind::Stick] {
            let (n, solves) = count_run(kind, pusher);
            println!("{} / {}: {n} allocations, {solves} QP solves in 151 steps", kind.name(), pusher.name());
            assert!(solves > 0, "{} / {}: the controller never solved", kind.name(), pusher.name());
            // Clarabel allocates in its timers once per solve, and once more in a solve its
            // termination callback stops (the budgeted search's deadline and cutoffs): with
            // backtraces on, every allocation counted here was in `clarabel::timers`.
            let share = if kind == ControllerKind::Miqp { 2 } else { 1 };
            assert!(n <= share * solves, "{} / {}: {n} allocations for {solves} QP solves", kind.name(), pusher.name());
        }
    }
}
