//! MCAP logging: a closed-loop trace written with `write_mcap` and read back with the
//! `mcap` crate.

use pushcore::log::{write_mcap, LogMeta, LogSummary, MAX_PATH_POINTS, SCENE_STRIDE};
use pushcore::model::wrap_angle;
use pushcore::mpc::{Mpc, MpcSettings};
use pushcore::sim::{Controller, Sim, SimSettings, Trace};
use pushcore::{Error, Model, PlantSettings, PusherKind, Track};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn run(kind: PusherKind, duration: f64, rate: f64) -> (Trace, Model) {
    let model = Model::paper(kind);
    let mpc = Mpc::new(model, Track::paper(), MpcSettings::paper(kind)).unwrap();
    let mut plant = PlantSettings::default();
    plant.pusher.kind = kind;
    let s = SimSettings { duration, rate, plant, ..Default::default() };
    (Sim::new(Controller::Fom(mpc), Track::paper(), s).unwrap().run().unwrap(), model)
}

fn meta(rate: f64) -> LogMeta {
    LogMeta { controller: "fom".into(), scenario: "nominal".into(), rate, plant: "builtin".into() }
}

/// A fresh, empty directory under the system temp dir; removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("pushcore-log-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }

    fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Messages per topic, parsed.
fn read_back(path: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.log_time, m.publish_time);
        let v: Value = serde_json::from_slice(&m.data).expect("message is valid JSON");
        out.entry(m.channel.topic.clone()).or_default().push((m.log_time, v));
    }
    out
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

#[test]
fn a_run_reads_back_with_schemas_counts_and_values() {
    for kind in [PusherKind::Point, PusherKind::Line] {
        let (trace, model) = run(kind, 1.0, 50.0);
        let n = trace.len();
        assert_eq!(n, 50);
        let dir = TempDir::new(kind.name());
        let path = dir.0.join("run.mcap");
        let summary = write_mcap(&path, &trace, &model, &Track::paper(), &meta(50.0)).unwrap();

        // Nothing but the file itself.
        assert_eq!(dir.entries(), vec!["run.mcap".to_string()]);
        let n_scene = 1 + n.div_ceil(SCENE_STRIDE);
        let expected = vec![
            ("/run".to_string(), 1),
            ("/tf".to_string(), 2 * n),
            ("/scene".to_string(), n_scene),
            ("/metrics".to_string(), n),
        ];
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(
            summary,
            LogSummary { messages: 1 + 3 * n + n_scene, channels: expected.clone(), bytes: bytes.len() as u64 }
        );

        // Summary section: channels, schemas, statistics, the metadata record.
        let s = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
        let mut channels: Vec<(String, String, String, String)> = s
            .channels
            .values()
            .map(|c| {
                let schema = c.schema.as_ref().expect("every channel has a schema");
                serde_json::from_slice::<Value>(&schema.data).expect("schema is valid JSON");
                (c.topic.clone(), schema.name.clone(), schema.encoding.clone(), c.message_encoding.clone())
            })
            .collect();
        channels.sort();
        let js = |t: &str, s: &str| (t.to_string(), s.to_string(), "jsonschema".to_string(), "json".to_string());
        assert_eq!(
            channels,
            vec![
                js("/metrics", "pushpy.StepMetrics"),
                js("/run", "pushpy.RunInfo"),
                js("/scene", "foxglove.SceneUpdate"),
                js("/tf", "foxglove.FrameTransform"),
            ]
        );
        let stats = s.stats.as_ref().unwrap();
        assert_eq!(stats.message_count as usize, summary.messages);
        for (id, count) in &stats.channel_message_counts {
            let topic = &s.channels[id].topic;
            let want = expected.iter().find(|(t, _)| t == topic).unwrap().1;
            assert_eq!(*count as usize, want, "{topic}");
        }
        assert_eq!(s.metadata_indexes.len(), 1);
        let md = mcap::read::metadata(&bytes, &s.metadata_indexes[0]).unwrap();
        assert_eq!(md.name, "pushpy");
        assert_eq!(md.metadata["pusher"], kind.name());
        assert_eq!(md.metadata["rows"], n.to_string());

        // Messages.
        let topics = read_back(&path);
        for (topic, count) in &expected {
            assert_eq!(topics[topic].len(), *count, "{topic}");
        }
        let run = &topics["/run"][0].1;
        assert_eq!(run["controller"], "fom");
        assert_eq!(run["scenario"], "nominal");
        assert_eq!(run["pusher"], kind.name());
        assert_eq!(run["rows"], n);
        assert!((f(&run["a"]) - model.slider().params().a).abs() < 1e-12);

        for (k, (time, m)) in topics["/metrics"].iter().enumerate() {
            let t = trace.t[k];
            assert_eq!(*time, (t * 1e9).round() as u64);
            assert!((f(&m["t"]) - t).abs() < 1e-12);
            let x = &trace.x[4 * k..4 * k + 4];
            let xs = &trace.x_star[4 * k..4 * k + 4];
            let e = ((x[0] - xs[0]).powi(2) + (x[1] - xs[1]).powi(2)).sqrt();
            assert!((f(&m["position_error"]) - e).abs() < 1e-12, "row {k}");
            assert!((f(&m["orientation_error"]) - wrap_angle(x[2] - xs[2])).abs() < 1e-12);
            assert_eq!(m["u0"].as_array().unwrap().len(), model.nu());
            assert_eq!(m["x"].as_array().unwrap().len(), 4);
            assert_eq!(m["command"].as_array().unwrap().len(), 3);
            assert_eq!(m["schedule"].as_str().unwrap().len(), 8, "row {k}: a FOM run never safe-stops");
            assert_eq!(m["contact"], i64::from(trace.contact[k]));
        }

        let tf = &topics["/tf"];
        for k in [0, n / 2, n - 1] {
            let (slider, pusher) = (&tf[2 * k].1, &tf[2 * k + 1].1);
            assert_eq!(slider["parent_frame_id"], "world");
            assert_eq!(slider["child_frame_id"], "slider");
            assert_eq!(pusher["child_frame_id"], "pusher");
            assert!((f(&slider["translation"]["x"]) - trace.x[4 * k]).abs() < 1e-12);
            assert!((f(&pusher["translation"]["y"]) - trace.pusher[3 * k + 1]).abs() < 1e-12);
            let r = &slider["rotation"];
            let theta = 2.0 * f(&r["z"]).atan2(f(&r["w"]));
            assert!(wrap_angle(theta - trace.x[4 * k + 2]).abs() < 1e-9);
            let ts = &slider["timestamp"];
            let t = trace.t[k];
            assert_eq!(
                ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap(),
                (t * 1e9).round() as u64
            );
        }

        let scene = &topics["/scene"];
        let path_entity = &scene[0].1["entities"][0];
        assert_eq!(path_entity["frame_id"], "world");
        let line = &path_entity["lines"][0];
        assert_eq!(line["type"], 0);
        let points = line["points"].as_array().unwrap().len();
        assert!((2..=MAX_PATH_POINTS).contains(&points));
        let bodies = scene[1].1["entities"].as_array().unwrap();
        assert_eq!(bodies[0]["frame_id"], "slider");
        let size = &bodies[0]["cubes"][0]["size"];
        assert!((f(&size["x"]) - model.slider().params().a).abs() < 1e-12);
        assert!((f(&size["y"]) - model.slider().params().b).abs() < 1e-12);
        assert_eq!(bodies[1]["frame_id"], "pusher");
        assert_eq!(bodies[1]["spheres"].as_array().unwrap().len(), model.n_contacts());
        for e in scene.iter().flat_map(|(_, u)| u["entities"].as_array().unwrap()) {
            for key in ["arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models", "metadata"]
            {
                assert!(e[key].is_array(), "entity field {key}");
            }
        }
    }
}

