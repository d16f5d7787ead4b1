//! MCAP logging of a closed-loop run, ready to open in Foxglove.
//!
//! [`write_mcap`] writes a [`Trace`] as JSON messages (`jsonschema` schemas, written inline
//! below) on four topics, timestamped with the trace time (`log_time = publish_time`, ns):
//!
//! | topic      | schema                    | messages                                   |
//! |------------|---------------------------|--------------------------------------------|
//! | `/run`     | `pushpy.RunInfo`          | 1, at the first row                        |
//! | `/tf`      | `foxglove.FrameTransform` | 2 per row: `world → slider`, `world → pusher` |
//! | `/scene`   | `foxglove.SceneUpdate`    | 1 (the nominal path, frame `world`) + 1 every [`SCENE_STRIDE`] rows |
//! | `/metrics` | `pushpy.StepMetrics`      | 1 per row                                  |
//!
//! The slider and pusher entities on `/scene` are frame-locked to the `slider` and `pusher`
//! frames and never expire, so they follow `/tf` at full rate; they are republished every
//! [`SCENE_STRIDE`] rows only so that a viewer seeking into the middle of the file finds
//! them quickly, which keeps `/scene` small. Numbers that are not finite (the objective of a
//! safe stop is `+inf`) are written as JSON `null`. A record of metadata named `pushpy`
//! repeats the run info as strings. Chunks are zstd-compressed (single-threaded).
//!
//! The file appears atomically: it is written to a temporary file beside `path`
//! (`<name>.<pid>.tmp`), synced, and renamed over `path` only once complete, so a reader never
//! sees a half-written `.mcap`; on any error the temporary file is removed.

use crate::error::{Error, InputError};
use crate::geometry::Shape;
use crate::model::{wrap_angle, Model};
use crate::sim::Trace;
use crate::trajectory::Track;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Display;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

mod schema;

use schema::*;
pub use schema::{FRAME_TRANSFORM_SCHEMA, RUN_INFO_SCHEMA, SCENE_UPDATE_SCHEMA, STEP_METRICS_SCHEMA};

/// The slider and pusher entities are republished on `/scene` every this many rows.
pub const SCENE_STRIDE: usize = 10;
/// Most points of the nominal path drawn on `/scene`.
pub const MAX_PATH_POINTS: usize = 2000;

/// Facts about a run that the trace does not hold.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogMeta {
    /// Controller name (`"learned"`, `"miqp"`, `"fom"`, `"stick"`, or anything descriptive).
    pub controller: String,
    /// Scenario name.
    pub scenario: String,
    /// Control rate [Hz].
    pub rate: f64,
    /// Plant that ran (`"builtin"`, `"mujoco"`, ...).
    pub plant: String,
}

/// What [`write_mcap`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSummary {
    /// Messages written, all channels.
    pub messages: usize,
    /// `(topic, messages)` per channel, in the order the channels were added.
    pub channels: Vec<(String, usize)>,
    /// Size of the file [bytes].
    pub bytes: u64,
}

/// Writes `trace` (a run of `model` on `track`) to the MCAP file `path`, replacing it
/// atomically (see the [module docs](self)).
///
/// # Errors
/// [`Error::Input`] if the trace's columns disagree in length with each other or with the
/// model's input size (nothing is written); [`Error::Io`] if the file cannot be written, in
/// which case the temporary file is removed and `path` is left as it was.
pub fn write_mcap(
    path: &Path,
    trace: &Trace,
    model: &Model,
    track: &Track,
    meta: &LogMeta,
) -> crate::Result<LogSummary> {
    check_trace(trace, model)?;
    let tmp = TmpFile::new(path)?;
    let file = File::create(&tmp.path).map_err(io)?;
    let (mut summary, file) = write_to(BufWriter::new(file), trace, model, track, meta).map_err(io)?;
    let file = file.into_inner().map_err(|e| io(e.error()))?;
    file.sync_all().map_err(io)?;
    summary.bytes = file.metadata().map_err(io)?.len();
    drop(file);
    std::fs::rename(&tmp.path, path).map_err(io)?;
    tmp.disarm();
    Ok(summary)
}

