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
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt::Display;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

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

/// The slider (a box, or a disk's outline as a closed line) and a small sphere per pusher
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
        Shape::Disk => slider.lines.push(Line {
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

// ---- message types (field names are the Foxglove schemas') ----

/// A number written as JSON `null` when not finite.
#[derive(Debug, Clone, Copy)]
struct Num(f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f64(self.0)
        } else {
            s.serialize_none()
        }
    }
}

/// A slice of [`Num`]s.
struct Nums<'a>(&'a [f64]);

impl Serialize for Nums<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|&v| Num(v)))
    }
}

/// An empty JSON array (primitive kinds we do not draw).
struct Empty;

impl Serialize for Empty {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(std::iter::empty::<u8>())
    }
}

/// `{sec, nsec}` (a time or a duration).
#[derive(Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn new(t: f64) -> Self {
        let n = ns(t);
        Self { sec: n / 1_000_000_000, nsec: (n % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
struct Vec3 {
    x: Num,
    y: Num,
    z: Num,
}

impl Vec3 {
    fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x: Num(x), y: Num(y), z: Num(z) }
    }
}

#[derive(Serialize)]
struct Quat {
    x: Num,
    y: Num,
    z: Num,
    w: Num,
}

impl Quat {
    const IDENTITY: Quat = Quat { x: Num(0.0), y: Num(0.0), z: Num(0.0), w: Num(1.0) };

    /// Rotation by `theta` about `z`.
    fn yaw(theta: f64) -> Self {
        let (s, c) = (0.5 * theta).sin_cos();
        Self { x: Num(0.0), y: Num(0.0), z: Num(s), w: Num(c) }
    }
}

#[derive(Serialize)]
struct Pose {
    position: Vec3,
    orientation: Quat,
}

impl Pose {
    const IDENTITY: Pose =
        Pose { position: Vec3 { x: Num(0.0), y: Num(0.0), z: Num(0.0) }, orientation: Quat::IDENTITY };
}

#[derive(Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

#[derive(Serialize)]
struct FrameTransform {
    timestamp: Time,
    parent_frame_id: &'static str,
    child_frame_id: &'static str,
    translation: Vec3,
    rotation: Quat,
}

impl FrameTransform {
    /// `world → child` at `(x, y, 0)`, yaw `theta`.
    fn planar(t: f64, child: &'static str, x: f64, y: f64, theta: f64) -> Self {
        Self {
            timestamp: Time::new(t),
            parent_frame_id: "world",
            child_frame_id: child,
            translation: Vec3::new(x, y, 0.0),
            rotation: Quat::yaw(theta),
        }
    }
}

/// `foxglove.CubePrimitive` or `foxglove.SpherePrimitive` (same fields).
#[derive(Serialize)]
struct Solid {
    pose: Pose,
    size: Vec3,
    color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Serialize)]
struct Line {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Color,
    colors: Empty,
    indices: Empty,
}

/// `foxglove.SceneEntity`.
#[derive(Serialize)]
struct Entity {
    timestamp: Time,
    frame_id: &'static str,
    id: &'static str,
    lifetime: Time,
    frame_locked: bool,
    metadata: Empty,
    arrows: Empty,
    cubes: Vec<Solid>,
    spheres: Vec<Solid>,
    cylinders: Empty,
    lines: Vec<Line>,
    triangles: Empty,
    texts: Empty,
    models: Empty,
}

impl Entity {
    fn new(t: f64, frame_id: &'static str, id: &'static str) -> Self {
        Self {
            timestamp: Time::new(t),
            frame_id,
            id,
            lifetime: Time::new(0.0),
            frame_locked: true,
            metadata: Empty,
            arrows: Empty,
            cubes: vec![],
            spheres: vec![],
            cylinders: Empty,
            lines: vec![],
            triangles: Empty,
            texts: Empty,
            models: Empty,
        }
    }
}

#[derive(Serialize)]
struct SceneUpdate {
    deletions: Empty,
    entities: Vec<Entity>,
}

#[derive(Serialize)]
struct StepMetrics<'a> {
    t: Num,
    position_error: Num,
    orientation_error: Num,
    x: Nums<'a>,
    x_star: Nums<'a>,
    u0: Nums<'a>,
    command: Nums<'a>,
    schedule: &'a str,
    objective: Num,
    status: u8,
    fallback: u8,
    iterations: u32,
    qp_solves: u32,
    compute_time: Num,
    gap: Num,
    contact: i8,
    phase: u8,
    limited: u8,
    disturbance: Nums<'a>,
    integral: Nums<'a>,
}

