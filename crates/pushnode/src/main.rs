//! `pushpy-node`: the controller node (docs/node.md). `pushpy serve` writes its
//! configuration and starts it; it can be started by hand:
//!
//! ```text
//! pushpy-node --print-config > node.json    # the defaults
//! pushpy-node --config node.json            # run; Ctrl-C ramps down, stops, writes the summary
//! ```
//!
//! Threads: the control loop (paced by the clock, steps the robot layer, publishes the
//! command: nothing in the step allocates, and the count says so; after the publish it
//! applies a pending goal, whose planner's construction allocates, once per goal), the goal
//! planner (`goal_planner = "thread"`: it plans what the loop asks, and the loop follows its
//! replies from the period they arrive in), Zenoh's own (they decode measurements into the
//! newest-measurement slot and goals into the goal slot), and the main thread (live view,
//! status, goal replies on stdout, summary).

use pushcore::counting as alloc;
use pushcore::goal::GoalPusher;
use pushcore::robot::{PlanReply, PlanRequest};
use pushcore::task::GoalTask;
use pushnode::clock::{self, ClockKind};
use pushnode::config::NodeConfig;
use pushnode::config::PlannerPlace;
use pushnode::runtime::{self, Incoming, Node, Order, StepRecord, PHASE_NAMES};
use pushnode::stats::Histogram;
use pushnode::view;
use pushnode::view::GoalScene;
use pushnode::wire::{Goal, Measurement, WireError, GOAL_CLEAR};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use zenoh::Wait;

#[global_allocator]
static ALLOC: alloc::Counting = alloc::Counting;

static STOP: AtomicBool = AtomicBool::new(false);

/// QP solves after which the step's allocations count as the loop's own (before: warm-up).
const WARMUP_SOLVES: u64 = 20;

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn install_signals() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { libc::signal(sig, on_signal as *const () as libc::sighandler_t) };
    }
}

/// What Zenoh's threads leave for the control loop.
#[derive(Default)]
struct Inbox {
    newest: Option<Incoming>,
    received: u64,
    duplicates: u64,
    out_of_order: u64,
    wrong_size: u64,
    wrong_header: u64,
    wrong_version: u64,
}

/// The node's answer to one goal message.
#[derive(Debug, Clone, PartialEq)]
struct GoalReply {
    seq: u32,
    accepted: bool,
    /// `"goal"` or `"clear"` (`None`: not decoded).
    action: Option<&'static str>,
    /// Why it was refused.
    reason: Option<String>,
}

/// Goal messages: the newest not yet applied, and the answers.
#[derive(Default)]
struct GoalInbox {
    pending: Option<Goal>,
    received: u64,
    accepted: u64,
    rejected: u64,
    /// The message answered last, sent again (until the sender saw the answer): ignored.
    duplicates: u64,
    last: Option<GoalReply>,
    /// Answers so far (the main thread logs each new one).
    replies: u64,
}

impl GoalInbox {
    fn answer(&mut self, reply: GoalReply) {
        if reply.accepted {
            self.accepted += 1;
        } else {
            self.rejected += 1;
        }
        self.last = Some(reply);
        self.replies += 1;
    }
}

/// Points of a transit path the view is given (the planner's are far fewer).
const GOAL_PATH_MAX: usize = 512;

/// What the control loop sends the goal planner's thread.
enum PlannerJob {
    /// A new goal's planner (the robot layer's copy).
    Goal(Box<GoalPusher>),
    /// Plan from a measurement.
    Plan(PlanRequest),
}

/// What the goal planner's thread measures.
struct PlannerStats {
    calls: u64,
    compute: Histogram,
}

/// The goal planner's thread: plans each request with the latest goal's planner.
fn planner_thread(
    jobs: std::sync::mpsc::Receiver<PlannerJob>,
    replies: std::sync::mpsc::SyncSender<PlanReply>,
    stats: Arc<Mutex<PlannerStats>>,
) {
    let mut planner: Option<Box<GoalPusher>> = None;
    while let Ok(job) = jobs.recv() {
        match job {
            PlannerJob::Goal(p) => planner = Some(p),
            PlannerJob::Plan(req) => {
                let Some(p) = planner.as_mut() else { continue };
                let start = std::time::Instant::now();
                let reply = PlanReply::compute(p, req);
                if let Ok(mut s) = stats.lock() {
                    s.calls += 1;
                    s.compute.add(start.elapsed().as_secs_f64());
                }
                if replies.send(reply).is_err() {
                    return;
                }
            }
        }
    }
}

