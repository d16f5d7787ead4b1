//! The convex MPC of model §5: constraint satisfaction, agreement of the in-place update path
//! with a fresh solver, infeasibility and fallbacks, and the three controllers.

mod common;

use common::{check_solution, perturbed_state};
use proptest::prelude::*;
use pushcore::mpc::{Fallback, Mpc, MpcSettings, Schedule, ScheduleSource, SolveStatus, N_SCHEDULES};
use pushcore::{nominal, InputError, Model, PusherKind, State, Track};

const KINDS: [PusherKind; 2] = [PusherKind::Point, PusherKind::Line];

fn lap() -> f64 {
    Track::paper().period().unwrap()
}

fn mpc(kind: PusherKind) -> Mpc {
    Mpc::paper(kind).unwrap()
}

#[test]
fn zero_error_sticking_reproduces_the_nominal() {
    for kind in KINDS {
        let mut c = mpc(kind);
        // Away from the lobe switch (t = T/2), where p* jumps inside the horizon.
        for t in [0.0, 2.0, 10.0, 0.5 * lap() + 3.0, 30.0] {
            let (xs, us) = nominal(c.model(), c.track(), t);
            let r = c.plan(t, &xs, ScheduleSource::STICKING).unwrap().clone();
            assert_eq!(r.status, SolveStatus::Solved, "{kind:?} t = {t}");
            assert_eq!(r.fallback, Fallback::None);
            assert!(r.objective.abs() < 1e-8, "{kind:?} t = {t}: {}", r.objective);
            for j in 0..c.model().nu() {
                assert!((r.u0[j] - us[j]).abs() < 1e-6, "{kind:?} u0 {:?} vs {us:?}", r.u0);
            }
            let v = c.model().pusher_velocity(&xs, &us);
            assert!((r.command - v).amax() < 1e-6);
            let (viol, _) = check_solution(&c, t, &xs, &r);
            assert!(viol < 1e-7);
        }
    }
}

fn sample_strategy() -> impl Strategy<Value = (f64, [f64; 8], [u8; 8])> {
    (0.0..1.0f64, prop::array::uniform8(1e-12..1.0f64), prop::array::uniform8(0u8..3))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Every returned solution satisfies every constraint of model §5, and the reported
    /// objective is the cost of the returned trajectory plus the mode cost.
    #[test]
    fn solutions_satisfy_every_constraint((tf, u, labels) in sample_strategy()) {
        for kind in KINDS {
            let mut c = mpc(kind);
            let t = tf * lap();
            let x = perturbed_state(&c, t, &u);
            let sched = Schedule::from_labels(labels).unwrap();
            let r = c.plan(t, &x, ScheduleSource::Given(sched)).unwrap().clone();
            prop_assert!(r.u0.iter().all(|v| v.is_finite()));
            prop_assert!(r.command.iter().all(|v| v.is_finite()));
            prop_assert!(!r.objective.is_nan());
            if r.fallback == Fallback::None {
                prop_assert!(r.status.is_ok());
                prop_assert_eq!(r.schedule_used, Some(sched));
            } else {
                prop_assert!(!r.status.is_ok());
            }
            if let Some(used) = r.schedule_used {
                let (viol, cost) = check_solution(&c, t, &x, &r);
                prop_assert!(viol < 1e-7, "{kind:?} {sched}: violation {viol:e}");
                prop_assert!((cost - r.qp_objective).abs() <= 1e-9 * (1.0 + cost));
                let w = &c.settings().mode_cost;
                prop_assert!((r.objective - r.qp_objective - used.mode_cost(w)).abs() < 1e-12);
            }
        }
    }

    /// The in-place update path (equilibrated once, on the first problem) agrees with a
    /// freshly constructed and freshly equilibrated solver.
    #[test]
    fn update_path_matches_a_fresh_solver((tf, u, labels) in sample_strategy(), relax in 0u8..=255) {
        for kind in KINDS {
            let mut c = mpc(kind);
            let t = tf * lap();
            let x = perturbed_state(&c, t, &u);
            let mut sched = Schedule::from_labels(labels).unwrap();
            for k in 0..8 {
                if relax & (1 << k) != 0 && k % 3 == 0 {
                    sched = sched.with_segment(k, None);
                }
            }
            // Visit other problems first so the session's state is not the fresh one.
            c.solve_qp(t + 1.0, &x, &Schedule::STICK).unwrap();
            let a = c.solve_qp(t, &x, &sched).unwrap();
            let b = c.solve_qp_fresh(t, &x, &sched).unwrap();
            prop_assert_eq!(a.status.is_ok(), b.status.is_ok(), "{:?} vs {:?}", a.status, b.status);
            if a.status.is_ok() {
                let rel = (a.objective - b.objective).abs() / b.objective.abs().max(1e-9);
                prop_assert!(rel < 1e-7, "{kind:?} {sched}: {} vs {} ({rel:e})", a.objective, b.objective);
                for j in 0..c.model().nu() {
                    prop_assert!((a.u0[j] - b.u0[j]).abs() < 1e-5);
                }
            }
        }
    }

    /// A relaxed segment admits every mode, so relaxing never increases the QP optimum.
    #[test]
    fn relaxing_gives_a_lower_bound((tf, u, k) in (0.0..1.0f64, prop::array::uniform8(1e-12..1.0f64), 0..N_SCHEDULES)) {
        let mut c = mpc(PusherKind::Point);
        let t = tf * lap();
        let x = perturbed_state(&c, t, &u);
        let s = Schedule::from_index(k).unwrap();
        let full = c.solve_qp(t, &x, &s).unwrap();
        let part = c.solve_qp(t, &x, &s.with_segment(0, None).with_segment(3, None)).unwrap();
        let all = c.solve_qp(t, &x, &Schedule::RELAXED).unwrap();
        prop_assert!(all.status.is_ok() && part.status.is_ok());
        if full.status.is_ok() {
            prop_assert!(part.qp_objective <= full.qp_objective * (1.0 + 1e-6) + 1e-9);
        }
        prop_assert!(all.qp_objective <= part.qp_objective * (1.0 + 1e-6) + 1e-9);
    }
}

