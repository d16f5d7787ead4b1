//! The exact search against brute-force enumeration of all 6561 schedules (SPEC §6), on
//! instances drawn as in SPEC §7, both pushers.

use pushcore::hybrid::{HybridMpc, SearchSettings};
use pushcore::model::{wrap_angle, Model, PusherKind};
use pushcore::mpc::{MpcSettings, Schedule};
use pushcore::{nominal, State, Track};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.next().max(1e-300), self.next());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

fn sample(model: &Model, track: &Track, rng: &mut Rng) -> (f64, State) {
    let t = rng.next() * track.period().unwrap();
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

fn check(kind: PusherKind, instances: usize, seed: u64) {
    let model = Model::paper(kind);
    let track = Track::paper();
    let mut h = HybridMpc::new(model, track.clone(), MpcSettings::paper(kind), SearchSettings::default()).unwrap();
    let mut rng = Rng(seed);
    let mut labels_compared = 0;
    for _ in 0..instances {
        let (t, x) = sample(&model, &track, &mut rng);
        let sol = h.solve(t, &x).unwrap();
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
    check(PusherKind::Point, 20, 1);
}

#[test]
fn line_search_matches_enumeration() {
    check(PusherKind::Line, 20, 2);
}

#[test]
fn bad_states_are_errors_not_labels() {
    let kind = PusherKind::Point;
    let mut h = HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), SearchSettings::default())
        .unwrap();
    assert!(h.solve(1.0, &State::new(0.0, 0.0, f64::NAN, 0.0)).is_err());
    assert!(h.solve(1.0, &State::new(0.0, 0.0, 0.0, 0.06)).is_err());
    assert!(h.solve(f64::INFINITY, &State::zeros()).is_err());
}
