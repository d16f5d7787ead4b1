//! No allocation in the control path after construction.
//!
//! The counting global allocator (`pushcore::counting`, the node's too) counts allocations
//! (and bytes) of a marked thread.
//! Clarabel 0.11.1 allocates one small block in every `solve()`: `DefaultInfo::reset`
//! resets its "solve" timer, which clears that timer's child map, dropping the
//! "IP iteration" timer together with its own child map; the first sub-timer started in the
//! next solve allocates that map again (hashbrown, 4 buckets). No setting avoids it
//! (timers are unconditional), so the test measures Clarabel's share on a bare
//! Clarabel problem and asserts that the controller allocates exactly
//! `qp_solves × (Clarabel's per-solve allocations)`, i.e. nothing of its own.

mod common;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use pushcore::counting::{self, Counting};
use pushcore::mpc::{Mpc, MpcSettings, Schedule, ScheduleSource};
use pushcore::{nominal, Model, PusherKind, Track};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations and bytes while running `f`. Only this thread allocates during the tests
/// below (they run in one test function, so the harness is idle).
/// The counter is global: tests that count run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn counted<R>(f: impl FnOnce() -> R) -> (R, usize, usize) {
    let (r, n, bytes) = counting::counted(f);
    (r, n as usize, bytes as usize)
}

/// Clarabel's own allocations per `solve()` on a bare two-variable QP, in steady state.
fn clarabel_per_solve() -> (usize, usize) {
    let p = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![2.0, 2.0]);
    let a = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![-1.0, -1.0]);
    let settings = DefaultSettingsBuilder::default().verbose(false).presolve_enable(false).build().unwrap();
    let cones = [SupportedConeT::NonnegativeConeT(2)];
    let mut s = DefaultSolver::new(&p, &[1.0, -1.0], &a, &[1.0, 1.0], &cones, settings).unwrap();
    s.solve();
    let runs = 20;
    let ((), n, bytes) = counted(|| {
        for _ in 0..runs {
            s.solve();
        }
    });
    assert_eq!(n % runs, 0, "Clarabel's per-solve allocations vary: {n} in {runs}");
    (n / runs, bytes / runs)
}

#[test]
fn control_steps_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (per_solve, per_solve_bytes) = clarabel_per_solve();
    println!("clarabel: {per_solve} allocation(s), {per_solve_bytes} bytes per solve()");
    assert!(per_solve <= 1, "Clarabel allocates more than expected");

    let schedules = [
        Schedule::STICK,
        Schedule::parse("10000000").unwrap(),
        Schedule::parse("21100000").unwrap(),
        Schedule::parse("*0000000").unwrap(),
        Schedule::parse("02200111").unwrap(),
        Schedule::RELAXED,
    ];
    let models = [Model::paper(PusherKind::Point), Model::paper(PusherKind::Line), Model::disk()];
    for model in models {
        let kind = model.slider().shape().name().to_string() + "/" + model.kind().name();
        let mut c = Mpc::new(model, Track::paper(), MpcSettings::default_for(model.kind())).unwrap();
        let track = Track::paper();
        let dt = 0.004;
        // Across the first lobe switch, which the disk's nominal crosses on a planned
        // trajectory (model §16).
        let t0 = 0.5 * track.period().unwrap() - 2.4;
        let (mut x, _) = nominal(c.model(), &track, t0);
        x[1] += 0.02;
        x[2] += 0.1;
        // Warm-up outside the count: the first solve creates Clarabel's timer tree.
        c.plan(t0, &x, ScheduleSource::STICKING).unwrap();

        let steps = 1200;
        let ((solves, fallbacks), n, bytes) = counted(|| {
            let (mut solves, mut fallbacks) = (0usize, 0usize);
            for k in 0..steps {
                let t = t0 + k as f64 * dt;
                // The offset-free path: observer and integral action, and on every other
                // step a disturbance estimate that moves the nominal to its steady-state target.
                c.observe(t, &x);
                if k % 2 == 1 {
                    c.set_disturbance([-0.001, 0.002, 0.02, 0.001]).unwrap();
                }
                let r = match k % 8 {
                    6 => c.plan(t, &x, ScheduleSource::Family).unwrap(),
                    7 => c.plan(t, &x, ScheduleSource::STICKING).unwrap(),
                    _ => c.plan(t, &x, ScheduleSource::Given(schedules[k % schedules.len()])).unwrap(),
                };
                solves += r.qp_solves as usize;
                fallbacks += usize::from(r.fallback != pushcore::Fallback::None);
                let u0 = r.u0;
                c.remember(t, &x, &u0);
                // The exact search's inner call, at the same (t, x).
                solves += 1;
                let q = c.solve_qp(t, &x, &schedules[(k + 3) % schedules.len()]).unwrap();
                assert!(!q.objective.is_nan());
                // Close the loop on the controller's own model (Euler), clipped to the face.
                x += dt * c.model().f(&x, &u0);
                let pm = c.model().p_max();
                x[3] = x[3].clamp(-pm, pm);
            }
            (solves, fallbacks)
        });
        println!(
            "{kind}: {steps} steps, {solves} QP solves ({fallbacks} fallbacks): \
             {n} allocations, {bytes} bytes"
        );
        assert_eq!(
            (n, bytes),
            (solves * per_solve, solves * per_solve_bytes),
            "the controller allocates beyond Clarabel's per-solve share"
        );
    }
}

