//! Times the exact mode search on instances drawn as in SPEC §7 and prints tables.
//!
//! `cargo run --release -p pushcore --example hybrid_bench -- [instances] [brute] [ablation]`
//!
//! * cold: every configuration solves the same instances, interleaved instance by instance
//!   (so machine noise hits them alike), without any previous label;
//! * `ablation`: the search refinements switched on one by one;
//! * `brute` also enumerates all 6561 schedules on the first few instances and compares.

use pushcore::hybrid::{HybridMpc, SearchSettings, WarmStart};
use pushcore::model::{wrap_angle, Model, PusherKind};
use pushcore::mpc::MpcSettings;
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

/// A state drawn as in SPEC §7: body-frame error, redrawn while the pusher is off the face.
fn sample(model: &Model, track: &Track, rng: &mut Rng) -> (f64, State) {
    let t = rng.next() * track.period().unwrap_or(10.0);
    let (xs, _) = nominal(model, track, t);
    let std = [0.03, 0.03, 0.4, 0.025];
    loop {
        let e: Vec<f64> = std.iter().map(|s| s * rng.normal()).collect();
        if (xs[3] + e[3]).abs() > model.p_max() {
            continue;
        }
        let (s, c) = xs[2].sin_cos();
        let x = State::new(
            xs[0] + c * e[0] - s * e[1],
            xs[1] + s * e[0] + c * e[1],
            wrap_angle(xs[2] + e[2]),
            xs[3] + e[3],
        );
        return (t, x);
    }
}

fn pct(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

#[derive(Default)]
struct Stats {
    ms: Vec<f64>,
    nodes: Vec<f64>,
    certified: usize,
    mismatches: usize,
}

fn row(kind: PusherKind, name: &str, s: &Stats) {
    let n = s.ms.len();
    let total: f64 = s.ms.iter().sum();
    println!(
        "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.0} | {}/{} | {} | {:.0} |",
        kind.name(),
        name,
        n,
        pct(&s.ms, 0.5),
        pct(&s.ms, 0.95),
        s.nodes.iter().sum::<f64>() / n as f64,
        pct(&s.nodes, 0.5),
        pct(&s.nodes, 0.95),
        s.certified,
        n,
        s.mismatches,
        1e3 * n as f64 / total
    );
}

fn header(title: &str) {
    println!("\n{title}\n");
    println!(
        "| pusher | search | instances | median ms | p95 ms | mean QPs | median QPs | p95 QPs | certified | label/objective mismatches vs first row | labels/s (1 core) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
}

/// Solves every instance with every configuration, interleaved, and compares labels and
/// objectives with the first configuration.
fn compare(kind: PusherKind, configs: &[(&str, SearchSettings)], instances: &[(f64, State)], brute: bool) {
    let model = Model::paper(kind);
    let track = Track::paper();
    let mut hs: Vec<HybridMpc> = configs
        .iter()
        .map(|(_, s)| HybridMpc::new(model, track.clone(), MpcSettings::paper(kind), *s).unwrap())
        .collect();
    let mut stats: Vec<Stats> = configs.iter().map(|_| Stats::default()).collect();
    for (k, (t, x)) in instances.iter().enumerate() {
        let mut first = None;
        for (h, st) in hs.iter_mut().zip(stats.iter_mut()) {
            h.forget();
            let sol = h.solve(*t, x).unwrap();
            st.ms.push(sol.seconds * 1e3);
            st.nodes.push(sol.search.nodes as f64);
            st.certified += sol.search.certified as usize;
            match first {
                None => first = Some((sol.schedule, sol.search.objective)),
                Some((s0, j0)) => {
                    let j: f64 = sol.search.objective;
                    if s0 != sol.schedule || (j - j0).abs() > 1e-9 * (1.0 + j0.abs()) {
                        st.mismatches += 1;
                    }
                }
            }
        }
        if brute && k < 3 {
            let (lab, j, _) = hs[0].enumerate(*t, x).unwrap().unwrap();
            println!("  brute: {} {:.9} vs search {:?} {:.9}", lab, j, first.unwrap().0, first.unwrap().1);
        }
    }
    for ((name, _), s) in configs.iter().zip(&stats) {
        row(kind, name, s);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let brute = args.iter().any(|a| a == "brute");
    let ablation = args.iter().any(|a| a == "ablation");
    let plain = SearchSettings::plain();
    let cold = SearchSettings::default();
    let configs: Vec<(&str, SearchSettings)> = if ablation {
        let a = SearchSettings { inherit: true, ..plain };
        let b = SearchSettings { lex_prune: true, ..a };
        let c = SearchSettings { dual_bound: true, bound_tol: 0.0, ..b };
        let d = SearchSettings { warm: WarmStart { family: false, ..c.warm }, ..c };
        let e = SearchSettings { cutoff: true, bound_tol: 0.0, ..d };
        vec![
            ("plain (before)", plain),
            ("+ inherited bounds", a),
            ("+ tie pruning", b),
            ("+ dual bounds", c),
            ("- family warm start", d),
            ("+ cutoffs", e),
            ("+ relaxations to 1e-8 (= default)", SearchSettings { bound_tol: 1e-8, ..e }),
        ]
    } else {
        vec![("plain (before)", plain), ("default (cold)", cold)]
    };
    header("Cold search, SPEC §7 random states (no previous label)");
    for kind in [PusherKind::Point, PusherKind::Line] {
        let model = Model::paper(kind);
        let track = Track::paper();
        let mut rng = Rng(7);
        let inst: Vec<(f64, State)> = (0..n).map(|_| sample(&model, &track, &mut rng)).collect();
        compare(kind, &configs, &inst, brute);
    }
}