fn io(e: impl Display) -> Error {
    Error::Io(e.to_string())
}

fn check_trace(tr: &Trace, model: &Model) -> Result<(), InputError> {
    let n = tr.len();
    if tr.nu != model.nu() {
        return Err(InputError::Length { what: "trace.nu", expected: model.nu(), got: tr.nu });
    }
    let columns: [(&'static str, usize, usize); 19] = [
        ("trace.x", tr.x.len(), 4),
        ("trace.x_meas", tr.x_meas.len(), 4),
        ("trace.x_star", tr.x_star.len(), 4),
        ("trace.u0", tr.u0.len(), tr.nu),
        ("trace.command", tr.command.len(), 3),
        ("trace.pusher", tr.pusher.len(), 3),
        ("trace.gap", tr.gap.len(), 1),
        ("trace.contact", tr.contact.len(), 1),
        ("trace.schedule", tr.schedule.len(), crate::mpc::N_SEGMENTS),
        ("trace.objective", tr.objective.len(), 1),
        ("trace.status", tr.status.len(), 1),
        ("trace.fallback", tr.fallback.len(), 1),
        ("trace.iterations", tr.iterations.len(), 1),
        ("trace.qp_solves", tr.qp_solves.len(), 1),
        ("trace.compute_time", tr.compute_time.len(), 1),
        ("trace.phase", tr.phase.len(), 1),
        ("trace.limited", tr.limited.len(), 1),
        ("trace.disturbance", tr.disturbance.len(), 4),
        ("trace.integral", tr.integral.len(), 2),
    ];
    for (what, got, per_row) in columns {
        if got != per_row * n {
            return Err(InputError::Length { what, expected: per_row * n, got });
        }
    }
    if tr.push_rows.iter().any(|&r| r >= n) {
        return Err(InputError::Invalid("trace.push_rows must index rows of the trace"));
    }
    Ok(())
}

/// A temporary file beside the target, removed on drop unless disarmed.
struct TmpFile {
    path: PathBuf,
    armed: bool,
}

impl TmpFile {
    fn new(target: &Path) -> crate::Result<Self> {
        let name = target.file_name().ok_or_else(|| Error::Io(format!("{} is not a file path", target.display())))?;
        let mut tmp = name.to_os_string();
        tmp.push(format!(".{}.tmp", std::process::id()));
        Ok(Self { path: target.with_file_name(tmp), armed: true })
    }

    fn disarm(mut self) {
        self.armed = false;
    }
}

impl Drop for TmpFile {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

fn ns(t: f64) -> u64 {
    // NaN saturates to 0, like a negative time.
    (t.max(0.0) * 1e9).round() as u64
}

fn write_to<W: Write + Seek>(
    w: W,
    tr: &Trace,
    model: &Model,
    track: &Track,
    meta: &LogMeta,
) -> mcap::McapResult<(LogSummary, W)> {
    let opts = WriteOptions::new().compression(Some(Compression::Zstd)).compression_threads(0).profile("");
    let mut out = Writer::with_options(w, opts)?;
    let mut log = Log { out: &mut out, buf: Vec::with_capacity(1024), channels: Vec::new() };

    let run = log.channel("/run", "pushpy.RunInfo", RUN_INFO_SCHEMA)?;
    let tf = log.channel("/tf", "foxglove.FrameTransform", FRAME_TRANSFORM_SCHEMA)?;
    let scene = log.channel("/scene", "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA)?;
    let metrics = log.channel("/metrics", "pushpy.StepMetrics", STEP_METRICS_SCHEMA)?;

    let n = tr.len();
    let p = model.slider().params();
    let t0 = tr.t.first().copied().unwrap_or(0.0);
    let info = RunInfo {
        version: env!("CARGO_PKG_VERSION"),
        controller: &meta.controller,
        scenario: &meta.scenario,
        rate: Num(meta.rate),
        plant: &meta.plant,
        pusher: model.kind().name(),
        shape: p.shape.name(),
        a: Num(p.a),
        b: Num(p.b),
        radius: Num(p.radius),
        line_width: Num(model.pusher().line_width),
        rows: n,
        push_rows: &tr.push_rows,
    };
    log.out.write_metadata(&Metadata { name: "pushpy".into(), metadata: info.strings() })?;
    log.message(run, t0, &info)?;
    log.message(scene, t0, &path_update(tr, track, t0))?;

    let mut schedule = String::with_capacity(crate::mpc::N_SEGMENTS);
    for k in 0..n {
        let t = tr.t[k];
        let x = &tr.x[4 * k..4 * k + 4];
        let xs = &tr.x_star[4 * k..4 * k + 4];
        let pu = &tr.pusher[3 * k..3 * k + 3];
        log.message(tf, t, &FrameTransform::planar(t, "slider", x[0], x[1], x[2]))?;
        log.message(tf, t, &FrameTransform::planar(t, "pusher", pu[0], pu[1], pu[2]))?;
        if k % SCENE_STRIDE == 0 {
            log.message(scene, t, &body_update(model, t))?;
        }
        schedule.clear();
        let labels = &tr.schedule[crate::mpc::N_SEGMENTS * k..crate::mpc::N_SEGMENTS * (k + 1)];
        if labels.iter().all(|&l| l < 10) {
            schedule.extend(labels.iter().map(|&l| char::from(b'0' + l)));
        }
        let m = StepMetrics {
            t: Num(t),
            position_error: Num((x[0] - xs[0]).hypot(x[1] - xs[1])),
            orientation_error: Num(wrap_angle(x[2] - xs[2])),
            x: Nums(x),
            x_star: Nums(xs),
            u0: Nums(&tr.u0[tr.nu * k..tr.nu * (k + 1)]),
            command: Nums(&tr.command[3 * k..3 * k + 3]),
            schedule: &schedule,
            objective: Num(tr.objective[k]),
            status: tr.status[k],
            fallback: tr.fallback[k],
            iterations: tr.iterations[k],
            qp_solves: tr.qp_solves[k],
            compute_time: Num(tr.compute_time[k]),
            gap: Num(tr.gap[k]),
            contact: tr.contact[k],
            phase: tr.phase[k],
            limited: tr.limited[k],
            disturbance: Nums(&tr.disturbance[4 * k..4 * k + 4]),
            integral: Nums(&tr.integral[2 * k..2 * k + 2]),
            frame_time: Num(tr.frame_time.get(k).copied().unwrap_or(f64::NAN)),
            deadline: tr.deadline.get(k).copied().unwrap_or(0),
            estimate: Nums(tr.estimate.get(4 * k..4 * k + 4).unwrap_or(&[])),
            covariance: Nums(tr.covariance.get(8 * k..8 * k + 8).unwrap_or(&[])),
            nis: Num(tr.nis.get(k).copied().unwrap_or(f64::NAN)),
            certified: tr.certified.get(k).copied().unwrap_or(255),
            search_gap: Num(tr.search_gap.get(k).copied().unwrap_or(f64::NAN)),
        };
        log.message(metrics, t, &m)?;
    }

    let channels = std::mem::take(&mut log.channels);
    out.finish()?;
    let messages = channels.iter().map(|c| c.2 as usize).sum();
    let channels = channels.into_iter().map(|(topic, _, count)| (topic.to_string(), count as usize)).collect();
    Ok((LogSummary { messages, channels, bytes: 0 }, out.into_inner()))
}

/// The writer, a reused serialisation buffer and `(topic, id, messages)` per channel.
struct Log<'a, W: Write + Seek> {
    out: &'a mut Writer<W>,
    buf: Vec<u8>,
    channels: Vec<(&'static str, u16, u32)>,
}

impl<W: Write + Seek> Log<'_, W> {
    fn channel(&mut self, topic: &'static str, schema: &str, data: &str) -> mcap::McapResult<usize> {
        let schema = self.out.add_schema(schema, "jsonschema", data.as_bytes())?;
        let id = self.out.add_channel(schema, topic, "json", &BTreeMap::new())?;
        self.channels.push((topic, id, 0));
        Ok(self.channels.len() - 1)
    }

    fn message(&mut self, channel: usize, t: f64, msg: &impl Serialize) -> mcap::McapResult<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|e| mcap::McapError::Io(e.into()))?;
        let (_, id, seq) = &mut self.channels[channel];
        let header = MessageHeader { channel_id: *id, sequence: *seq, log_time: ns(t), publish_time: ns(t) };
        *seq += 1;
        self.out.write_to_known_channel(&header, &self.buf)
    }
}

