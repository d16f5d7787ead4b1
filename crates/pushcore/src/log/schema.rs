//! The messages of the MCAP log: serde types whose field names are the Foxglove schemas',
//! and the JSON Schemas they are written with (minimal: the fields written, in the Foxglove
//! schemas' layout).

use super::ns;
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;

// ---- message types (field names are the Foxglove schemas') ----

/// A number written as JSON `null` when not finite.
#[derive(Debug, Clone, Copy)]
pub(super) struct Num(pub(super) f64);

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
pub(super) struct Nums<'a>(pub(super) &'a [f64]);

impl Serialize for Nums<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|&v| Num(v)))
    }
}

/// An empty JSON array (primitive kinds we do not draw).
pub(super) struct Empty;

impl Serialize for Empty {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(std::iter::empty::<u8>())
    }
}

/// `{sec, nsec}` (a time or a duration).
#[derive(Serialize)]
pub(super) struct Time {
    pub(super) sec: u64,
    pub(super) nsec: u32,
}

impl Time {
    pub(super) fn new(t: f64) -> Self {
        let n = ns(t);
        Self { sec: n / 1_000_000_000, nsec: (n % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
pub(super) struct Vec3 {
    pub(super) x: Num,
    pub(super) y: Num,
    pub(super) z: Num,
}

impl Vec3 {
    pub(super) fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x: Num(x), y: Num(y), z: Num(z) }
    }
}

#[derive(Serialize)]
pub(super) struct Quat {
    pub(super) x: Num,
    pub(super) y: Num,
    pub(super) z: Num,
    pub(super) w: Num,
}

impl Quat {
    pub(super) const IDENTITY: Quat = Quat { x: Num(0.0), y: Num(0.0), z: Num(0.0), w: Num(1.0) };

    /// Rotation by `theta` about `z`.
    pub(super) fn yaw(theta: f64) -> Self {
        let (s, c) = (0.5 * theta).sin_cos();
        Self { x: Num(0.0), y: Num(0.0), z: Num(s), w: Num(c) }
    }
}

#[derive(Serialize)]
pub(super) struct Pose {
    pub(super) position: Vec3,
    pub(super) orientation: Quat,
}

impl Pose {
    pub(super) const IDENTITY: Pose =
        Pose { position: Vec3 { x: Num(0.0), y: Num(0.0), z: Num(0.0) }, orientation: Quat::IDENTITY };
}

#[derive(Serialize)]
pub(super) struct Color {
    pub(super) r: f64,
    pub(super) g: f64,
    pub(super) b: f64,
    pub(super) a: f64,
}

#[derive(Serialize)]
pub(super) struct FrameTransform {
    pub(super) timestamp: Time,
    pub(super) parent_frame_id: &'static str,
    pub(super) child_frame_id: &'static str,
    pub(super) translation: Vec3,
    pub(super) rotation: Quat,
}

impl FrameTransform {
    /// `world → child` at `(x, y, 0)`, yaw `theta`.
    pub(super) fn planar(t: f64, child: &'static str, x: f64, y: f64, theta: f64) -> Self {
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
pub(super) struct Solid {
    pub(super) pose: Pose,
    pub(super) size: Vec3,
    pub(super) color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Serialize)]
pub(super) struct Line {
    #[serde(rename = "type")]
    pub(super) kind: u8,
    pub(super) pose: Pose,
    pub(super) thickness: f64,
    pub(super) scale_invariant: bool,
    pub(super) points: Vec<Vec3>,
    pub(super) color: Color,
    pub(super) colors: Empty,
    pub(super) indices: Empty,
}

/// `foxglove.SceneEntity`.
#[derive(Serialize)]
pub(super) struct Entity {
    pub(super) timestamp: Time,
    pub(super) frame_id: &'static str,
    pub(super) id: &'static str,
    pub(super) lifetime: Time,
    pub(super) frame_locked: bool,
    pub(super) metadata: Empty,
    pub(super) arrows: Empty,
    pub(super) cubes: Vec<Solid>,
    pub(super) spheres: Vec<Solid>,
    pub(super) cylinders: Empty,
    pub(super) lines: Vec<Line>,
    pub(super) triangles: Empty,
    pub(super) texts: Empty,
    pub(super) models: Empty,
}

impl Entity {
    pub(super) fn new(t: f64, frame_id: &'static str, id: &'static str) -> Self {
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
pub(super) struct SceneUpdate {
    pub(super) deletions: Empty,
    pub(super) entities: Vec<Entity>,
}

#[derive(Serialize)]
pub(super) struct StepMetrics<'a> {
    pub(super) t: Num,
    pub(super) position_error: Num,
    pub(super) orientation_error: Num,
    pub(super) x: Nums<'a>,
    pub(super) x_star: Nums<'a>,
    pub(super) u0: Nums<'a>,
    pub(super) command: Nums<'a>,
    pub(super) schedule: &'a str,
    pub(super) objective: Num,
    pub(super) status: u8,
    pub(super) fallback: u8,
    pub(super) iterations: u32,
    pub(super) qp_solves: u32,
    pub(super) compute_time: Num,
    pub(super) gap: Num,
    pub(super) contact: i8,
    pub(super) phase: u8,
    pub(super) limited: u8,
    pub(super) disturbance: Nums<'a>,
    pub(super) integral: Nums<'a>,
    pub(super) frame_time: Num,
    pub(super) deadline: u8,
    pub(super) estimate: Nums<'a>,
    pub(super) covariance: Nums<'a>,
    pub(super) nis: Num,
    pub(super) certified: u8,
    pub(super) search_gap: Num,
}

#[derive(Serialize)]
pub(super) struct RunInfo<'a> {
    pub(super) version: &'static str,
    pub(super) controller: &'a str,
    pub(super) scenario: &'a str,
    pub(super) rate: Num,
    pub(super) plant: &'a str,
    pub(super) pusher: &'static str,
    pub(super) shape: &'static str,
    pub(super) a: Num,
    pub(super) b: Num,
    pub(super) radius: Num,
    pub(super) line_width: Num,
    pub(super) rows: usize,
    pub(super) push_rows: &'a [usize],
}

impl RunInfo<'_> {
    /// The fields as strings, for the MCAP metadata record.
    pub(super) fn strings(&self) -> BTreeMap<String, String> {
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
    r#""limited":{"type":"integer","minimum":0,"description":"bits: 1 speed, 2 acceleration, 4 turn-rate limit active"},"#,
    r#""frame_time":{"type":["number","null"],"description":"sample time of the camera frame the controller had [s]"},"#,
    r#""deadline":{"type":"integer","description":"0 on time, 1 deadline missed, 2 skipped (controller busy)"},"#,
    r#""estimate":{"type":"array","items":{"type":["number","null"]},"description":"state estimator: [x, y, theta, p] at its newest frame"},"#,
    r#""covariance":{"type":"array","items":{"type":["number","null"]},"description":"state estimator: diag P over [x, y, theta, p, d]"},"#,
    r#""nis":{"type":["number","null"],"description":"state estimator: normalised innovation squared"},"#,
    r#""certified":{"type":"integer","description":"exact search: 1 certified, 0 stopped early, 255 no search"},"#,
    r#""search_gap":{"type":["number","null"],"description":"exact search: proven relative gap"}"#,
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