/// Just before the lobe switch the nominal `p*` jumps by `+2c²/R`; a pusher near the upper
/// end of the face then cannot stay on it while sticking.
fn infeasible_for_sticking() -> (f64, State) {
    let m = Model::paper(PusherKind::Point);
    let t = 0.5 * lap() - 0.2;
    let (mut x, _) = nominal(&m, &Track::paper(), t);
    x[3] = 0.04;
    (t, x)
}

#[test]
fn infeasible_schedule_is_reported_and_falls_back() {
    let mut c = mpc(PusherKind::Point);
    let (t, x) = infeasible_for_sticking();
    let q = c.solve_qp(t, &x, &Schedule::STICK).unwrap();
    assert_eq!(q.status, SolveStatus::Infeasible);
    assert_eq!(q.objective, f64::INFINITY);
    let q_fresh = c.solve_qp_fresh(t, &x, &Schedule::STICK).unwrap();
    assert_eq!(q_fresh.status, SolveStatus::Infeasible);

    let r = c.plan(t, &x, ScheduleSource::STICKING).unwrap().clone();
    assert_eq!(r.status, SolveStatus::Infeasible);
    let Fallback::FamilyOfModes(k) = r.fallback else { panic!("expected a family fallback, got {:?}", r.fallback) };
    let used = c.settings().family[k];
    assert_eq!(r.schedule_used, Some(used));
    assert_ne!(used, Schedule::STICK);
    // The fallback is the best feasible family member.
    for s in c.settings().family.clone() {
        let o = c.solve_qp(t, &x, &s).unwrap();
        assert!(o.objective >= r.objective - 1e-9 * r.objective.abs());
    }
    let (viol, _) = check_solution(&c, t, &x, &r);
    assert!(viol < 1e-7);
    assert!(r.qp_solves >= 2);

    // Without a family, and with the all-sliding-left schedule (ṗ >= 0 everywhere) also
    // infeasible, the controller stops safely.
    let settings =
        MpcSettings { family: vec![Schedule::parse("11111111").unwrap()], ..MpcSettings::paper(PusherKind::Point) };
    let mut c = Mpc::new(Model::paper(PusherKind::Point), Track::paper(), settings).unwrap();
    let r = c.plan(t, &x, ScheduleSource::STICKING).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
    assert_eq!(r.fallback, Fallback::SafeStop);
    assert_eq!(r.schedule_used, None);
    assert_eq!(r.command, nalgebra::Vector3::zeros());
    assert_eq!(r.objective, f64::INFINITY);
    assert!(r.states().iter().all(|s| s == &x));
}

