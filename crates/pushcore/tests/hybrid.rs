//! The exact search against brute-force enumeration of all 6561 schedules (model §6), on
//! instances drawn as in model §7, both pushers: a few on the paper's horizon, more on a
//! short one (eight one-step segments, the same 6561 schedules and the same search over QPs a
//! quarter the size), so the enumeration costs about a minute, not six, on two cores.

use pushcore::clock::Monotonic;
use pushcore::hybrid::{HybridMpc, SearchSettings};
use pushcore::model::{wrap_angle, Model, PusherKind};
use pushcore::mpc::{MpcSettings, Schedule};
use pushcore::rng::Rng;
use pushcore::{nominal, State, Track};

fn sample(model: &Model, track: &Track, rng: &mut Rng) -> (f64, State) {
    let t = rng.uniform() * track.period().unwrap();
    let (xs, _) = nominal(model, track, t);
    let std = [0.03, 0.03, 0.4, 0.025];
    loop {
        let e: Vec<f64> = std.iter().map(|s| s * rng.normal()).collect();
        if (xs[3] + e[3]).abs() > model.p_max() {
            continue;
        }
        let (s, c) = xs[2].sin_cos();
        return (
            t,
            State::new(
                xs[0] + c * e[0] - s * e[1],
                xs[1] + s * e[0] + c * e[1],
                wrap_angle(xs[2] + e[2]),
                xs[3] + e[3],
            ),
        );
    }
}

/// The paper's settings on a horizon of eight one-step segments.
fn short_horizon(kind: PusherKind) -> MpcSettings {
    MpcSettings { horizon: 8, segments: [1; 8], ..MpcSettings::paper(kind) }
}

fn check(kind: PusherKind, settings: MpcSettings, instances: usize, seed: u64) {
    let model = Model::paper(kind);
    let track = Track::paper();
    let mut h = HybridMpc::new(model, track.clone(), settings, SearchSettings::default()).unwrap();
    let mut rng = Rng::new(seed);
    let mut labels_compared = 0;
    for _ in 0..instances {
        let (t, x) = sample(&model, &track, &mut rng);
        let sol = h.solve_on(t, &x, &Monotonic).unwrap();
        let brute = h.enumerate(t, &x).unwrap();
        match brute {
            None => assert!(sol.schedule.is_none(), "search found {:?} where nothing is feasible", sol.schedule),
            Some((label, j, runner_up)) => {
                assert!(sol.search.certified);
                let got = sol.schedule.expect("feasible");
                let rel = (sol.search.objective - j).abs() / j.abs().max(1e-12);
                assert!(rel <= 1e-6, "{kind:?} t={t} x={x}: objective {} vs brute force {j}", sol.search.objective);
                let tol = 1e-6 * j.abs() + 1e-9;
                if runner_up - j > tol {
                    assert_eq!(got, label, "{kind:?} t={t}: label differs (runner-up {runner_up} vs {j})");
                    labels_compared += 1;
                }
                // Whatever the label, it must be optimal within the tie tolerance.
                let own = h.mpc().solve_qp(t, &x, &got).unwrap().objective;
                assert!(own <= j + 2.0 * tol, "label {got} costs {own}, optimum {j}");
                let _ = Schedule::STICK;
            }
        }
    }
    assert!(labels_compared >= instances / 2, "only {labels_compared} labels were well-defined");
}

#[test]
fn point_search_matches_enumeration() {
    check(PusherKind::Point, MpcSettings::paper(PusherKind::Point), 2, 1);
    check(PusherKind::Point, short_horizon(PusherKind::Point), 12, 3);
}

#[test]
fn line_search_matches_enumeration() {
    check(PusherKind::Line, MpcSettings::paper(PusherKind::Line), 2, 2);
    check(PusherKind::Line, short_horizon(PusherKind::Line), 12, 4);
}

