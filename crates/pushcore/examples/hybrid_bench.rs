//! Times the exact mode search on instances drawn as in model §7 and prints tables.
//!
//! `cargo run --release -p pushcore --example hybrid_bench -- [instances] [brute] [ablation]
//! [laps=L] [states=S] [charge=period] [noplain] [noloop | loops] [sequential]`
//!
//! * cold: every configuration solves the same instances, interleaved instance by instance
//!   (so machine noise hits them alike), without any previous label;
//! * `ablation`: the search refinements switched on one by one;
//! * `sequential`: the random states in sequence without forgetting in between, i.e. warm
//!   starts from unrelated states (what a push or a jump in time does to the warm start);
//! * `brute` also enumerates all 6561 schedules on the first few instances and compares;
//! * closed loop (unless `noloop`): the MIQP controller at 100 Hz on the built-in plant for
//!   `L` laps (default 1), exact and with budgets, next to learned modes at 250 Hz. Compute
//!   is charged as measured: the previous command holds until the new one is ready (a step
//!   slower than the period `T` is an overrun, applied from the next period); with
//!   `charge=period` as one full period of latency instead. `noplain` skips the run of the
//!   search before its refinements, `loops` the cold tables. The same loop then re-solves
//!   the first `S` (default 1500) of the exact run's states cold and
//!   warm, interleaved.

use pushcore::classifier::Classifier;
use pushcore::clock::Monotonic;
use pushcore::hybrid::{HybridMpc, SearchSettings, WarmStart};
use pushcore::mlp::{Expect, Mlp};
use pushcore::model::{wrap_angle, Model, PusherKind};
use pushcore::mpc::{Mpc, MpcSettings, Schedule};
use pushcore::plant::{Plant, PlantSettings};
use pushcore::rng::Rng;
use pushcore::sim::{Controller, SimSettings};
use pushcore::{nominal, State, Track};
use std::time::Instant;

/// A state drawn as in model §7: body-frame error, redrawn while the pusher is off the face.
fn sample(model: &Model, track: &Track, rng: &mut Rng) -> (f64, State) {
    let t = rng.uniform() * track.period().unwrap_or(10.0);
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
fn compare(
    kind: PusherKind,
    configs: &[(&str, SearchSettings, bool)],
    instances: &[(f64, State)],
    brute: bool,
    sequential: bool,
) {
    let model = Model::paper(kind);
    let track = Track::paper();
    let mut hs: Vec<HybridMpc> = configs
        .iter()
        .map(|(_, s, hint)| {
            let mut h = HybridMpc::new(model, track.clone(), MpcSettings::paper(kind), *s).unwrap();
            if *hint {
                h.set_classifier(classifier(kind)).unwrap();
            }
            h
        })
        .collect();
    let mut stats: Vec<Stats> = configs.iter().map(|_| Stats::default()).collect();
    for (k, (t, x)) in instances.iter().enumerate() {
        let mut first = None;
        for (h, st) in hs.iter_mut().zip(stats.iter_mut()) {
            if !sequential {
                h.forget();
            }
            let sol = h.solve_on(*t, x, &Monotonic).unwrap();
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
    for ((name, ..), s) in configs.iter().zip(&stats) {
        row(kind, name, s);
    }
}

fn classifier(kind: PusherKind) -> Option<Classifier> {
    let path = format!("{}/../../python/pushpy/models/{}.safetensors", env!("CARGO_MANIFEST_DIR"), kind.name());
    let seg = MpcSettings::paper(kind).segments;
    Mlp::load(path, &Expect { pusher: kind, segments: &seg }).ok().map(Classifier::new)
}

/// What one control step reports to the loop.
struct StepOut {
    command: pushcore::nalgebra::Vector3<f64>,
    /// Certified, proven gap (relative), QPs.
    search: Option<(bool, f64, usize)>,
}

/// How compute time is charged in closed loop.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Charge {
    /// One control period of latency, whatever the step took (conservative).
    Period,
    /// The measured compute time of each step: the previous command holds until the new
    /// one is ready (at the latest one period later).
    Measured,
}

#[derive(Default)]
struct LoopStats {
    step_ms: Vec<f64>,
    nodes: Vec<f64>,
    certified: usize,
    searches: usize,
    max_gap_rel: f64,
    overruns: usize,
    last_lap_mean_mm: f64,
    states: Vec<(f64, State)>,
}

/// The loop of `pushcore::sim::Sim::advance` (measure, clamp p onto the face, control, hold
/// the command for one period) without pushes, with the search's certificate at hand.
fn run_loop(
    kind: PusherKind,
    rate: f64,
    laps: f64,
    charge: Charge,
    mut ctrl: impl FnMut(f64, &State) -> StepOut,
) -> LoopStats {
    let model = Model::paper(kind);
    let track = Track::paper();
    let period = 1.0 / rate;
    let sim = SimSettings::default();
    let latency = if charge == Charge::Period { period } else { 0.0 };
    let mut ps = PlantSettings { latency, ..sim.plant };
    ps.pusher.kind = kind;
    let (xs0, _) = nominal(&model, &track, 0.0);
    let o = sim.start_offset;
    let mut plant = Plant::new(ps, &State::new(xs0[0] + o[0], xs0[1] + o[1], xs0[2] + o[2], xs0[3] + o[3])).unwrap();
    let lap = track.period().unwrap();
    let steps = (laps * lap * rate).round() as usize;
    let mut st = LoopStats::default();
    let (mut err_sum, mut err_n) = (0.0, 0usize);
    let mut prev = pushcore::nalgebra::Vector3::zeros();
    for k in 0..steps {
        let t = k as f64 * period;
        let x_true = plant.state();
        let mut x = plant.measure();
        x[3] = x[3].clamp(-model.p_max(), model.p_max());
        let start = Instant::now();
        let out = ctrl(t, &x);
        let sec = start.elapsed().as_secs_f64();
        match charge {
            Charge::Period => {
                plant.step(&out.command, period).unwrap();
            }
            Charge::Measured => {
                // The previous command holds while this one is computed; a step slower than
                // the period is applied from the next one.
                let d = sec.min(period);
                plant.step(&prev, d).unwrap();
                plant.step(&out.command, period - d).unwrap();
            }
        }
        prev = out.command;
        st.step_ms.push(sec * 1e3);
        st.overruns += (sec > period) as usize;
        if let Some((cert, gap, nodes)) = out.search {
            st.searches += 1;
            st.certified += cert as usize;
            st.max_gap_rel = st.max_gap_rel.max(gap);
            st.nodes.push(nodes as f64);
        }
        st.states.push((t, x));
        let (xs, _) = nominal(&model, &track, t);
        if t >= (laps - 1.0).max(0.0) * lap - 1e-9 {
            err_sum += (x_true[0] - xs[0]).hypot(x_true[1] - xs[1]);
            err_n += 1;
        }
    }
    st.last_lap_mean_mm = 1e3 * err_sum / err_n.max(1) as f64;
    st
}

fn loop_row(kind: PusherKind, name: &str, s: &LoopStats) {
    let nodes = if s.nodes.is_empty() {
        "-".to_string()
    } else {
        format!("{:.0} / {:.0}", pct(&s.nodes, 0.5), pct(&s.nodes, 0.99))
    };
    let cert = if s.searches == 0 {
        "-".to_string()
    } else {
        format!("{:.2} %", 100.0 * s.certified as f64 / s.searches as f64)
    };
    println!(
        "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.2e} | {:.2} |",
        kind.name(),
        name,
        s.step_ms.len(),
        pct(&s.step_ms, 0.5),
        pct(&s.step_ms, 0.99),
        pct(&s.step_ms, 1.0),
        s.overruns,
        nodes,
        cert,
        s.max_gap_rel,
        s.last_lap_mean_mm
    );
}

fn miqp(kind: PusherKind, search: SearchSettings, cls: bool) -> HybridMpc {
    let mut h = HybridMpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind), search).unwrap();
    if cls {
        h.set_classifier(classifier(kind)).unwrap();
    }
    h
}

