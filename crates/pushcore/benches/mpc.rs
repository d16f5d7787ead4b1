//! One control step of the convex MPC (model §5), point and line pusher on the square and the
//! point pusher on the disk (model §11): the in-place update path against a freshly
//! constructed solver, plus a closed-loop latency report (p50 / p99 / max over 2000 steps
//! along the 8-track, and the disk's p99 over the square's measured in the same run) printed
//! before the criterion runs.
//!
//! `cargo bench -p pushcore --bench mpc` (add `-- --quick` for a short run).

use criterion::{criterion_group, Criterion};
use pushcore::mpc::{Mpc, MpcSettings, Schedule, ScheduleSource};
use pushcore::{nominal, Model, PusherKind, State, Track};
use std::hint::black_box;
use std::time::Instant;

const KINDS: [PusherKind; 2] = [PusherKind::Point, PusherKind::Line];

/// States along the track with a fixed pattern of errors, for repeatable benches.
fn samples(c: &Mpc, n: usize) -> Vec<(f64, State)> {
    let lap = c.track().period().unwrap();
    (0..n)
        .map(|k| {
            let t = lap * k as f64 / n as f64;
            let (mut x, _) = nominal(c.model(), c.track(), t);
            let s = (k as f64 * 0.7).sin();
            x[0] += 0.01 * s;
            x[1] += 0.02 * (k as f64 * 1.3).cos();
            x[2] += 0.2 * s;
            x[3] = (x[3] + 0.01 * (k as f64 * 0.9).sin()).clamp(-0.02, 0.02);
            (t, x)
        })
        .collect()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Latency along a closed loop on the controller's own model (Euler) at 50 Hz: 2000 steps
/// = 40 s, more than a lap, so the lobe switch is included; start offset of model §9.
/// The loop is driven by the family-of-modes controller, whose chosen schedule stands in
/// for a learned prediction: per step the given-schedule step is timed with that schedule
/// (what the learned-mode controller costs), and so are the family step itself and a
/// fresh-solver solve of the same schedule. Returns `[p50, p99, max]` in ms for each, and
/// the mean IPM iterations per QP of the given-schedule step.
/// `[p50, p99, max]` [ms].
type Quantiles = [f64; 3];

fn latency(model: Model, settings: &MpcSettings) -> ([Quantiles; 3], f64) {
    let mk = || Mpc::new(model, Track::paper(), settings.clone()).unwrap();
    let (mut given, mut family, mut fresh) = (mk(), mk(), mk());
    let dt = 0.02;
    let (mut x, _) = nominal(given.model(), given.track(), 0.0);
    x[1] += 0.02;
    x[2] += 0.1;
    let mut times = [vec![], vec![], vec![]];
    let (mut iters, mut solves) = (0u64, 0u64);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let t0 = Instant::now();
        let f = family.plan(t, &x, ScheduleSource::Family).unwrap();
        times[1].push(t0.elapsed().as_secs_f64() * 1e3);
        let (u0, sched) = (f.u0, f.schedule_used.unwrap_or(Schedule::STICK));
        let t0 = Instant::now();
        let r = given.plan(t, &x, ScheduleSource::Given(sched)).unwrap();
        times[0].push(t0.elapsed().as_secs_f64() * 1e3);
        iters += r.iterations as u64;
        solves += r.qp_solves as u64;
        let t0 = Instant::now();
        black_box(fresh.solve_qp_fresh(t, &x, &sched).unwrap());
        times[2].push(t0.elapsed().as_secs_f64() * 1e3);
        x += dt * given.model().f(&x, &u0);
        let pm = given.model().p_max();
        x[3] = x[3].clamp(-pm, pm);
    }
    let stats = times.map(|mut v| {
        v.sort_by(f64::total_cmp);
        [percentile(&v, 0.5), percentile(&v, 0.99), *v.last().unwrap()]
    });
    (stats, iters as f64 / solves as f64)
}

fn report() {
    println!("closed-loop latency per control step [ms], 2000 steps (p50 / p99 / max):");
    type Tweak = fn(&mut MpcSettings);
    let variants: [(&str, Tweak); 3] = [
        ("default (tol 1e-8, no IR)", |_| {}),
        ("iterative refinement on", |s| s.iterative_refinement = true),
        ("tol 1e-6", |s| {
            s.tol_gap_abs = 1e-6;
            s.tol_gap_rel = 1e-6;
            s.tol_feas = 1e-6;
        }),
    ];
    let models =
        [("point", Model::paper(PusherKind::Point)), ("line", Model::paper(PusherKind::Line)), ("disk", Model::disk())];
    let mut p99 = [0.0; 3];
    for (i, (label, model)) in models.into_iter().enumerate() {
        for (j, (name, tweak)) in variants.into_iter().enumerate() {
            let mut s = MpcSettings::paper(model.kind());
            tweak(&mut s);
            let (st, it) = latency(model, &s);
            if j == 0 {
                p99[i] = st[0][1];
            }
            let f = |v: [f64; 3]| format!("{:.3} / {:.3} / {:.3}", v[0], v[1], v[2]);
            println!(
                "  {label:5} {name:25}: given schedule {}  ({it:.1} it/QP) | family {} | fresh solver {}",
                f(st[0]),
                f(st[1]),
                f(st[2])
            );
        }
    }
    println!("  disk / square (point pusher) given-schedule p99: {:.2}x", p99[2] / p99[0]);
}

fn bench_step(cr: &mut Criterion) {
    let disk = Mpc::new(Model::disk(), Track::paper(), MpcSettings::paper(PusherKind::Point)).unwrap();
    let all = KINDS.map(|k| (k.name(), Mpc::paper(k).unwrap()));
    for (name, mut c) in all.into_iter().chain([("disk", disk)]) {
        let xs = samples(&c, 64);
        let given = Schedule::parse("10000000").unwrap();
        let mut k = 0;
        cr.bench_function(&format!("{name}/step_update"), |b| {
            b.iter(|| {
                let (t, x) = &xs[k % xs.len()];
                k += 1;
                black_box(c.plan(*t, x, ScheduleSource::Given(given)).unwrap().u0)
            })
        });
        cr.bench_function(&format!("{name}/step_fresh_setup"), |b| {
            b.iter(|| {
                let (t, x) = &xs[k % xs.len()];
                k += 1;
                black_box(c.solve_qp_fresh(*t, x, &given).unwrap().u0)
            })
        });
        // The exact search's inner call: same (t, x), another schedule.
        let (t, x) = xs[5];
        cr.bench_function(&format!("{name}/solve_qp_same_state"), |b| {
            b.iter(|| {
                k += 1;
                let s = Schedule::from_index(k % pushcore::mpc::N_SCHEDULES).unwrap();
                black_box(c.solve_qp(t, &x, &s).unwrap().objective)
            })
        });
    }
}

criterion_group!(benches, bench_step);

fn main() {
    report();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