#[test]
fn family_controller_takes_the_best_member() {
    for kind in KINDS {
        let mut c = mpc(kind);
        for (i, t) in [1.0, 7.0, 23.0].into_iter().enumerate() {
            let u = [0.3, 0.9, 0.6, 0.2, 0.15 + 0.1 * i as f64, 0.7, 0.4, 0.05];
            let x = perturbed_state(&c, t, &u);
            let r = c.plan(t, &x, ScheduleSource::Family).unwrap().clone();
            assert_eq!(r.fallback, Fallback::None);
            assert_eq!(r.qp_solves as usize, c.settings().family.len());
            let family = c.settings().family.clone();
            let best = family.iter().map(|s| c.solve_qp(t, &x, s).unwrap().objective).fold(f64::INFINITY, f64::min);
            assert!((r.objective - best).abs() <= 1e-7 * best.abs());
            let (viol, _) = check_solution(&c, t, &x, &r);
            assert!(viol < 1e-7);

            let s = c.plan(t, &x, ScheduleSource::STICKING).unwrap().clone();
            let g = c.plan(t, &x, ScheduleSource::Given(Schedule::STICK)).unwrap().clone();
            assert_eq!(s.objective, g.objective);
            assert_eq!(s.u0, g.u0);
        }
    }
}

#[test]
fn bad_input_is_rejected() {
    let mut c = mpc(PusherKind::Line);
    let (x, _) = nominal(c.model(), c.track(), 1.0);
    let mut bad = x;
    bad[1] = f64::NAN;
    assert!(matches!(c.plan(1.0, &bad, ScheduleSource::STICKING), Err(InputError::NonFinite(_))));
    assert!(matches!(c.plan(f64::INFINITY, &x, ScheduleSource::STICKING), Err(InputError::NonFinite(_))));
    let mut off = x;
    off[3] = 0.031;
    assert!(matches!(c.solve_qp(1.0, &off, &Schedule::STICK), Err(InputError::OffFace { .. })));
    off[3] = c.model().p_max();
    assert!(c.plan(1.0, &off, ScheduleSource::STICKING).is_ok());
}

#[test]
fn settings_update_and_construction_checks() {
    let mut c = mpc(PusherKind::Point);
    let (mut x, _) = nominal(c.model(), c.track(), 3.0);
    x[1] += 0.01;
    let before = c.solve_qp(3.0, &x, &Schedule::STICK).unwrap().qp_objective;
    let mut s = c.settings().clone();
    for v in s.q.iter_mut().chain(s.q_terminal.iter_mut()).chain(s.r.iter_mut()) {
        *v *= 2.0;
    }
    s.max_iter = 50;
    c.update_settings(s).unwrap();
    let after = c.solve_qp(3.0, &x, &Schedule::STICK).unwrap().qp_objective;
    assert!((after - 2.0 * before).abs() < 1e-6 * before, "{after} vs 2 x {before}");

    let mut s = c.settings().clone();
    s.horizon = 30;
    s.segments = [1, 5, 5, 5, 5, 5, 3, 1];
    assert!(c.update_settings(s).is_err());
    assert!(Mpc::new(Model::paper(PusherKind::Line), Track::paper(), MpcSettings::paper(PusherKind::Point)).is_err());
}