/// What the control loop measures (the main thread reads it for the status).
struct LoopStats {
    steps: u64,
    misses: u64,
    jitter: Histogram,
    step_time: Histogram,
    tick_to_sent: Histogram,
    arrival_to_sent: Histogram,
    stamp_to_arrival: Histogram,
    error: Histogram,
    step_allocs: u64,
    warmup_allocs: u64,
    qp_solves: u64,
    transport_allocs: u64,
    publish_errors: u64,
    searches: u64,
    certified: u64,
    gap_max: f64,
    counters: runtime::Counters,
    last: Option<StepRecord>,
    last_jitter: f64,
    in_contact: bool,
    done: bool,
    /// The goal task run now and its planner's outline (set when a goal is applied).
    goal: Option<(GoalTask, Vec<[f64; 2]>)>,
    /// The last transit path (capacity [`GOAL_PATH_MAX`], filled without allocating).
    goal_path: Vec<[f64; 2]>,
    /// The goal task's last step (kept through stale and stopped periods).
    last_goal: Option<pushcore::robot::GoalOutput>,
}

impl LoopStats {
    fn new() -> Self {
        let h = || Histogram::new(1e-5, 20_000);
        Self {
            steps: 0,
            misses: 0,
            jitter: h(),
            step_time: h(),
            tick_to_sent: h(),
            arrival_to_sent: h(),
            stamp_to_arrival: Histogram::new(1e-5, 100_000),
            error: Histogram::new(1e-6, 100_000),
            step_allocs: 0,
            warmup_allocs: 0,
            qp_solves: 0,
            transport_allocs: 0,
            publish_errors: 0,
            searches: 0,
            certified: 0,
            gap_max: 0.0,
            counters: runtime::Counters::default(),
            last: None,
            last_jitter: 0.0,
            in_contact: false,
            done: false,
            goal: None,
            goal_path: Vec::with_capacity(GOAL_PATH_MAX),
            last_goal: None,
        }
    }
}

fn status_json(
    cfg: &NodeConfig,
    inbox: &Inbox,
    goals: &GoalInbox,
    s: &LoopStats,
    planner: Option<&PlannerStats>,
    refused: &[String],
    port: Option<u16>,
) -> serde_json::Value {
    let last = s.last.as_ref();
    let phase = last.map_or("waiting", |r| PHASE_NAMES.get(r.command.phase as usize).copied().unwrap_or("unknown"));
    let phases: serde_json::Map<String, serde_json::Value> = PHASE_NAMES
        .iter()
        .zip(s.counters.phases.iter())
        .map(|(n, c)| ((*n).to_string(), serde_json::json!(c)))
        .collect();
    let goal_out = s.last_goal;
    let goal = serde_json::json!({
        "pose": s.goal.as_ref().map(|(g, _)| g.goal),
        "tolerance": s.goal.as_ref().map(|(g, _)| g.tolerance),
        "phase": goal_out.map(|g| g.phase.as_str()),
        "reached": goal_out.is_some_and(|g| g.reached),
        "error": goal_out.map(|g| g.error),
        "received": goals.received,
        "accepted": goals.accepted,
        "rejected": goals.rejected,
        "duplicates": goals.duplicates,
        "planner": match cfg.goal_planner { PlannerPlace::Thread => "thread", PlannerPlace::Loop => "loop" },
        "planner_calls": planner.map(|p| p.calls),
        "planner_ms": planner.map(|p| p.compute.summary_ms()),
        "last": goals.last.as_ref().map(|l| serde_json::json!({
            "seq": l.seq, "accepted": l.accepted, "action": l.action, "reason": l.reason,
        })),
    });
    serde_json::json!({
        "version": 1,
        "state": if s.done { "finished" } else { phase },
        "task": if s.goal.is_some() { "goal" } else { "track" },
        "goal": goal,
        "track_time": last.map(|r| r.t).filter(|t| t.is_finite()),
        "controller": cfg.controller.kind.name(),
        "pusher": cfg.controller.pusher.kind.name(),
        "rate": cfg.rate,
        "steps": s.steps,
        "deadline_misses": s.misses,
        "miss_share": if s.steps > 0 { s.misses as f64 / s.steps as f64 } else { 0.0 },
        "jitter_ms": s.jitter.summary_ms(),
        "step_ms": s.step_time.summary_ms(),
        "tick_to_sent_ms": s.tick_to_sent.summary_ms(),
        "arrival_to_sent_ms": s.arrival_to_sent.summary_ms(),
        "stamp_to_arrival_ms": s.stamp_to_arrival.summary_ms(),
        "error_mm": {
            "mean": if s.error.count() > 0 { Some(1e3 * s.error.mean()) } else { None },
            "max": if s.error.count() > 0 { Some(1e3 * s.error.max()) } else { None },
        },
        "measurements": {
            "received": inbox.received,
            "used": s.counters.used,
            "duplicates": inbox.duplicates + s.counters.duplicates,
            "out_of_order": inbox.out_of_order + s.counters.out_of_order,
            "wrong_size": inbox.wrong_size,
            "wrong_header": inbox.wrong_header,
            "wrong_version": inbox.wrong_version,
        },
        "stale_events": s.counters.stale_events,
        "stale_reaction_max_ms": 1e3 * s.counters.stale_reaction_max,
        "stop_reaction_max_ms": 1e3 * s.counters.stop_reaction_max,
        "acquisitions": s.counters.acquisitions,
        "phases": phases,
        "in_contact": s.in_contact,
        "allocations": {
            "step": s.step_allocs,
            "warmup": s.warmup_allocs,
            "qp_solves": s.qp_solves,
            "transport": s.transport_allocs,
        },
        "publish_errors": s.publish_errors,
        "search": {
            "steps": s.searches,
            "certified_share": if s.searches > 0 { Some(s.certified as f64 / s.searches as f64) } else { None },
            "gap_max": if s.searches > 0 { Some(s.gap_max) } else { None },
        },
        "thread_settings_refused": refused,
        "foxglove_port": port,
    })
}

