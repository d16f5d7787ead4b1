//! The live view: one Foxglove context whose channels go to the WebSocket server (the
//! Foxglove app connects while the node runs) and, when asked, to an MCAP file: the same
//! channels serve both.
//!
//! Channels: `/scene` (`foxglove.SceneUpdate`: the slider, the pusher, the nominal slider,
//! the nominal path; with a goal task the goal outline, the plan's two pushes and the
//! finger's transit path instead of the nominal), `/pushpy/state` (JSON: track time, error, phase, schedule, command,
//! compute time, deadline misses, jitter) and `/pushpy/status` (JSON, the node's status at
//! 2 Hz, as on Zenoh).

use crate::runtime::{StepRecord, PHASE_NAMES};
use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Vector3 as FVec3,
};
use foxglove::{Channel, Context, RawChannel, Schema};
use pushcore::geometry::Shape;
use pushcore::Model;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const STATE_SCHEMA: &str = r#"{"type":"object","properties":{
"t":{"type":"number","description":"track time [s]"},
"error_mm":{"type":["number","null"],"description":"measured slider position error [mm]"},
"phase":{"type":"string"},
"schedule":{"type":"string","description":"mode per segment: s stick, l slide left, r slide right, . none"},
"command":{"type":"array","items":{"type":"number"},"description":"vx, vy [m/s], omega [rad/s]"},
"compute_ms":{"type":"number"},
"misses":{"type":"integer"},
"jitter_ms":{"type":"number"}}}"#;

/// What the view draws of a goal task (the main thread copies it from the control loop's).
#[derive(Debug, Clone, PartialEq)]
pub struct GoalScene {
    /// The goal pose `(x, y, θ)` (world).
    pub goal: [f64; 3],
    /// The planner's outline of the slider (counter-clockwise, body frame; face `k` runs from
    /// vertex `k` to `k + 1`).
    pub outline: Vec<[f64; 2]>,
    /// The finger's transit path of the last planner call (world; empty: none).
    pub path: Vec<[f64; 2]>,
}

/// The view's sinks and channels.
pub struct View {
    ctx: Arc<Context>,
    scene: Channel<SceneUpdate>,
    state: Arc<RawChannel>,
    status: Arc<RawChannel>,
    server: Option<foxglove::WebSocketServerHandle>,
    mcap: Option<(foxglove::McapWriterHandle<std::io::BufWriter<std::fs::File>>, PathBuf, PathBuf)>,
    model: Model,
    path: Vec<Point3>,
    path_sent: f64,
    /// The goal entities were drawn (a clear empties them once).
    goal_drawn: bool,
}

fn json_channel(ctx: &Arc<Context>, topic: &str, name: &str, schema: &str) -> Result<Arc<RawChannel>, String> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema.as_bytes().to_vec()))
        .build_raw()
        .map_err(|e| format!("foxglove channel {topic}: {e}"))
}

fn pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    let (s, c) = (0.5 * yaw).sin_cos();
    Pose { position: Some(FVec3 { x, y, z }), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: s, w: c }) }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