/// The integral action of the offset-free MPC (module `observer`): it integrates the
/// position error inside its window only, stays within its bound, mirrors with the turn,
/// shifts the planned-from state, and resets with the observer.
#[test]
fn integral_action_is_bounded_windowed_and_reset() {
    use pushcore::mpc::MpcSettings;
    let kind = pushcore::PusherKind::Point;
    let mut mpc =
        Mpc::new(pushcore::Model::paper(kind), pushcore::Track::paper(), MpcSettings::default_for(kind)).unwrap();
    let of = mpc.settings().offset_free;
    assert!(of.enabled && of.integral_gain > 0.0);
    let lateral = |t: f64, e: f64| {
        let (mut x, _) = pushcore::nominal(mpc_model(), &pushcore::Track::paper(), t);
        let (s, c) = x[2].sin_cos();
        x[0] -= s * e;
        x[1] += c * e;
        x
    };
    // 2 mm to the left on the first (counter-clockwise) lobe for 1 s at 250 Hz.
    for k in 0..=250 {
        let t = 1.0 + k as f64 * 0.004;
        mpc.observe(t, &lateral(t, 0.002));
    }
    let z = mpc.integral();
    assert!((z[1] - of.integral_gain * 1.0 * 0.002).abs() < 1e-6, "{z:?}");
    assert!(z[0].abs() < 1e-9);
    let x = lateral(2.0, 0.002);
    let xs = mpc.shifted(2.0, &x);
    assert!(((xs - x).xy().norm() - z[1]).abs() < 1e-12);
    // Outside the window nothing is integrated; inside, never beyond the bound.
    let before = mpc.integral();
    for k in 0..250 {
        let t = 2.0 + k as f64 * 0.004;
        mpc.observe(t, &lateral(t, 0.01));
    }
    assert_eq!(mpc.integral(), before);
    for k in 0..3000 {
        // Still on the first lobe (it ends at 18.85 s).
        let t = 3.0 + k as f64 * 0.004;
        mpc.observe(t, &lateral(t, 0.0035));
    }
    assert!((mpc.integral()[1] - of.integral_limit).abs() < 1e-15);
    // On the clockwise lobe the same error to the left integrates the other way.
    mpc.reset_observer();
    assert_eq!(mpc.integral(), [0.0; 2]);
    let t0 = 25.0;
    for k in 0..=250 {
        let t = t0 + k as f64 * 0.004;
        mpc.observe(t, &lateral(t, 0.002));
    }
    assert!(mpc.integral()[1] < -1e-4, "{:?}", mpc.integral());
    // The paper's MPC has none.
    let mut paper = Mpc::paper(kind).unwrap();
    for k in 0..=250 {
        let t = 1.0 + k as f64 * 0.004;
        paper.observe(t, &lateral(t, 0.002));
    }
    assert_eq!(paper.integral(), [0.0; 2]);
}

fn mpc_model() -> &'static pushcore::Model {
    static M: std::sync::OnceLock<pushcore::Model> = std::sync::OnceLock::new();
    M.get_or_init(|| pushcore::Model::paper(pushcore::PusherKind::Point))
}

/// Closed loop on the controller's own model plus a constant body-frame velocity offset
/// (model §2's `f` integrated at 250 Hz, sticking schedule, first lobe), planning with the
/// true offset and no integral action: returns the position error after 10 s [m].
fn error_under_known_offset(kind: PusherKind, target: bool, d: [f64; 4]) -> f64 {
    let mut s = MpcSettings::default_for(kind);
    s.offset_free.integral_gain = 0.0;
    s.offset_free.target = target;
    let model = Model::paper(kind);
    let track = Track::paper();
    let mut mpc = Mpc::new(model, track.clone(), s).unwrap();
    mpc.set_disturbance(d).unwrap();
    let dt = 0.004;
    let (mut x, _) = nominal(&model, &track, 0.0);
    for k in 0..2500 {
        let t = k as f64 * dt;
        let u = mpc.plan(t, &x, ScheduleSource::Given(Schedule::STICK)).unwrap().u0;
        // 4 Euler substeps per period.
        for _ in 0..4 {
            let f = model.f(&x, &u);
            let (sn, cs) = x[2].sin_cos();
            let dw = [cs * d[0] - sn * d[1], sn * d[0] + cs * d[1], d[2], d[3]];
            for j in 0..4 {
                x[j] += 0.25 * dt * (f[j] + dw[j]);
            }
        }
    }
    let (xs, _) = nominal(&model, &track, 2500.0 * dt);
    (x - xs).xy().norm()
}

/// The steady-state target (observer module docs) removes the offset that a known constant
/// model error leaves when it only enters the predicted motion.
#[test]
fn steady_state_target_removes_the_offset_of_a_known_disturbance() {
    // The slider drifts sideways and turns faster than the model says.
    let d = [-0.001, 0.002, 0.02, 0.0];
    for kind in KINDS {
        let with = error_under_known_offset(kind, true, d);
        let without = error_under_known_offset(kind, false, d);
        eprintln!("{kind:?}: target {:.4} mm, d only in the dynamics {:.4} mm", with * 1e3, without * 1e3);
        assert!(with < 1e-4, "{kind:?}: {:.4} mm with the target", with * 1e3);
        assert!(without > 4.0 * with.max(1e-5), "{kind:?}: {:.4} vs {:.4} mm", with * 1e3, without * 1e3);
    }
}