/// Writes `text` to `path` through a temporary file renamed into place.
fn write_atomic(path: &std::path::Path, text: &str) -> Result<(), String> {
    let tmp = path.with_extension("json.part");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

fn zenoh_config(cfg: &NodeConfig) -> Result<zenoh::Config, String> {
    let mut z = zenoh::Config::default();
    let json = |v: &serde_json::Value| v.to_string();
    let set = |z: &mut zenoh::Config, k: &str, v: String| z.insert_json5(k, &v).map_err(|e| format!("zenoh {k}: {e}"));
    set(&mut z, "mode", json(&serde_json::json!("peer")))?;
    set(&mut z, "listen/endpoints", json(&serde_json::json!(cfg.transport.listen)))?;
    set(&mut z, "connect/endpoints", json(&serde_json::json!(cfg.transport.connect)))?;
    set(&mut z, "scouting/multicast/enabled", "false".into())?;
    Ok(z)
}

/// A line on stdout (the events a supervisor reads); a closed pipe is not an error.
fn say(v: &serde_json::Value) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{v}");
    let _ = out.flush();
}

fn usage() -> ExitCode {
    eprintln!(
        "usage: pushpy-node (--config FILE|- | --config-json JSON) [--check | --measure-step SECONDS | --replay FILE|-] | --print-config"
    );
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut config_path = None;
    let mut config_json: Option<String> = None;
    let mut check_only = false;
    let mut measure: Option<f64> = None;
    let mut replay_from: Option<String> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--print-config" => {
                match serde_json::to_string_pretty(&NodeConfig::default()) {
                    Ok(s) => println!("{s}"),
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::FAILURE;
                    }
                }
                return ExitCode::SUCCESS;
            }
            "--config" => match it.next() {
                Some(p) => config_path = Some(p.clone()),
                None => return usage(),
            },
            "--config-json" => match it.next() {
                Some(j) => config_json = Some(j.clone()),
                None => return usage(),
            },
            "--check" => check_only = true,
            "--measure-step" => match it.next().and_then(|v| v.parse::<f64>().ok()) {
                Some(v) if v.is_finite() && v > 0.0 && v <= 600.0 => measure = Some(v),
                _ => {
                    eprintln!("error: --measure-step needs a duration in (0, 600] s of track time");
                    return usage();
                }
            },
            "--replay" => match it.next() {
                Some(p) => replay_from = Some(p.clone()),
                None => return usage(),
            },
            "-h" | "--help" => return usage(),
            other => {
                eprintln!("error: unknown option {other}");
                return usage();
            }
        }
    }
    let (path, text) = match (config_path, config_json) {
        (Some(p), None) => (p, None),
        (None, Some(j)) => ("--config-json".to_string(), Some(j)),
        _ => return usage(),
    };
    let text = if let Some(t) = text {
        t
    } else if path == "-" {
        let mut s = String::new();
        if let Err(e) = std::io::Read::read_to_string(&mut std::io::stdin(), &mut s) {
            eprintln!("error: stdin: {e}");
            return ExitCode::from(2);
        }
        s
    } else {
        match std::fs::read_to_string(&path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {path}: {e}");
                return ExitCode::from(2);
            }
        }
    };
    let cfg = match NodeConfig::from_json(&text) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {path}: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(src) = replay_from {
        return match replay(&cfg, &src) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    if let Some(seconds) = measure {
        return match measure_step(&cfg, seconds) {
            Ok(v) => {
                say(&v);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    match run(cfg, check_only) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The configured track (default: the paper's 8-track), prepared.
fn track_of(cfg: &NodeConfig) -> Result<pushcore::Track, String> {
    cfg.controller.track.clone().unwrap_or_else(pushcore::Track::paper).prepared().map_err(|e| e.to_string())
}

fn build_node(cfg: &NodeConfig) -> Result<Node, String> {
    let (ctrl, accepted) = cfg.controller.build().map_err(|e| e.to_string())?;
    if !accepted.is_empty() {
        eprintln!("warning: using a model that does not match the controller: {}", accepted.join("; "));
    }
    let track = track_of(cfg)?;
    let robot_settings = pushcore::robot::RobotSettings { period: 1.0 / cfg.rate, ..cfg.robot };
    let robot = pushcore::robot::Robot::new(ctrl, robot_settings).map_err(|e| e.to_string())?;
    let duration = cfg.duration.unwrap_or(f64::INFINITY);
    Ok(Node::new(robot, track, 1.0 / cfg.rate, duration, cfg.watchdog))
}

/// The step's compute time on this machine: the node's own step (the configured controller,
/// robot layer and watchdog) against the built-in plant, `seconds` of track time, one step a
/// period as the loop runs it (a step after a sleep is slower than one after another: colder
/// caches) and at the loop's priority (`SCHED_FIFO` when configured and granted), without
/// the transport. `pushpy serve --measure-step` and the real-time tests use it to pick a
/// control rate the machine keeps.
fn measure_step(cfg: &NodeConfig, seconds: f64) -> Result<serde_json::Value, String> {
    use pushcore::nalgebra::Vector3;
    let mut node = build_node(cfg)?;
    let refused = clock::tune_thread(cfg.realtime, cfg.priority);
    let track = track_of(cfg)?;
    let model = *node.model();
    let (x0, _) = pushcore::nominal(&model, &track, 0.0);
    let settings =
        pushcore::PlantSettings { slider: cfg.controller.slider, pusher: cfg.controller.pusher, ..Default::default() };
    let mut plant = pushcore::Plant::new(settings, &x0).map_err(|e| e.to_string())?;
    let period = 1.0 / cfg.rate;
    let n = (seconds / period).ceil() as usize;
    let mut times = Histogram::new(1e-5, 20_000);
    let mut in_contact = 0usize;
    for k in 0..n {
        let now = k as f64 * period;
        let (s, p) = (plant.slider_pose(), plant.pusher_pose());
        let m = Measurement {
            seq: k as u32,
            stamp: now,
            slider: [s[0], s[1], s[2]],
            pusher: [p[0], p[1], p[2]],
            flags: pushnode::wire::SLIDER_VALID | pushnode::wire::PUSHER_VALID,
        };
        let t0 = std::time::Instant::now();
        let rec = node.step(now, Some(Incoming { m, arrival: now }));
        let took = t0.elapsed().as_secs_f64();
        times.add(took);
        if took < period {
            std::thread::sleep(std::time::Duration::from_secs_f64(period - took));
        }
        in_contact += usize::from(rec.command.phase == 0);
        let v = rec.command.velocity;
        plant.step(&Vector3::new(v[0], v[1], v[2]), period).map_err(|e| e.to_string())?;
        if rec.finished {
            break;
        }
    }
    let q = |f: f64| 1e3 * times.quantile(f);
    Ok(serde_json::json!({
        "event": "step_time",
        "controller": cfg.controller.kind.name(),
        "pusher": cfg.controller.pusher.kind.name(),
        "rate": cfg.rate,
        "steps": times.count(),
        "in_contact": in_contact,
        "p50_ms": q(0.5),
        "p90_ms": q(0.9),
        "p99_ms": q(0.99),
        "max_ms": 1e3 * times.max(),
        "thread_settings_refused": refused,
    }))
}

/// The node's step on recorded measurements, without the transport or the clock: each
/// input line `{"t": stamp, "slider": [x, y, θ], "pusher": [x, y, θ_p]}` (JSON) is the newest
/// measurement at node time `t`, arriving then; each output line is the command the loop
/// would publish (`{"t", "track_time", "command", "phase", "limited"}`). The contract test
/// runs it beside `Sim`, `Robot` and the Python controllers on the same measurements.
fn replay(cfg: &NodeConfig, src: &str) -> Result<(), String> {
    use std::io::{BufRead, Write};
    let mut node = build_node(cfg)?;
    let input: Box<dyn BufRead> = if src == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        Box::new(std::io::BufReader::new(std::fs::File::open(src).map_err(|e| format!("{src}: {e}"))?))
    };
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (k, line) in input.lines().enumerate() {
        let line = line.map_err(|e| format!("{src}: {e}"))?;
        if line.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(&line).map_err(|e| format!("{src}:{}: {e}", k + 1))?;
        let num = |key: &str| v.get(key).and_then(|x| x.as_f64());
        let pose = |key: &str| -> Option<[f64; 3]> {
            let a = v.get(key)?.as_array()?;
            match a.as_slice() {
                [x, y, th] => Some([x.as_f64()?, y.as_f64()?, th.as_f64()?]),
                _ => None,
            }
        };
        let (Some(t), Some(slider), Some(pusher)) = (num("t"), pose("slider"), pose("pusher")) else {
            return Err(format!("{src}:{}: needs \"t\" (a number) and \"slider\", \"pusher\" (3 numbers each)", k + 1));
        };
        let m = Measurement {
            seq: k as u32,
            stamp: t,
            slider,
            pusher,
            flags: pushnode::wire::SLIDER_VALID | pushnode::wire::PUSHER_VALID,
        };
        let rec = node.step(t, Some(Incoming { m, arrival: t }));
        let c = &rec.command;
        let doc = serde_json::json!({
            "t": t,
            "track_time": rec.t,
            "command": c.velocity,
            "phase": c.phase,
            "limited": c.limited,
        });
        writeln!(out, "{doc}").map_err(|e| e.to_string())?;
    }
    out.flush().map_err(|e| e.to_string())
}

/// Applies a goal message in the control thread and records the answer (module docs);
/// whether the task changed.
fn apply_goal(
    node: &mut Node,
    msg: &Goal,
    template: &GoalTask,
    answered: &mut Option<Goal>,
    goals: &Mutex<GoalInbox>,
    stats: &Mutex<LoopStats>,
) -> bool {
    if answered.as_ref() == Some(msg) {
        // Sent again until the sender saw the answer: not answered afresh.
        if let Ok(mut g) = goals.lock() {
            g.duplicates += 1;
        }
        return false;
    }
    *answered = Some(*msg);
    let action = if msg.action == GOAL_CLEAR { "clear" } else { "goal" };
    let reply = match node.apply_goal(msg, template) {
        Ok(task) => {
            let outline: Vec<[f64; 2]> = node.goal_outline().collect();
            if let Ok(mut s) = stats.lock() {
                s.goal = task.map(|t| (t, outline));
                s.goal_path.clear();
                s.last_goal = None;
            }
            GoalReply { seq: msg.seq, accepted: true, action: Some(action), reason: None }
        }
        Err(reason) => GoalReply { seq: msg.seq, accepted: false, action: Some(action), reason: Some(reason) },
    };
    let changed = reply.accepted;
    if let Ok(mut g) = goals.lock() {
        g.answer(reply);
    }
    changed
}

fn run(cfg: NodeConfig, check_only: bool) -> Result<(), String> {
    // Everything is built before the loop starts.
    let mut node = build_node(&cfg)?;
    if check_only {
        say(&serde_json::json!({"event": "checked", "controller": cfg.controller.kind.name()}));
        return Ok(());
    }
    install_signals();
    let clock = if cfg.clock == "realtime" { ClockKind::Realtime } else { ClockKind::Monotonic };
    let period = 1.0 / cfg.rate;
    let mut view =
        view::View::start(cfg.view.foxglove.as_deref(), cfg.view.mcap.as_deref(), *node.model(), node.path())?;
    let session = zenoh::open(zenoh_config(&cfg)?).wait().map_err(|e| format!("zenoh: {e}"))?;
    let prefix = &cfg.transport.prefix;
    let inbox = Arc::new(Mutex::new(Inbox::default()));
    let sub_inbox = Arc::clone(&inbox);
    let reacquire_after = cfg.watchdog.reacquire_after;
    let _sub = session
        .declare_subscriber(format!("{prefix}/measurement"))
        .callback(move |sample| {
            let arrival = clock.now();
            let bytes = sample.payload().to_bytes();
            let decoded = Measurement::decode(&bytes);
            let Ok(mut ib) = sub_inbox.lock() else { return };
            ib.received += 1;
            match decoded {
                Ok(m) => {
                    // The newest by stamp stays; a late, older one is counted and dropped.
                    let inc = Incoming { m, arrival };
                    match ib.newest.map_or(Order::New, |o| inc.order_after(&o, reacquire_after)) {
                        Order::New => ib.newest = Some(inc),
                        Order::Duplicate => ib.duplicates += 1,
                        Order::Old => ib.out_of_order += 1,
                    }
                }
                Err(WireError::Size { .. }) => ib.wrong_size += 1,
                Err(WireError::Header) => ib.wrong_header += 1,
                Err(WireError::Version(_)) => ib.wrong_version += 1,
            }
        })
        .wait()
        .map_err(|e| format!("zenoh subscriber: {e}"))?;
    let goals = Arc::new(Mutex::new(GoalInbox::default()));
    let sub_goals = Arc::clone(&goals);
    let _goal_sub = session
        .declare_subscriber(format!("{prefix}/goal"))
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let decoded = Goal::decode(&bytes);
            let Ok(mut g) = sub_goals.lock() else { return };
            g.received += 1;
            match decoded {
                // The newest waits for the control loop (an older one not yet applied is
                // superseded).
                Ok(goal) => g.pending = Some(goal),
                Err(e) => g.answer(GoalReply {
                    seq: 0,
                    accepted: false,
                    action: None,
                    reason: Some(format!("not a goal message: {e}")),
                }),
            }
        })
        .wait()
        .map_err(|e| format!("zenoh subscriber: {e}"))?;
    let publisher = session
        .declare_publisher(format!("{prefix}/command"))
        .express(true)
        .wait()
        .map_err(|e| format!("zenoh publisher: {e}"))?;
    let status_pub =
        session.declare_publisher(format!("{prefix}/status")).wait().map_err(|e| format!("zenoh publisher: {e}"))?;
    let stats = Arc::new(Mutex::new(LoopStats::new()));
    let refused = Arc::new(Mutex::new(Vec::<String>::new()));
    say(&serde_json::json!({
        "event": "ready",
        "listen": cfg.transport.listen,
        "prefix": prefix,
        "foxglove_port": view.port(),
        "rate": cfg.rate,
        "controller": cfg.controller.kind.name(),
    }));

    // The goal planner's thread (bounded channels: sending on them allocates nothing; the
    // loop has at most one request out).
    let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<PlannerJob>(4);
    let (reply_tx, reply_rx) = std::sync::mpsc::sync_channel::<PlanReply>(4);
    let planner_stats = Arc::new(Mutex::new(PlannerStats { calls: 0, compute: Histogram::new(1e-5, 20_000) }));
    let thread_stats = Arc::clone(&planner_stats);
    let planner = std::thread::Builder::new()
        .name("pushpy-planner".into())
        .spawn(move || planner_thread(job_rx, reply_tx, thread_stats))
        .map_err(|e| format!("planner thread: {e}"))?;
    let beside = cfg.goal_planner == PlannerPlace::Thread;

    let loop_stats = Arc::clone(&stats);
    let loop_inbox = Arc::clone(&inbox);
    let loop_refused = Arc::clone(&refused);
    let loop_goals = Arc::clone(&goals);
    let goal_template = cfg.goal;
    let (realtime, priority, spin, exit_at_end) = (cfg.realtime, cfg.priority, cfg.spin, cfg.exit_at_end);
    let control = std::thread::Builder::new()
        .name("pushpy-control".into())
        .spawn(move || {
            let r = clock::tune_thread(realtime, priority);
            if let Ok(mut v) = loop_refused.lock() {
                *v = r;
            }
            let mut next = clock.now() + period;
            let mut stopping = 0u32;
            let mut answered: Option<Goal> = None;
            loop {
                let woke = clock.wait_until(next, spin);
                alloc::mark(true);
                let before = alloc::count();
                let newest = loop_inbox.lock().ok().and_then(|ib| ib.newest);
                while let Ok(reply) = reply_rx.try_recv() {
                    node.robot_mut().offer_plan(&reply);
                }
                let mut rec = node.step(woke, newest);
                if let Some(req) = node.robot_mut().take_plan_request() {
                    // At most one request is out, so the channel has room.
                    let _ = job_tx.try_send(PlannerJob::Plan(req));
                }
                if STOP.load(Ordering::SeqCst) {
                    // Asked to stop: zero, phase stopped, a few times so the robot hears it.
                    rec.command.velocity = [0.0; 3];
                    rec.command.phase = runtime::PHASE_STOPPED;
                    stopping += 1;
                }
                let ready = clock.now();
                rec.command.sent = ready;
                let buf = rec.command.encode();
                let step_allocs = alloc::count() - before;
                let published = publisher.put(&buf[..]).wait();
                let sent = clock.now();
                let transport_allocs = alloc::count() - before - step_allocs;
                alloc::mark(false);
                let late = sent > next + period;
                if late {
                    node.note_miss();
                }
                if let Ok(mut s) = loop_stats.lock() {
                    alloc::mark(true);
                    let b2 = alloc::count();
                    s.steps += 1;
                    s.misses += u64::from(late);
                    s.jitter.add(woke - next);
                    s.step_time.add(ready - woke);
                    s.tick_to_sent.add(sent - woke);
                    if rec.arrival.is_finite() {
                        s.arrival_to_sent.add(sent - rec.arrival);
                        s.stamp_to_arrival.add(rec.arrival - rec.command.stamp);
                    }
                    if rec.error.is_finite() && rec.command.phase == 0 {
                        s.error.add(rec.error);
                    }
                    s.publish_errors += u64::from(published.is_err());
                    if let Some(c) = rec.certified {
                        s.searches += 1;
                        s.certified += u64::from(c);
                        if rec.gap.is_finite() {
                            s.gap_max = s.gap_max.max(rec.gap);
                        }
                    }
                    s.counters = node.counters;
                    s.in_contact = node.in_contact();
                    if rec.goal.is_some() {
                        s.last_goal = rec.goal;
                    }
                    if rec.goal.is_some_and(|g| g.planned) {
                        // Within the capacity: no allocation.
                        s.goal_path.clear();
                        s.goal_path.extend(node.goal_path().take(GOAL_PATH_MAX));
                    }
                    s.last = Some(rec);
                    s.last_jitter = woke - next;
                    // The solvers' first solves build their timer trees (Clarabel): counted apart.
                    let warm = s.qp_solves < WARMUP_SOLVES;
                    s.qp_solves += u64::from(rec.qp_solves);
                    let n = step_allocs + (alloc::count() - b2);
                    if warm {
                        s.warmup_allocs += n;
                    } else {
                        s.step_allocs += n;
                    }
                    s.transport_allocs += transport_allocs;
                    alloc::mark(false);
                }
                // A goal, after the command is out: its planner's construction allocates and
                // takes time, once per goal (not counted as the step's).
                let pending = loop_goals.lock().ok().and_then(|mut g| g.pending.take());
                if let Some(msg) = pending {
                    let changed = apply_goal(&mut node, &msg, &goal_template, &mut answered, &loop_goals, &loop_stats);
                    if changed && beside {
                        // A new goal (or the same goal again) plans beside the loop.
                        if let Some((p, _)) = node.robot_mut().plan_beside() {
                            let _ = job_tx.send(PlannerJob::Goal(Box::new(p)));
                        }
                    }
                }
                if (rec.finished && exit_at_end) || stopping >= 3 {
                    break;
                }
                next += period;
                let now = clock.now();
                if now > next {
                    // Overran: skip the ticks already past (each one a missed deadline).
                    let skipped = ((now - next) / period).ceil();
                    next += skipped * period;
                }
            }
            if let Ok(mut s) = loop_stats.lock() {
                s.done = true;
            }
        })
        .map_err(|e| format!("control thread: {e}"))?;

    let port = view.port();
    let snapshot = || -> Result<serde_json::Value, String> {
        let ib = inbox.lock().map_err(|_| "inbox poisoned")?;
        let s = stats.lock().map_err(|_| "stats poisoned")?;
        let gi = goals.lock().map_err(|_| "goals poisoned")?;
        let rf = refused.lock().map(|v| v.clone()).unwrap_or_default();
        let ps = planner_stats.lock().map_err(|_| "planner stats poisoned")?;
        let ps = (cfg.goal_planner == PlannerPlace::Thread).then_some(&*ps);
        Ok(status_json(&cfg, &ib, &gi, &s, ps, &rf, port))
    };
    // Main thread: live view at its rate, status at 2 Hz, until the loop ends.
    let view_period = 1.0 / cfg.view.rate;
    let mut next_status = clock.now();
    let mut last_seq = 0u32;
    let mut seen = runtime::Counters::default();
    let mut was_stale = false;
    let mut goal_replies = 0u64;
    loop {
        std::thread::sleep(std::time::Duration::from_secs_f64(view_period));
        let now = clock.now();
        let (rec, jitter, done, counters, scene) = match stats.lock() {
            Ok(s) => {
                let scene = s.goal.as_ref().map(|(task, outline)| GoalScene {
                    goal: task.goal,
                    outline: outline.clone(),
                    path: s.goal_path.clone(),
                });
                (s.last, s.last_jitter, s.done, s.counters, scene)
            }
            Err(_) => break,
        };
        // Each goal's answer, on stdout.
        if let Ok(g) = goals.lock() {
            if g.replies > goal_replies {
                goal_replies = g.replies;
                if let Some(l) = &g.last {
                    say(&serde_json::json!({
                        "event": "goal", "seq": l.seq, "accepted": l.accepted, "action": l.action,
                        "reason": l.reason,
                    }));
                }
            }
        }
        // Say what the watchdog did, on stdout (the supervisor's events).
        let stale_now =
            rec.is_some_and(|r| r.command.phase == runtime::PHASE_STALE || r.command.phase == runtime::PHASE_STOPPED);
        if counters.acquisitions > seen.acquisitions {
            say(
                &serde_json::json!({"event": "acquired", "track_time": rec.map(|r| r.t), "count": counters.acquisitions}),
            );
        }
        if counters.stale_events > seen.stale_events {
            say(&serde_json::json!({"event": "stale", "track_time": rec.map(|r| r.t), "count": counters.stale_events}));
        } else if was_stale && !stale_now && counters.stale_events > 0 {
            say(&serde_json::json!({"event": "resumed", "track_time": rec.map(|r| r.t)}));
        }
        was_stale = stale_now;
        seen = counters;
        if let Some(r) = rec {
            if r.command.seq != last_seq {
                last_seq = r.command.seq;
                view.log(&r, jitter, now, scene.as_ref());
            }
        }
        if now >= next_status || done {
            next_status = now + 0.5;
            let status = snapshot()?;
            let _ = status_pub.put(status.to_string()).wait();
            view.log_status(&status);
            if done {
                break;
            }
        }
    }
    control.join().map_err(|_| "the control thread panicked".to_string())?;
    // The loop's end dropped the planner's channel: its thread ends.
    planner.join().map_err(|_| "the planner thread panicked".to_string())?;
    let status = snapshot()?;
    view.close()?;
    drop(session);
    if let Some(p) = &cfg.summary {
        write_atomic(p, &serde_json::to_string_pretty(&status).map_err(|e| e.to_string())?)?;
    }
    say(
        &serde_json::json!({"event": "stopped", "steps": status["steps"], "deadline_misses": status["deadline_misses"]}),
    );
    Ok(())
}