impl View {
    /// Starts the WebSocket server on `foxglove` (`host:port`) and the MCAP writer on
    /// `mcap` (written to `<mcap>.part` and renamed on close), either optional.
    ///
    /// # Errors
    /// A bad address, a port in use, a file that cannot be created.
    pub fn start(foxglove: Option<&str>, mcap: Option<&Path>, model: Model, path: &[[f64; 3]]) -> Result<Self, String> {
        let ctx = Context::new();
        let scene = ctx.channel_builder("/scene").build::<SceneUpdate>();
        let state = json_channel(&ctx, "/pushpy/state", "pushpy.State", STATE_SCHEMA)?;
        let status = json_channel(&ctx, "/pushpy/status", "pushpy.Status", r#"{"type":"object"}"#)?;
        let server = match foxglove {
            None => None,
            Some(addr) => {
                let (host, port) = addr.rsplit_once(':').ok_or(format!("foxglove address {addr:?}: want host:port"))?;
                let port: u16 = port.parse().map_err(|_| format!("foxglove address {addr:?}: bad port"))?;
                let h = foxglove::WebSocketServer::new()
                    .name("pushpy-node")
                    .bind(host, port)
                    .context(&ctx)
                    .start_blocking()
                    .map_err(|e| format!("foxglove server on {addr}: {e}"))?;
                Some(h)
            }
        };
        let mcap = match mcap {
            None => None,
            Some(p) => {
                let part = p.with_extension("mcap.part");
                let h = foxglove::McapWriter::new()
                    .context(&ctx)
                    .create_new_buffered_file(&part)
                    .map_err(|e| format!("{}: {e}", part.display()))?;
                Some((h, part, p.to_path_buf()))
            }
        };
        let path = path.iter().step_by(4).map(|p| Point3 { x: p[0], y: p[1], z: 0.0 }).collect();
        Ok(Self {
            ctx,
            scene,
            state,
            status,
            server,
            mcap,
            model,
            path,
            path_sent: f64::NEG_INFINITY,
            goal_drawn: false,
        })
    }

    /// The WebSocket server's port (`None`: no server).
    pub fn port(&self) -> Option<u16> {
        self.server.as_ref().map(|s| s.port())
    }

    fn slider_entity(&self, id: &str, p: &[f64; 3], c: Option<Color>) -> SceneEntity {
        let sp = self.model.slider().params();
        let h = 0.02;
        let mut e = SceneEntity { frame_id: "world".into(), id: id.into(), ..Default::default() };
        match sp.shape {
            Shape::Disk => e.cylinders.push(CylinderPrimitive {
                pose: Some(pose(p[0], p[1], 0.5 * h, p[2])),
                size: Some(FVec3 { x: 2.0 * sp.radius, y: 2.0 * sp.radius, z: h }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: c,
            }),
            Shape::Polygon => {
                // The outline as a closed line at the slider's pose.
                let mut points: Vec<Point3> =
                    self.model.slider().outline(0).iter().map(|q| Point3 { x: q[0], y: q[1], z: h }).collect();
                if let Some(&first) = points.first() {
                    points.push(first);
                }
                e.lines.push(LinePrimitive {
                    r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
                    pose: Some(pose(p[0], p[1], 0.0, p[2])),
                    thickness: 0.003,
                    scale_invariant: false,
                    points,
                    color: c,
                    ..Default::default()
                });
            }
            Shape::Rectangle => e.cubes.push(CubePrimitive {
                pose: Some(pose(p[0], p[1], 0.5 * h, p[2])),
                size: Some(FVec3 { x: sp.a, y: sp.b, z: h }),
                color: c,
            }),
        }
        e
    }

    /// The goal entities: the outline at the goal pose, the plan's pushes and the transit
    /// path. The plan's first push is drawn at the measured pose `slider` (the contact point
    /// and the finger's travel along the face's inward normal), the second at the goal pose,
    /// ending at its contact point (where the plan leaves the slider, within its residual).
    fn goal_entities(g: &GoalScene, r: &StepRecord, slider: &[f64; 3], entities: &mut Vec<SceneEntity>) {
        let strip = |points: Vec<Point3>, thickness: f64, c: Option<Color>| LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
            pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
            thickness,
            scale_invariant: false,
            points,
            color: c,
            ..Default::default()
        };
        let world = |p: &[f64; 3], q: [f64; 2], z: f64| {
            let (s, c) = p[2].sin_cos();
            Point3 { x: p[0] + c * q[0] - s * q[1], y: p[1] + s * q[0] + c * q[1], z }
        };
        let mut outline = SceneEntity { frame_id: "world".into(), id: "goal".into(), ..Default::default() };
        let mut points: Vec<Point3> = g.outline.iter().map(|&q| world(&g.goal, q, 0.02)).collect();
        if let Some(&first) = points.first() {
            points.push(first);
        }
        outline.lines.push(strip(points, 0.003, color(1.0, 0.6, 0.1, 0.9)));
        entities.push(outline);

        let mut plan = SceneEntity { frame_id: "world".into(), id: "goal_plan".into(), ..Default::default() };
        let n = g.outline.len();
        let finite = slider.iter().all(|v| v.is_finite());
        if let Some(p) = r.goal.and_then(|o| o.reference.plan).filter(|_| n >= 3 && finite) {
            for i in 0..2 {
                let k = p.face[i] % n;
                let (a, b) = (g.outline[k], g.outline[(k + 1) % n]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-12);
                let t = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
                let inward = [-t[1], t[0]];
                let contact = [a[0] + p.s[i] * t[0], a[1] + p.s[i] * t[1]];
                let u = if p.u[i].is_finite() { p.u[i] } else { 0.0 };
                let (at, from, to) = if i == 0 {
                    (slider, contact, [contact[0] + u * inward[0], contact[1] + u * inward[1]])
                } else {
                    (&g.goal, [contact[0] - u * inward[0], contact[1] - u * inward[1]], contact)
                };
                let c = if i == 0 { color(0.9, 0.2, 0.6, 1.0) } else { color(0.9, 0.2, 0.6, 0.5) };
                plan.lines.push(strip(vec![world(at, from, 0.025), world(at, to, 0.025)], 0.004, c));
                let q = world(at, contact, 0.025);
                plan.spheres.push(SpherePrimitive {
                    pose: Some(pose(q.x, q.y, q.z, 0.0)),
                    size: Some(FVec3 { x: 0.008, y: 0.008, z: 0.008 }),
                    color: c,
                });
            }
        }
        entities.push(plan);

        let mut path = SceneEntity { frame_id: "world".into(), id: "goal_path".into(), ..Default::default() };
        if g.path.len() >= 2 {
            let points = g.path.iter().map(|q| Point3 { x: q[0], y: q[1], z: 0.01 }).collect();
            path.lines.push(strip(points, 0.002, color(0.9, 0.3, 0.2, 0.7)));
        }
        entities.push(path);
    }

    /// Logs a period (the caller decimates to the view's rate); `goal`: the goal task's
    /// scene (`None`: tracking).
    pub fn log(&mut self, r: &StepRecord, jitter: f64, now: f64, goal: Option<&GoalScene>) {
        let mut entities = Vec::with_capacity(7);
        if r.slider.iter().all(|v| v.is_finite()) {
            entities.push(self.slider_entity("slider", &r.slider, color(0.2, 0.5, 0.9, 0.9)));
        }
        if let Some(g) = goal {
            Self::goal_entities(g, r, &r.slider, &mut entities);
            // The nominal is not what a goal task follows.
            entities.push(SceneEntity { frame_id: "world".into(), id: "nominal".into(), ..Default::default() });
            self.goal_drawn = true;
        } else if self.goal_drawn {
            // Back to the track: the goal's entities replaced by empty ones.
            self.goal_drawn = false;
            for id in ["goal", "goal_plan", "goal_path"] {
                entities.push(SceneEntity { frame_id: "world".into(), id: id.into(), ..Default::default() });
            }
        }
        if goal.is_none() && r.nominal.iter().all(|v| v.is_finite()) {
            entities.push(self.slider_entity("nominal", &r.nominal, color(0.6, 0.6, 0.6, 0.3)));
        }
        if r.pusher.iter().all(|v| v.is_finite()) {
            let mut e = SceneEntity { frame_id: "world".into(), id: "pusher".into(), ..Default::default() };
            e.spheres.push(SpherePrimitive {
                pose: Some(pose(r.pusher[0], r.pusher[1], 0.01, r.pusher[2])),
                size: Some(FVec3 { x: 0.01, y: 0.01, z: 0.01 }),
                color: color(0.9, 0.3, 0.2, 1.0),
            });
            entities.push(e);
        }
        if now - self.path_sent >= 1.0 {
            // Every second, so a client that connects late sees it.
            self.path_sent = now;
            let mut e = SceneEntity { frame_id: "world".into(), id: "path".into(), ..Default::default() };
            e.lines.push(LinePrimitive {
                r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
                pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
                thickness: 0.002,
                scale_invariant: false,
                points: self.path.clone(),
                color: color(0.3, 0.8, 0.3, 0.8),
                ..Default::default()
            });
            entities.push(e);
        }
        self.scene.log(&SceneUpdate { deletions: Vec::new(), entities });
        let schedule: String = r
            .command
            .schedule
            .iter()
            .map(|&m| match m {
                0 => 's',
                1 => 'l',
                2 => 'r',
                _ => '.',
            })
            .collect();
        let state = serde_json::json!({
            "t": r.t,
            "error_mm": if r.error.is_finite() { serde_json::json!(1e3 * r.error) } else { serde_json::Value::Null },
            "phase": PHASE_NAMES.get(r.command.phase as usize).copied().unwrap_or("unknown"),
            "schedule": schedule,
            "command": r.command.velocity,
            "compute_ms": 1e3 * r.command.compute_time,
            "misses": r.command.misses,
            "jitter_ms": 1e3 * jitter,
        });
        self.state.log(state.to_string().as_bytes());
    }

    /// Logs the status document.
    pub fn log_status(&self, status: &serde_json::Value) {
        self.status.log(status.to_string().as_bytes());
    }

    /// Stops the server and finishes the MCAP file (renamed into place only when complete).
    ///
    /// # Errors
    /// The MCAP file could not be finished.
    pub fn close(mut self) -> Result<(), String> {
        if let Some(s) = self.server.take() {
            drop(s.stop());
        }
        if let Some((h, part, dest)) = self.mcap.take() {
            h.close().map_err(|e| format!("{}: {e}", part.display()))?;
            std::fs::rename(&part, &dest).map_err(|e| format!("{}: {e}", dest.display()))?;
        }
        drop(self.ctx);
        Ok(())
    }
}
