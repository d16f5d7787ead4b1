//! The crate's module graph, checked (`docs/architecture.md`).
//!
//! Every module of `pushcore` lists the modules it may use ([`USES`]), all of them below it;
//! any other edge fails. The test reads each source file's `crate::` paths (imports and
//! qualified paths alike, comments excluded) and fails on an edge that runs back up, so an
//! import cycle between layers cannot come back unnoticed.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Every module and the modules it may use, bottom to top: a directed acyclic graph, not a
/// chain (siblings such as `plant` and `sensing` need not know each other; each edge is one
/// the design means). A module may use only modules listed before it. Keep in step with
/// `docs/architecture.md` and `src/lib.rs`, which state the order.
const USES: [(&str, &[&str]); 24] = [
    ("error", &[]),                                                  // error types every module may use
    ("counting", &[]),                                               // the counting allocator of the allocation checks
    ("rng", &[]),                                                    // seedable noise of the plant and the camera
    ("clock", &[]),                                                  // the time a budgeted search is handed
    ("outline", &["error"]),                                         // slider outlines: polygons, faces, limit surface
    ("geometry", &["error", "outline"]),                             // slider shapes and frames, limit surface
    ("model", &["error", "geometry"]),                               // pusher-slider dynamics, pusher velocity
    ("goal", &["error"]),                                            // the goal-pose planner: pushes, transits
    ("contact", &["error", "model"]), // the contact LCP, the resolution of a pusher velocity
    ("trajectory", &["error", "geometry", "goal", "model"]), // nominal trajectories (a push: goal::poly::advance)
    ("transition", &["model", "trajectory"]), // planned lobe switches of a nominal
    ("task", &["error", "geometry", "goal", "model", "trajectory"]), // a track or a goal pose
    ("plant", &["contact", "error", "geometry", "model", "rng"]), // the built-in quasi-static plant
    ("sensing", &["error", "model", "rng"]), // camera frames: rate, noise, latency, loss
    // The estimator predicts with the contact resolution the plant uses (`resolve_velocity`).
    ("estimator", &["contact", "error", "model", "sensing"]),
    ("mpc", &["error", "estimator", "geometry", "model", "sensing", "trajectory", "transition"]), // convex MPC, observer
    ("provenance", &["error", "geometry", "model", "mpc"]), // which settings a model's labels were made with
    ("mlp", &["error", "geometry", "model", "mpc", "provenance"]), // weights file, inference
    ("classifier", &["error", "geometry", "mlp", "model", "trajectory", "transition"]), // the learned mode schedule
    ("hybrid", &["classifier", "clock", "error", "model", "mpc", "trajectory"]), // exact mode-schedule search
    // The controller kinds behind one step, and the spec every entry point builds them from.
    (
        "controller",
        &[
            "classifier",
            "clock",
            "error",
            "estimator",
            "geometry",
            "hybrid",
            "mlp",
            "model",
            "mpc",
            "provenance",
            "trajectory",
        ],
    ),
    ("robot", &["controller", "error", "geometry", "goal", "model", "mpc", "sensing", "task", "trajectory"]), // measurements, approach, limits
    (
        "sim",
        &[
            "controller",
            "error",
            "estimator",
            "geometry",
            "goal",
            "model",
            "mpc",
            "plant",
            "robot",
            "sensing",
            "task",
            "trajectory",
        ],
    ), // closed loop
    ("log", &["error", "geometry", "model", "mpc", "sim", "trajectory"]), // MCAP writer of a run
];

/// The modules bottom to top.
fn layers() -> Vec<&'static str> {
    USES.iter().map(|(m, _)| *m).collect()
}

fn allowed(from: &str, to: &str) -> bool {
    USES.iter().any(|(m, uses)| *m == from && uses.contains(&to))
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).expect("src is readable") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file belongs to (`mpc/qp.rs` -> `mpc`), `None` for `lib.rs`.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).expect("file under src");
    let first = rel.components().next()?.as_os_str().to_string_lossy().into_owned();
    let name = first.strip_suffix(".rs").unwrap_or(&first).to_string();
    (name != "lib").then_some(name)
}

/// Names re-exported at the crate root (`pub use model::{Mode, ...}`) and the module each
/// comes from, so `crate::Result` counts as a use of `error`.
fn root_reexports(lib: &str) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    for stmt in lib.split(';') {
        let stmt = stmt.trim();
        let Some(rest) = stmt.strip_prefix("pub use ") else { continue };
        let Some((module, names)) = rest.split_once("::") else { continue };
        for name in names.trim_matches(|c| c == '{' || c == '}').split(',') {
            let name = name.trim();
            if !name.is_empty() {
                map.insert(name.to_string(), module.trim().to_string());
            }
        }
    }
    map
}