fn miqp_step(h: &mut HybridMpc) -> impl FnMut(f64, &State) -> StepOut + '_ {
    move |t, x| {
        let (r, sol) = h.plan_on(t, x, &Monotonic).unwrap();
        let gap = sol.search.gap() / sol.search.objective.abs().max(1e-12);
        StepOut { command: r.command, search: Some((sol.search.certified, gap, sol.search.nodes)) }
    }
}

fn closed_loop(kind: PusherKind, laps: f64, max_states: usize, charge: Charge, plain_loop: bool) {
    let budget = SearchSettings { budget: Some(0.010), ..SearchSettings::default() };
    let has_cls = classifier(kind).is_some();
    let exact = run_loop(kind, 100.0, laps, charge, miqp_step(&mut miqp(kind, SearchSettings::default(), has_cls)));
    loop_row(kind, "MIQP 100 Hz, exact, warm (previous + classifier)", &exact);
    let b = run_loop(kind, 100.0, laps, charge, miqp_step(&mut miqp(kind, budget, has_cls)));
    loop_row(kind, "MIQP 100 Hz, 10 ms budget, warm", &b);
    let b5 = SearchSettings { budget: Some(0.005), ..SearchSettings::default() };
    let b5 = run_loop(kind, 100.0, laps, charge, miqp_step(&mut miqp(kind, b5, has_cls)));
    loop_row(kind, "MIQP 100 Hz, 5 ms budget, warm", &b5);
    if plain_loop {
        let plain = SearchSettings { budget: Some(0.010), ..SearchSettings::plain() };
        let p = run_loop(kind, 100.0, laps, charge, miqp_step(&mut miqp(kind, plain, false)));
        loop_row(kind, "MIQP 100 Hz, 10 ms budget, plain search (before)", &p);
    }
    if let Some(c) = classifier(kind) {
        let mpc = Mpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind)).unwrap();
        let mut ctl = Controller::Learned { mpc, classifier: c };
        let l = run_loop(kind, 250.0, laps, charge, |t, x| StepOut {
            command: ctl.step(t, x).unwrap().command,
            search: None,
        });
        loop_row(kind, "learned modes 250 Hz", &l);
    }
    if max_states == 0 {
        return;
    }
    // Cold and warm on the states of the exact run, interleaved state by state.
    let d = SearchSettings::default();
    let no_prior = SearchSettings { prior: false, ..d };
    let mut configs: Vec<(&str, HybridMpc, bool)> = vec![
        ("closed-loop states: plain, cold (before)", miqp(kind, SearchSettings::plain(), false), true),
        ("closed-loop states: cold", miqp(kind, d, false), true),
        ("closed-loop states: warm, previous shifted", miqp(kind, no_prior, false), false),
        ("closed-loop states: warm, previous shifted + classifier", miqp(kind, no_prior, has_cls), false),
        ("closed-loop states: warm, + prior dual bounds (default)", miqp(kind, d, has_cls), false),
    ];
    let mut stats: Vec<Stats> = configs.iter().map(|_| Stats::default()).collect();
    for (t, x) in exact.states.iter().take(max_states) {
        let mut first = None;
        for ((_, h, forget), st) in configs.iter_mut().zip(stats.iter_mut()) {
            if *forget {
                h.forget();
            }
            let sol = h.solve_on(*t, x, &Monotonic).unwrap();
            st.ms.push(sol.seconds * 1e3);
            st.nodes.push(sol.search.nodes as f64);
            st.certified += sol.search.certified as usize;
            let (s0, j0) = *first.get_or_insert((sol.schedule, sol.search.objective));
            if sol.schedule != s0 || (sol.search.objective - j0).abs() > 1e-9 * (1.0 + j0.abs()) {
                st.mismatches += 1;
            }
        }
    }
    for ((name, _, _), st) in configs.iter().zip(&stats) {
        row(kind, name, st);
    }
    let _ = Schedule::STICK;
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let brute = args.iter().any(|a| a == "brute");
    let ablation = args.iter().any(|a| a == "ablation");
    let plain = SearchSettings::plain();
    let cold = SearchSettings::default();
    let configs: Vec<(&str, SearchSettings, bool)> = if ablation {
        let a = SearchSettings { inherit: true, ..plain };
        let plain = SearchSettings { prior: false, ..plain };
        let b = SearchSettings { lex_prune: true, ..a };
        let c = SearchSettings { dual_bound: true, bound_tol: 0.0, ..b };
        let d = SearchSettings { warm: WarmStart { family: false, ..c.warm }, ..c };
        let e = SearchSettings { cutoff: true, bound_tol: 0.0, prior: false, ..d };
        let f = SearchSettings { bound_tol: 1e-8, ..e };
        vec![
            ("plain (before)", plain, false),
            ("+ inherited bounds", a, false),
            ("+ tie pruning", b, false),
            ("+ dual bounds", c, false),
            ("- family warm start", d, false),
            ("+ cutoffs", e, false),
            ("+ relaxations to 1e-8", f, false),
            ("+ relaxations to 1e-5 (= default)", SearchSettings { bound_tol: 1e-5, ..f }, false),
            ("+ the classifier's hint", SearchSettings { bound_tol: 1e-5, ..f }, true),
        ]
    } else {
        vec![
            ("plain (before)", plain, false),
            ("relaxations to 1e-8 (the former default)", SearchSettings { bound_tol: 1e-8, ..cold }, false),
            ("default (cold)", cold, false),
            ("default with the classifier's hint", cold, true),
        ]
    };
    let cold_n = if args.iter().any(|a| a == "loops") { 0 } else { n };
    let sequential = args.iter().any(|a| a == "sequential");
    header(if sequential {
        "Random states in sequence, each search warm-started from the last (unrelated) one"
    } else {
        "Cold search, model §7 random states (no previous label)"
    });
    for kind in [PusherKind::Point, PusherKind::Line].into_iter().filter(|_| cold_n > 0) {
        let model = Model::paper(kind);
        let track = Track::paper();
        let mut rng = Rng::new(7);
        let inst: Vec<(f64, State)> = (0..n).map(|_| sample(&model, &track, &mut rng)).collect();
        compare(kind, &configs, &inst, brute, sequential);
    }
    if args.iter().any(|a| a == "noloop") {
        return;
    }
    let laps: f64 = args.iter().find_map(|a| a.strip_prefix("laps=")).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let charge = if args.iter().any(|a| a == "charge=period") { Charge::Period } else { Charge::Measured };
    let how = match charge {
        Charge::Period => "compute charged as one period of latency",
        Charge::Measured => "compute charged as measured (the previous command holds until the new one is ready)",
    };
    println!("\nClosed loop, built-in plant, {laps} lap(s), {how}\n");
    println!(
        "| pusher | controller | steps | step median ms | p99 ms | max ms | overruns | QPs median / p99 | certified | max gap (rel) | last-lap mean error mm |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let states: usize =
        args.iter().find_map(|a| a.strip_prefix("states=")).and_then(|s| s.parse().ok()).unwrap_or(1500);
    let plain_loop = !args.iter().any(|a| a == "noplain");
    for kind in [PusherKind::Point, PusherKind::Line] {
        closed_loop(kind, laps, states, charge, plain_loop);
    }
}