#[test]
fn bad_states_are_errors_not_labels() {
    let kind = PusherKind::Point;
    let mut h = HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), SearchSettings::default())
        .unwrap();
    assert!(h.solve_on(1.0, &State::new(0.0, 0.0, f64::NAN, 0.0), &Monotonic).is_err());
    assert!(h.solve_on(1.0, &State::new(0.0, 0.0, 0.0, 0.06), &Monotonic).is_err());
    assert!(h.solve_on(f64::INFINITY, &State::zeros(), &Monotonic).is_err());
}

/// States of a closed-loop run of the family-of-modes controller at 100 Hz on the built-in
/// plant (default start offset), with their times.
fn closed_loop_states(kind: PusherKind, seconds: f64) -> Vec<(f64, State)> {
    use pushcore::mpc::Mpc;
    use pushcore::sim::{Controller, Sim, SimSettings};
    let mut s = SimSettings { duration: seconds, rate: 100.0, ..Default::default() };
    s.plant.pusher.kind = kind;
    let ctl = Controller::Fom(Mpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind)).unwrap());
    let trace = Sim::new(ctl, Track::paper(), s).unwrap().run().unwrap();
    let p_max = Model::paper(kind).p_max();
    (0..trace.len())
        .map(|k| {
            let x = &trace.x_meas[4 * k..4 * k + 4];
            (trace.t[k], State::new(x[0], x[1], x[2], x[3].clamp(-p_max, p_max)))
        })
        .collect()
}

fn classifier(kind: PusherKind) -> Option<pushcore::classifier::Classifier> {
    use pushcore::mlp::{Expect, Mlp};
    let path = format!("{}/../../python/pushpy/models/{}.safetensors", env!("CARGO_MANIFEST_DIR"), kind.name());
    let seg = MpcSettings::paper(kind).segments;
    Mlp::load(path, &Expect { pusher: kind, segments: &seg }).ok().map(pushcore::classifier::Classifier::new)
}

/// Warm (previous label shifted, classifier) and cold search agree on a real run's states,
/// and so does the search as it was before the refinements.
fn warm_matches_cold(kind: PusherKind) {
    let states = closed_loop_states(kind, 2.5);
    assert!(states.len() >= 200);
    let new =
        |s: SearchSettings| HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), s).unwrap();
    let mut warm = new(SearchSettings::default());
    warm.set_classifier(classifier(kind)).unwrap();
    let mut cold = new(SearchSettings::default());
    let mut plain = new(SearchSettings::plain());
    let (mut warm_nodes, mut cold_nodes) = (0, 0);
    for (t, x) in &states {
        let w = warm.solve_on(*t, x, &Monotonic).unwrap();
        cold.forget();
        let c = cold.solve_on(*t, x, &Monotonic).unwrap();
        plain.forget();
        let p = plain.solve_on(*t, x, &Monotonic).unwrap();
        assert!(w.search.certified && c.search.certified && p.search.certified);
        for (name, s) in [("warm", &w), ("plain", &p)] {
            assert_eq!(s.schedule, c.schedule, "{kind:?} t={t}: {name} label differs from cold");
            let (a, b) = (s.search.objective, c.search.objective);
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{kind:?} t={t}: {name} objective {a} vs cold {b}");
        }
        warm_nodes += w.search.nodes;
        cold_nodes += c.search.nodes;
    }
    // Work, not time: printed for the record, not asserted.
    println!("{kind:?}: {} states, QPs warm {warm_nodes}, cold {cold_nodes}", states.len());
}

#[test]
fn point_warm_search_matches_cold_on_closed_loop_states() {
    warm_matches_cold(PusherKind::Point);
}

#[test]
fn line_warm_search_matches_cold_on_closed_loop_states() {
    warm_matches_cold(PusherKind::Line);
}