/// The robot layer (model §12) around the MPC: measured poses in, limited commands out,
/// through contact, approach (off the face, separated) and bad measurements.
#[test]
fn robot_steps_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use pushcore::nalgebra::Vector3;
    use pushcore::robot::{Phase, Robot, RobotSettings};
    use pushcore::sim::Controller;
    let (per_solve, per_solve_bytes) = clarabel_per_solve();
    for model in [Model::paper(PusherKind::Point), Model::paper(PusherKind::Line), Model::disk()] {
        let kind = model.slider().shape().name().to_string() + "/" + model.kind().name();
        for limit_in_mpc in [false, true] {
            let mpc = Mpc::new(model, Track::paper(), MpcSettings::default_for(model.kind())).unwrap();
            let track = Track::paper();
            let settings = RobotSettings { accel_limit: 2.0, limit_in_mpc, ..Default::default() };
            let mut robot = Robot::new(Controller::Fom(mpc), settings).unwrap();
            let (x, _) = nominal(robot.model(), &track, 0.0);
            let slider = Vector3::new(x[0], x[1], x[2]);
            let (s, c) = x[2].sin_cos();
            let at = |bx: f64, by: f64| Vector3::new(x[0] + c * bx - s * by, x[1] + s * bx + c * by, x[2]);
            // Touching at the nominal point, beside (off the face), behind, beyond, nearly touching;
            // on the disk the first and last are at phi = 0 and 0.22 rad.
            let poses = [at(-0.045, 0.0), at(-0.045, 0.2), at(-0.07, 0.0), at(0.08, 0.0), at(-0.0441, 0.01)];
            let nan = Vector3::new(f64::NAN, 0.0, 0.0);
            robot.step(0.0, &slider, &poses[0]);
            let steps = 400;
            let ((solves, phases), n, bytes) = counted(|| {
                let (mut solves, mut phases) = (0usize, [0usize; 4]);
                for k in 0..steps {
                    let t = k as f64 * 0.004;
                    let pusher = if k % 37 == 5 { nan } else { poses[(k / 20) % poses.len()] };
                    let out = robot.step(t, &slider, &pusher);
                    let q = out.control.map_or(0, |c| c.qp_solves as usize);
                    solves += q;
                    phases[out.phase.code() as usize] += 1;
                }
                (solves, phases)
            });
            println!("{kind} (limit in MPC: {limit_in_mpc}): phases {phases:?}, {solves} QPs, {n} allocations");
            assert!(phases[Phase::Contact.code() as usize] > 0 && phases[Phase::Approach.code() as usize] > 0);
            assert!(phases[Phase::BadMeasurement.code() as usize] > 0);
            assert_eq!((n, bytes), (solves * per_solve, solves * per_solve_bytes), "the robot layer allocates");
        }
    }
}

#[test]
fn goal_steps_with_pushes_tracked_by_the_mpc_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use pushcore::nalgebra::{Vector3, Vector4};
    use pushcore::robot::{Robot, RobotSettings};
    use pushcore::sim::Controller;
    use pushcore::task::{GoalTask, PushTracker, Task};
    use pushcore::{Plant, PlantSettings, PusherParams, SliderParams};
    let (per_solve, per_solve_bytes) = clarabel_per_solve();
    let slider = SliderParams::tee(0);
    let pusher = PusherParams { mu_p: 0.3, ..Default::default() };
    let model = Model::new(slider, pusher).unwrap();
    let mpc = Mpc::new(model, Track::paper(), MpcSettings::default_for(PusherKind::Point)).unwrap();
    let task = Task::Goal(GoalTask { push_tracker: PushTracker::Mpc, ..GoalTask::new([0.0, 0.0, 0.0]) });
    let mut robot = Robot::with_task(Controller::Stick(mpc), RobotSettings::default(), &task).unwrap();
    let start = Vector4::new(0.08, -0.05, std::f64::consts::PI, 0.0);
    let mut plant = Plant::new(PlantSettings { slider, pusher, ..Default::default() }, &start).unwrap();
    let dt = RobotSettings::default().period;
    let (mut solves, mut allocations, mut bytes, mut tracked) = (0, 0, 0, 0);
    for k in 0..5000 {
        let (s, f) = (plant.slider_pose(), plant.pusher_pose());
        let (out, n, b) = counted(|| robot.step(k as f64 * dt, &s, &f));
        if k > 0 {
            // The first step builds the planner's first plan from nothing (its scratch is
            // sized at construction, so it allocates nothing either; counted from the second).
            allocations += n;
            bytes += b;
            let q = out.control.map_or(0, |c| c.qp_solves as usize);
            solves += q;
        }
        tracked += usize::from(out.control.is_some());
        if out.goal.is_some_and(|g| g.reached) {
            break;
        }
        plant.step(&Vector3::new(out.command[0], out.command[1], 0.0), dt).unwrap();
    }
    assert!(tracked > 0, "the MPC tracked no push");
    assert_eq!((allocations, bytes), (solves * per_solve, solves * per_solve_bytes), "a goal step allocates");
}
