//! Closed-loop laps of the paper's 8-track on the built-in plant, from Rust alone.
//!
//! ```text
//! cargo run --release -p pushcore --example laps                         # 1 lap, point, learned
//! cargo run --release -p pushcore --example laps -- --pusher line --laps 7
//! cargo run --release -p pushcore --example laps -- --controller fom --model none
//! ```
//!
//! Options: `--pusher point|line`, `--controller learned|miqp|fom|stick`, `--laps N`,
//! `--rate HZ`, `--model PATH` (default: the shipped model of the pusher). It runs what
//! `pushpy laps` runs (model §9: start offset 2 cm / 0.1 rad, 250 Hz, default MPC settings)
//! and prints the metrics of the last lap.

use pushcore::classifier::Classifier;
use pushcore::controller::{Controller, ControllerKind};
use pushcore::hybrid::{HybridMpc, SearchSettings};
use pushcore::mlp::{Expect, Mlp};
use pushcore::sim::{Sim, SimSettings, Trace};
use pushcore::{Model, Mpc, MpcSettings, PusherKind, Track};
use std::path::PathBuf;
use std::process::ExitCode;

struct Args {
    pusher: PusherKind,
    controller: ControllerKind,
    laps: f64,
    rate: f64,
    model: Option<PathBuf>,
}

fn parse() -> Result<Args, String> {
    let mut a =
        Args { pusher: PusherKind::Point, controller: ControllerKind::Learned, laps: 1.0, rate: 250.0, model: None };
    let mut model_given = false;
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--pusher" => a.pusher = PusherKind::parse(&value()?).map_err(|e| e.to_string())?,
            "--controller" => a.controller = ControllerKind::parse(&value()?).map_err(|e| e.to_string())?,
            "--laps" => a.laps = number(&flag, &value()?)?,
            "--rate" => a.rate = number(&flag, &value()?)?,
            "--model" => {
                let v = value()?;
                model_given = true;
                a.model = (v != "none").then(|| PathBuf::from(v));
            }
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown option {other}")),
        }
    }
    if !model_given {
        a.model = Some(shipped_model(a.pusher));
    }
    Ok(a)
}

fn number(flag: &str, v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("{flag} must be a positive number, got {v:?}")),
    }
}

/// The model shipped in the Python package (`python/pushpy/models/`).
fn shipped_model(kind: PusherKind) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../python/pushpy/models")
        .join(format!("{}.safetensors", kind.name()))
}

fn controller(a: &Args) -> Result<Controller, String> {
    let settings = MpcSettings::default_for(a.pusher);
    let mpc = || Mpc::new(Model::paper(a.pusher), Track::paper(), settings.clone()).map_err(|e| e.to_string());
    Ok(match a.controller {
        ControllerKind::Learned => {
            let path = a.model.as_ref().ok_or("the learned controller needs a model (--model PATH)")?;
            let expect = Expect { pusher: a.pusher, segments: &settings.segments };
            let mlp = Mlp::load(path, &expect).map_err(|e| format!("{}: {e}", path.display()))?;
            Controller::Learned { mpc: mpc()?, classifier: Classifier::new(mlp) }
        }
        ControllerKind::Miqp => Controller::Miqp(
            HybridMpc::new(Model::paper(a.pusher), Track::paper(), settings.clone(), SearchSettings::default())
                .map_err(|e| e.to_string())?,
        ),
        ControllerKind::Fom => Controller::Fom(mpc()?),
        ControllerKind::Stick => Controller::Stick(mpc()?),
    })
}

/// Position error per row [m].
fn position_errors(tr: &Trace) -> Vec<f64> {
    (0..tr.len()).map(|k| (tr.x[4 * k] - tr.x_star[4 * k]).hypot(tr.x[4 * k + 1] - tr.x_star[4 * k + 1])).collect()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> ExitCode {
    let a = match parse() {
        Ok(a) => a,
        Err(msg) => {
            if !msg.is_empty() {
                eprintln!("error: {msg}");
            }
            eprintln!("usage: laps [--pusher point|line] [--controller learned|miqp|fom|stick] [--laps N] [--rate HZ] [--model PATH|none]");
            return ExitCode::from(2);
        }
    };
    let ctrl = match controller(&a) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let track = Track::paper();
    let lap = track.period().expect("the 8-track is periodic");
    let mut sim = SimSettings { duration: a.laps * lap, rate: a.rate, ..SimSettings::default() };
    sim.plant.pusher.kind = a.pusher;
    let trace = match Sim::new(ctrl, track, sim).and_then(Sim::run) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let err = position_errors(&trace);
    let last: Vec<f64> =
        (0..trace.len()).filter(|&k| trace.t[k] >= trace.t[trace.len() - 1] - lap).map(|k| err[k]).collect();
    let mean = last.iter().sum::<f64>() / last.len() as f64;
    let max = last.iter().copied().fold(0.0, f64::max);
    let rms = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
    let mut ct: Vec<f64> = trace.compute_time.clone();
    let sticking = trace.contact.iter().filter(|&&c| c == 0).count() as f64 / trace.len() as f64;
    let stops = trace.fallback.iter().filter(|&&f| f == 2).count();
    println!(
        "{} pusher, {} controller, {} laps at {} Hz, built-in plant",
        a.pusher.name(),
        a.controller.name(),
        a.laps,
        a.rate
    );
    println!("  last-lap position error   mean {:.3} mm, max {:.3} mm", 1e3 * mean, 1e3 * max);
    println!("  whole-run RMS error       {:.3} mm", 1e3 * rms);
    println!(
        "  step compute time         p50 {:.3} ms, p99 {:.3} ms",
        1e3 * percentile(&mut ct, 0.5),
        1e3 * percentile(&mut ct, 0.99)
    );
    println!("  sticking share            {:.1} %", 100.0 * sticking);
    println!("  safe stops                {stops}");
    ExitCode::SUCCESS
}