/// With a budget (and with node limits, which stop the search the same way but
/// deterministically), the reported lower bound never exceeds the exact optimum, so the
/// reported gap bounds the true one.
#[test]
fn a_budget_reports_a_gap_that_bounds_the_true_gap() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let model = Model::paper(kind);
        let track = Track::paper();
        let new = |s: SearchSettings| HybridMpc::new(model, track.clone(), MpcSettings::paper(kind), s).unwrap();
        let mut exact = new(SearchSettings::default());
        let limits = [
            SearchSettings { budget: Some(1e-4), ..SearchSettings::default() },
            SearchSettings { budget: Some(2e-3), ..SearchSettings::default() },
            SearchSettings { max_nodes: 2, ..SearchSettings::default() },
            SearchSettings { max_nodes: 6, ..SearchSettings::default() },
            SearchSettings { max_nodes: 12, ..SearchSettings::default() },
        ];
        let mut limited: Vec<HybridMpc> = limits.iter().map(|s| new(*s)).collect();
        let mut rng = Rng::new(11);
        let mut stopped = 0;
        for _ in 0..15 {
            let (t, x) = sample(&model, &track, &mut rng);
            let opt = exact.solve_on(t, &x, &Monotonic).unwrap().search;
            assert!(opt.certified && opt.feasible);
            for h in &mut limited {
                let r = h.solve_on(t, &x, &Monotonic).unwrap().search;
                let tol = 1e-9 * (1.0 + opt.objective.abs());
                assert!(
                    r.lower_bound <= opt.objective + tol,
                    "{kind:?}: bound {} > optimum {}",
                    r.lower_bound,
                    opt.objective
                );
                if r.feasible {
                    let true_gap = r.objective - opt.objective;
                    assert!(true_gap >= -tol, "{kind:?}: found {} below the optimum {}", r.objective, opt.objective);
                    assert!(true_gap <= r.gap() + tol, "{kind:?}: gap {} < true gap {true_gap}", r.gap());
                } else {
                    assert!(!r.certified && r.gap().is_infinite());
                }
                if r.certified {
                    assert_eq!(r.label(), opt.label());
                } else {
                    stopped += 1;
                }
            }
        }
        assert!(stopped > 0, "no search was stopped; the test checks nothing");
    }
}

#[test]
fn the_budgeted_controller_applies_a_schedule_and_reports_its_gap() {
    let kind = PusherKind::Point;
    let s = SearchSettings { max_nodes: 3, ..SearchSettings::default() };
    let mut h = HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), s).unwrap();
    let mut rng = Rng::new(5);
    let (t, x) = sample(&Model::paper(kind), &Track::paper(), &mut rng);
    let (r, sol) = h.plan_on(t, &x, &Monotonic).unwrap();
    assert!(!sol.search.certified);
    assert!(r.objective.is_finite() && r.command.iter().all(|v| v.is_finite()));
    assert!(sol.search.gap() >= 0.0);
    assert!(h.set_search_settings(SearchSettings { budget: Some(-1.0), ..SearchSettings::default() }).is_err());
    assert!(HybridMpc::new(
        Model::paper(kind),
        Track::paper(),
        MpcSettings::paper(kind),
        SearchSettings { budget: Some(f64::NAN), ..SearchSettings::default() }
    )
    .is_err());
}