#[derive(Serialize)]
struct RunInfo<'a> {
    version: &'static str,
    controller: &'a str,
    scenario: &'a str,
    rate: Num,
    plant: &'a str,
    pusher: &'static str,
    shape: &'static str,
    a: Num,
    b: Num,
    radius: Num,
    line_width: Num,
    rows: usize,
    push_rows: &'a [usize],
}

impl RunInfo<'_> {
    /// The fields as strings, for the MCAP metadata record.
    fn strings(&self) -> BTreeMap<String, String> {
        let rows: Vec<String> = self.push_rows.iter().map(|r| r.to_string()).collect();
        [
            ("version", self.version.to_string()),
            ("controller", self.controller.to_string()),
            ("scenario", self.scenario.to_string()),
            ("rate", self.rate.0.to_string()),
            ("plant", self.plant.to_string()),
            ("pusher", self.pusher.to_string()),
            ("shape", self.shape.to_string()),
            ("a", self.a.0.to_string()),
            ("b", self.b.0.to_string()),
            ("radius", self.radius.0.to_string()),
            ("line_width", self.line_width.0.to_string()),
            ("rows", self.rows.to_string()),
            ("push_rows", rows.join(",")),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

// ---- JSON Schemas (minimal: the fields written above, in the Foxglove schemas' layout) ----

macro_rules! num {
    () => {
        r#"{"type":"number"}"#
    };
}
macro_rules! time {
    ($title:literal) => {
        concat!(
            r#"{"title":""#,
            $title,
            r#"","type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#
        )
    };
}
macro_rules! xyz {
    ($title:literal) => {
        concat!(
            r#"{"title":""#,
            $title,
            r#"","type":"object","properties":{"x":"#,
            num!(),
            r#","y":"#,
            num!(),
            r#","z":"#,
            num!(),
            "}}"
        )
    };
}
macro_rules! quat {
    () => {
        concat!(
            r#"{"title":"foxglove.Quaternion","type":"object","properties":{"x":"#,
            num!(),
            r#","y":"#,
            num!(),
            r#","z":"#,
            num!(),
            r#","w":"#,
            num!(),
            "}}"
        )
    };
}
macro_rules! pose {
    () => {
        concat!(
            r#"{"title":"foxglove.Pose","type":"object","properties":{"position":"#,
            xyz!("foxglove.Vector3"),
            r#","orientation":"#,
            quat!(),
            "}}"
        )
    };
}
macro_rules! color {
    () => {
        concat!(
            r#"{"title":"foxglove.Color","type":"object","properties":{"r":"#,
            num!(),
            r#","g":"#,
            num!(),
            r#","b":"#,
            num!(),
            r#","a":"#,
            num!(),
            "}}"
        )
    };
}
macro_rules! solid {
    ($title:literal) => {
        concat!(
            r#"{"type":"array","items":{"title":""#,
            $title,
            r#"","type":"object","properties":{"pose":"#,
            pose!(),
            r#","size":"#,
            xyz!("foxglove.Vector3"),
            r#","color":"#,
            color!(),
            "}}}"
        )
    };
}
macro_rules! objects {
    () => {
        r#"{"type":"array","items":{"type":"object"}}"#
    };
}
macro_rules! float_array {
    () => {
        r#"{"type":"array","items":{"type":"number"}}"#
    };
}

/// `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.FrameTransform","type":"object","properties":{"timestamp":"#,
    time!("time"),
    r#","parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":"#,
    xyz!("foxglove.Vector3"),
    r#","rotation":"#,
    quat!(),
    "}}"
);

/// `foxglove.SceneUpdate` (entities with cubes, spheres and lines).
pub const SCENE_UPDATE_SCHEMA: &str = concat!(
    r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":"#,
    objects!(),
    r#","entities":{"type":"array","items":{"title":"foxglove.SceneEntity","type":"object","properties":{"timestamp":"#,
    time!("time"),
    r#","frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":"#,
    time!("duration"),
    r#","frame_locked":{"type":"boolean"},"metadata":{"type":"array","items":{"title":"foxglove.KeyValuePair","type":"object","properties":{"key":{"type":"string"},"value":{"type":"string"}}}},"arrows":"#,
    objects!(),
    r#","cubes":"#,
    solid!("foxglove.CubePrimitive"),
    r#","spheres":"#,
    solid!("foxglove.SpherePrimitive"),
    r#","cylinders":"#,
    objects!(),
    r#","lines":{"type":"array","items":{"title":"foxglove.LinePrimitive","type":"object","properties":{"type":{"title":"foxglove.LineType","oneOf":[{"title":"LINE_STRIP","const":0},{"title":"LINE_LOOP","const":1},{"title":"LINE_LIST","const":2}]},"pose":"#,
    pose!(),
    r#","thickness":{"type":"number","minimum":0},"scale_invariant":{"type":"boolean"},"points":{"type":"array","items":"#,
    xyz!("foxglove.Point3"),
    r#"},"color":"#,
    color!(),
    r#","colors":{"type":"array","items":"#,
    color!(),
    r#"},"indices":{"type":"array","items":{"type":"integer","minimum":0}}}}},"triangles":"#,
    objects!(),
    r#","texts":"#,
    objects!(),
    r#","models":"#,
    objects!(),
    "}}}}}"
);

/// `pushpy.StepMetrics`: one control step. Non-finite numbers are `null`.
pub const STEP_METRICS_SCHEMA: &str = concat!(
    r#"{"title":"pushpy.StepMetrics","type":"object","properties":{"#,
    r#""t":{"type":"number","description":"time [s]"},"#,
    r#""position_error":{"type":"number","description":"|(x, y) - (x*, y*)| [m]"},"#,
    r#""orientation_error":{"type":"number","description":"wrapped θ - θ* [rad]"},"#,
    r#""x":"#,
    float_array!(),
    r#","x_star":"#,
    float_array!(),
    r#","u0":"#,
    float_array!(),
    r#","command":"#,
    float_array!(),
    r#","schedule":{"type":"string","description":"mode per segment (0 stick, 1 slide left, 2 slide right); empty on a safe stop"},"#,
    r#""objective":{"type":"number","description":"null when infinite (safe stop)"},"#,
    r#""status":{"title":"pushpy.SolveStatus","oneOf":[{"title":"SOLVED","const":0},{"title":"ALMOST_SOLVED","const":1},{"title":"INFEASIBLE","const":2},{"title":"MAX_ITERATIONS","const":3},{"title":"TIME_LIMIT","const":4},{"title":"NUMERICAL_ERROR","const":5}]},"#,
    r#""fallback":{"title":"pushpy.Fallback","oneOf":[{"title":"NONE","const":0},{"title":"FAMILY_OF_MODES","const":1},{"title":"SAFE_STOP","const":2}]},"#,
    r#""iterations":{"type":"integer","minimum":0},"qp_solves":{"type":"integer","minimum":0},"#,
    r#""compute_time":{"type":"number","description":"[s]"},"gap":{"type":"number","description":"[m]"},"#,
    r#""contact":{"title":"pushpy.ContactMode","oneOf":[{"title":"SEPARATED","const":-1},{"title":"STICK","const":0},{"title":"SLIDE_LEFT","const":1},{"title":"SLIDE_RIGHT","const":2}]},"#,
    r#""phase":{"title":"pushpy.Phase","oneOf":[{"title":"CONTACT","const":0},{"title":"APPROACH","const":1},{"title":"BAD_MEASUREMENT","const":2},{"title":"STOP","const":3}]},"#,
    r#""disturbance":{"type":"array","items":{"type":["number","null"]},"description":"offset-free estimate (d_x, d_y [m/s, body], d_omega [rad/s], d_p [m/s])"},"#,
    r#""integral":{"type":"array","items":{"type":["number","null"]},"description":"integral action state z (along, lateral [m], nominal body frame)"},"#,
    r#""limited":{"type":"integer","minimum":0,"description":"bits: 1 speed, 2 acceleration, 4 turn-rate limit active"}"#,
    "}}"
);

/// `pushpy.RunInfo`.
pub const RUN_INFO_SCHEMA: &str = concat!(
    r#"{"title":"pushpy.RunInfo","type":"object","properties":{"version":{"type":"string"},"controller":{"type":"string"},"#,
    r#""scenario":{"type":"string"},"rate":{"type":"number","description":"[Hz]"},"plant":{"type":"string"},"pusher":{"type":"string"},"#,
    r#""shape":{"type":"string","enum":["rectangle","disk"]},"#,
    r#""a":{"type":"number","description":"[m]"},"b":{"type":"number","description":"[m]"},"#,
    r#""radius":{"type":"number","description":"[m]"},"#,
    r#""line_width":{"type":"number","description":"[m]"},"rows":{"type":"integer","minimum":0},"#,
    r#""push_rows":{"type":"array","items":{"type":"integer","minimum":0}}}}"#
);