/// The nominal path over one period (or the track's duration, or the trace's span).
fn path_update(tr: &Trace, track: &Track, t0: f64) -> SceneUpdate {
    let span = match track.period() {
        Some(p) => p,
        None if track.duration().is_finite() => track.duration(),
        None => tr.t.last().map_or(0.0, |&t| t - t0),
    };
    let n = MAX_PATH_POINTS;
    let points = (0..n)
        .map(|i| {
            let pose = track.point(span * i as f64 / (n - 1) as f64).pose;
            Vec3::new(pose[0], pose[1], 0.0)
        })
        .collect();
    let line = Line {
        kind: 0, // LINE_STRIP
        pose: Pose::IDENTITY,
        thickness: 0.002,
        scale_invariant: false,
        points,
        color: Color { r: 0.6, g: 0.6, b: 0.6, a: 1.0 },
        colors: Empty,
        indices: Empty,
    };
    let mut e = Entity::new(t0, "world", "nominal_path");
    e.lines.push(line);
    SceneUpdate { deletions: Empty, entities: vec![e] }
}

/// The slider (a box, or a disk's or a polygon's outline as a closed line) and a small sphere per pusher
/// contact (at its offset along the face, the pusher frame's `y`), frame-locked and without
/// expiry.
fn body_update(model: &Model, t: f64) -> SceneUpdate {
    let p = model.slider().params();
    let h = 0.02;
    let mut slider = Entity::new(t, "slider", "slider");
    let color = Color { r: 0.2, g: 0.5, b: 0.9, a: 0.6 };
    match p.shape {
        Shape::Rectangle => slider.cubes.push(Solid {
            pose: Pose { position: Vec3::new(0.0, 0.0, 0.5 * h), orientation: Quat::IDENTITY },
            size: Vec3::new(p.a, p.b, h),
            color,
        }),
        Shape::Disk | Shape::Polygon => slider.lines.push(Line {
            kind: 1, // LINE_LOOP
            pose: Pose::IDENTITY,
            thickness: 0.003,
            scale_invariant: false,
            points: model.slider().outline(64).into_iter().map(|q| Vec3::new(q[0], q[1], h)).collect(),
            color,
            colors: Empty,
            indices: Empty,
        }),
    }
    let mut pusher = Entity::new(t, "pusher", "pusher");
    let d = 0.01;
    for c in 0..model.n_contacts() {
        pusher.spheres.push(Solid {
            pose: Pose { position: Vec3::new(0.0, model.contact_offset(c), 0.5 * h), orientation: Quat::IDENTITY },
            size: Vec3::new(d, d, d),
            color: Color { r: 0.9, g: 0.3, b: 0.2, a: 1.0 },
        });
    }
    SceneUpdate { deletions: Empty, entities: vec![slider, pusher] }
}