/// A search stopped after its warm start at the control rate (4 ms, shorter than the MPC step)
/// applies the previous label shifted on its own time grid: whole MPC steps after the last
/// certified label, it is that label shifted by those steps, not the first label held (an
/// uncertified label that is re-stamped at every step never shifts at all).
#[test]
fn an_uncertified_label_goes_on_shifting_at_the_control_rate() {
    let kind = PusherKind::Point;
    let (model, track) = (Model::paper(kind), Track::paper());
    let settings = MpcSettings::paper(kind);
    let mut h = HybridMpc::new(model, track.clone(), settings.clone(), SearchSettings::default()).unwrap();
    let mut rng = Rng::new(21);
    // A state whose label changes mode along the horizon, so shifting it shows.
    let (t0, x, first) = loop {
        let (t, x) = sample(&model, &track, &mut rng);
        h.forget();
        let sol = h.solve_on(t, &x, &Monotonic).unwrap();
        let m = *sol.schedule.expect("feasible").modes();
        if sol.search.certified && m[1..].iter().any(|v| *v != m[1]) {
            break (t, x, m);
        }
    };
    h.set_search_settings(SearchSettings { max_nodes: 1, ..SearchSettings::default() }).unwrap();
    // The expected schedule, shifted by whole MPC steps (model §6's segments) as time passes.
    let mut starts = [0usize; 8];
    for k in 1..8 {
        starts[k] = starts[k - 1] + settings.segments[k - 1];
    }
    let seg_of = |step: usize| (0..8).rev().find(|&k| starts[k] <= step).unwrap();
    let (mut stamp, mut want) = (t0, first);
    let mut changed = false;
    for j in 1..=60 {
        let t = t0 + j as f64 * 0.004;
        let n = ((t - stamp) / settings.step + 1e-9).floor() as usize;
        if n > 0 {
            let old = want;
            for (k, w) in want.iter_mut().enumerate() {
                let s = starts[k] + n;
                *w = old[if s < settings.horizon { seg_of(s) } else { 7 }];
            }
            stamp += n as f64 * settings.step;
        }
        let sol = h.solve_on(t, &x, &Monotonic).unwrap();
        assert!(!sol.search.certified && sol.search.feasible, "t={t}: the node limit must stop the search");
        let got = *sol.schedule.unwrap().modes();
        assert_eq!(got, want, "t={t} (j={j}): not the first label shifted by its whole MPC steps");
        changed |= got != first;
    }
    assert!(changed, "the label never shifted: the test checks nothing");
}

/// A search stopped early keeps the old duals of the nodes it did not reach, so the search
/// after it still has their prior bounds: on closed-loop states it does about the work of a
/// search that follows a complete one (before, it lost them and searched nearly cold).
#[test]
fn a_stopped_search_keeps_the_priors_it_did_not_reach() {
    let kind = PusherKind::Point;
    let states = closed_loop_states(kind, 2.5);
    let new = |s: SearchSettings| {
        let mut h = HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), s).unwrap();
        h.set_classifier(classifier(kind)).unwrap();
        h
    };
    let limited = SearchSettings { max_nodes: 1, ..SearchSettings::default() };
    let (mut after_stop, mut after_full, mut cold) = (0, 0, 0);
    for w in states.windows(3).step_by(10).take(20) {
        let [(t0, x0), (t1, x1), (t2, x2)] = [w[0], w[1], w[2]];
        // The same first and last search; in between, one stopped at its warm start or not.
        let mut a = new(SearchSettings::default());
        let mut b = new(SearchSettings::default());
        assert!(
            a.solve_on(t0, &x0, &Monotonic).unwrap().search.certified
                && b.solve_on(t0, &x0, &Monotonic).unwrap().search.certified
        );
        a.set_search_settings(limited).unwrap();
        assert!(!a.solve_on(t1, &x1, &Monotonic).unwrap().search.certified);
        a.set_search_settings(SearchSettings::default()).unwrap();
        b.solve_on(t1, &x1, &Monotonic).unwrap();
        let (ra, rb) = (a.solve_on(t2, &x2, &Monotonic).unwrap(), b.solve_on(t2, &x2, &Monotonic).unwrap());
        assert_eq!(ra.schedule, rb.schedule);
        after_stop += ra.search.nodes;
        after_full += rb.search.nodes;
        let mut c = new(SearchSettings::default());
        cold += c.solve_on(t2, &x2, &Monotonic).unwrap().search.nodes;
    }
    println!(
        "QPs over 20 searches: after a stopped search {after_stop}, after a complete one {after_full}, cold {cold}"
    );
    assert!(cold > 2 * after_full, "the warm start must matter on these states for the test to check anything");
    assert!(
        after_stop <= after_full + 20,
        "after a stopped search {after_stop} QPs, after a complete one {after_full}"
    );
}