/// Code without comments (line comments, doc comments and block comments).
fn strip_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_block = 0usize;
    for line in text.lines() {
        let mut rest = line;
        let mut kept = String::new();
        loop {
            if in_block > 0 {
                match rest.find("*/") {
                    Some(i) => {
                        in_block -= 1;
                        rest = &rest[i + 2..];
                    }
                    None => break,
                }
            } else {
                let lc = rest.find("//");
                let bc = rest.find("/*");
                match (lc, bc) {
                    (Some(l), Some(b)) if b < l => {
                        kept.push_str(&rest[..b]);
                        in_block += 1;
                        rest = &rest[b + 2..];
                    }
                    (None, Some(b)) => {
                        kept.push_str(&rest[..b]);
                        in_block += 1;
                        rest = &rest[b + 2..];
                    }
                    (Some(l), _) => {
                        kept.push_str(&rest[..l]);
                        break;
                    }
                    (None, None) => {
                        kept.push_str(rest);
                        break;
                    }
                }
            }
        }
        out.push_str(&kept);
        out.push('\n');
    }
    out
}

/// The modules a piece of code names through `crate::`: `crate::a::b`, and each branch of
/// `crate::{a::x, b}`.
fn crate_refs(code: &str, reexports: &BTreeMap<String, String>) -> Vec<String> {
    let ident = |s: &str| -> String { s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect() };
    let mut refs = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `pushcore::` would not match, but `foocrate::` must not either
        }
        let names: Vec<String> = if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            // Top-level branches of the group only (nested braces belong to a branch).
            let mut depth = 0;
            let mut branches = vec![String::new()];
            for c in group[..end].chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => branches.push(String::new()),
                    _ => branches.last_mut().expect("non-empty").push(c),
                }
            }
            branches.iter().map(|b| ident(b.trim())).collect()
        } else {
            vec![ident(rest)]
        };
        for n in names.into_iter().filter(|n| !n.is_empty()) {
            match reexports.get(&n) {
                Some(m) => refs.push(m.clone()),
                None => refs.push(n),
            }
        }
    }
    refs
}

/// Every `crate::` edge between different modules: (from, to, file).
fn edges() -> Vec<(String, String, String)> {
    let src = src_dir();
    let lib = fs::read_to_string(src.join("lib.rs")).expect("lib.rs");
    let reexports = root_reexports(&strip_comments(&lib));
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let Some(from) = module_of(&src, &f) else { continue };
        let code = strip_comments(&fs::read_to_string(&f).expect("source file"));
        for to in crate_refs(&code, &reexports) {
            if to != from {
                out.push((from.clone(), to, f.strip_prefix(&src).unwrap().display().to_string()));
            }
        }
    }
    out
}

fn layer(m: &str) -> Option<usize> {
    USES.iter().position(|(l, _)| *l == m)
}

#[test]
fn every_module_has_a_layer() {
    let src = src_dir();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let unknown: Vec<String> =
        files.iter().filter_map(|f| module_of(&src, f)).filter(|m| layer(m).is_none()).collect::<Vec<_>>();
    assert!(unknown.is_empty(), "modules missing from USES (and docs/architecture.md): {unknown:?}");
    let lib = fs::read_to_string(src.join("lib.rs")).unwrap();
    for l in layers() {
        assert!(lib.contains(&format!("pub mod {l};")), "USES names {l}, which lib.rs does not declare");
    }
}

#[test]
fn the_graph_has_no_cycle() {
    // A module may only use modules listed before it, so the graph is acyclic.
    for (k, (m, uses)) in USES.iter().enumerate() {
        for u in *uses {
            let at = layer(u).unwrap_or_else(|| panic!("{m} uses {u}, which USES does not list"));
            assert!(at < k, "{m} uses {u}, which is listed after it");
        }
    }
}

#[test]
fn every_import_is_an_edge_of_the_graph() {
    let mut bad = Vec::new();
    for (from, to, file) in edges() {
        match (layer(&from), layer(&to)) {
            (Some(_), Some(_)) if allowed(&from, &to) => {}
            (Some(a), Some(b)) => bad.push(format!("{file}: {from} ({a}) uses {to} ({b}), not an edge of USES")),
            (_, None) => bad.push(format!("{file}: {from} uses {to}, which is not a module of the crate")),
            _ => {}
        }
    }
    bad.sort();
    bad.dedup();
    assert!(bad.is_empty(), "imports outside the module graph:\n{}", bad.join("\n"));
}

#[test]
fn docs_state_the_same_order() {
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/architecture.md");
    let text = fs::read_to_string(&doc).expect("docs/architecture.md exists");
    let order = layers().join(" -> ");
    assert!(text.contains(&order), "docs/architecture.md must state the layer order `{order}`");
    let lib = fs::read_to_string(src_dir().join("lib.rs")).unwrap();
    assert!(lib.contains(&order), "the crate docs (src/lib.rs) must state the layer order `{order}`");
}

#[test]
fn the_checker_sees_a_back_edge() {
    // The parser itself: a group import, a qualified path and a root re-export are edges;
    // a comment is not.
    let re = root_reexports("pub use error::{Error, Result};");
    let code =
        strip_comments("use crate::{sim::Trace, model::State};\n// crate::robot\nfn f() -> crate::Result<()> {}");
    let mut refs = crate_refs(&code, &re);
    refs.sort();
    assert_eq!(refs, vec!["error", "model", "sim"]);
    assert!(!allowed("model", "sim") && allowed("sim", "model"), "a model -> sim edge would be reported");
    assert!(!allowed("sensing", "plant"), "siblings need not know each other");
    assert!(!allowed("estimator", "plant"), "the estimator shares the contact physics, not the plant");
}