#[test]
fn non_finite_numbers_become_null() {
    let (mut trace, model) = run(PusherKind::Point, 0.2, 50.0);
    trace.objective[3] = f64::INFINITY;
    trace.compute_time[4] = f64::NAN;
    trace.schedule[8 * 5..8 * 6].fill(255);
    let dir = TempDir::new("nonfinite");
    let path = dir.0.join("run.mcap");
    write_mcap(&path, &trace, &model, &Track::paper(), &meta(50.0)).unwrap();
    let metrics = &read_back(&path)["/metrics"];
    assert!(metrics[3].1["objective"].is_null());
    assert!(metrics[4].1["compute_time"].is_null());
    assert!(metrics[2].1["objective"].is_f64());
    assert_eq!(metrics[5].1["schedule"], "");
}

#[test]
fn a_missing_directory_is_an_error_and_leaves_nothing() {
    let (trace, model) = run(PusherKind::Line, 0.1, 50.0);
    let dir = TempDir::new("missing");
    let path = dir.0.join("no").join("such").join("run.mcap");
    let r = write_mcap(&path, &trace, &model, &Track::paper(), &meta(50.0));
    assert!(matches!(r, Err(Error::Io(_))), "{r:?}");
    assert!(!dir.0.join("no").exists());
    assert!(dir.entries().is_empty());
}

#[test]
fn a_failed_write_keeps_the_old_file() {
    let (trace, model) = run(PusherKind::Point, 0.1, 50.0);
    let dir = TempDir::new("keep");
    let path = dir.0.join("run.mcap");
    std::fs::write(&path, b"old").unwrap();

    let mut bad = trace.clone();
    bad.x.pop();
    assert!(matches!(write_mcap(&path, &bad, &model, &Track::paper(), &meta(50.0)), Err(Error::Input(_))));
    let mut bad = trace.clone();
    bad.push_rows.push(trace.len());
    assert!(write_mcap(&path, &bad, &model, &Track::paper(), &meta(50.0)).is_err());
    // The line pusher's model does not match a point pusher's trace.
    assert!(write_mcap(&path, &trace, &Model::paper(PusherKind::Line), &Track::paper(), &meta(50.0)).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(dir.entries(), vec!["run.mcap".to_string()]);

    // A directory as the target: the temporary file is written, the rename fails, and the
    // temporary file is removed.
    let target = dir.0.join("a_dir");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    assert!(matches!(write_mcap(&target, &trace, &model, &Track::paper(), &meta(50.0)), Err(Error::Io(_))));
    assert_eq!(dir.entries(), vec!["a_dir".to_string(), "run.mcap".to_string()]);

    // And a good write replaces the old file.
    write_mcap(&path, &trace, &model, &Track::paper(), &meta(50.0)).unwrap();
    assert_eq!(read_back(&path)["/metrics"].len(), trace.len());
}

/// Size of a 10 s run at 250 Hz (`cargo test --release --test log -- --ignored --nocapture`).
#[test]
#[ignore = "measurement, prints the file size"]
fn size_of_a_ten_second_run() {
    let (trace, model) = run(PusherKind::Point, 10.0, 250.0);
    let dir = TempDir::new("size");
    let path = dir.0.join("run.mcap");
    let start = std::time::Instant::now();
    let s = write_mcap(&path, &trace, &model, &Track::paper(), &meta(250.0)).unwrap();
    println!("rows {} written in {:?}: {s:?}", trace.len(), start.elapsed());
}
