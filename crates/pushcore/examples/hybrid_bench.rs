//! Times the exact mode search on instances drawn as in SPEC §7 and prints a table.
//!
//! `cargo run --release -p pushcore --example hybrid_bench -- [instances] [brute]`
//! (`brute` also enumerates all 6561 schedules on the first few instances and compares).

use pushcore::hybrid::{HybridMpc, SearchSettings};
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

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 - 1.0) * q).round() as usize]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let brute = args.iter().any(|a| a == "brute");
    println!("| pusher | instances | median ms | p95 ms | median nodes | p95 nodes | certified | labels/s (1 core) |");
    println!("|---|---|---|---|---|---|---|---|");
    for kind in [PusherKind::Point, PusherKind::Line] {
        let model = Model::paper(kind);
        let track = Track::paper();
        let mut h = HybridMpc::new(model, track.clone(), MpcSettings::paper(kind), SearchSettings::default()).unwrap();
        let mut rng = Rng(7);
        let (mut times, mut nodes, mut cert) = (vec![], vec![], 0);
        for k in 0..n {
            let (t, x) = sample(&model, &track, &mut rng);
            let sol = h.solve(t, &x).unwrap();
            times.push(sol.seconds * 1e3);
            nodes.push(sol.search.nodes as f64);
            cert += sol.search.certified as usize;
            if brute && k < 3 {
                let (lab, j, _) = h.enumerate(t, &x).unwrap().unwrap();
                println!("  brute: {} {:.9} vs search {} {:.9}", lab, j, sol.schedule.unwrap(), sol.search.objective);
            }
        }
        let total: f64 = times.iter().sum();
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.0} | {:.0} | {}/{} | {:.0} |",
            kind.name(),
            n,
            pct(&mut times.clone(), 0.5),
            pct(&mut times.clone(), 0.95),
            pct(&mut nodes.clone(), 0.5),
            pct(&mut nodes, 0.95),
            cert,
            n,
            1e3 * n as f64 / total
        );
    }
}
