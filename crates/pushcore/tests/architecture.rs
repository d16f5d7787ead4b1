//! The crate's layers, checked (`docs/architecture.md`).
//!
//! Every module of `pushcore` sits in one layer; a module may use its own layer and the ones
//! below it, never one above. The test reads each source file's `crate::` paths (imports and
//! qualified paths alike, comments excluded) and fails on an edge that runs back up, so an
//! import cycle between layers cannot come back unnoticed.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Bottom to top. Keep in step with `docs/architecture.md` and `src/lib.rs`.
const LAYERS: [&str; 16] = [
    "error",      // error types every module may use; uses none of them
    "geometry",   // slider shapes, limit surface
    "model",      // point and line pusher: dynamics, Jacobians, pusher velocity
    "trajectory", // nominal trajectories
    "plant",      // the built-in velocity-driven quasi-static plant
    "sensing",    // camera frames: rate, noise, latency, loss (model §13)
    "estimator",  // offset-free EKF: frames and commands to state and disturbance
    "mpc",        // convex MPC: QP assembly and solve, schedules, offset-free observer
    "provenance", // which settings a model's labels were made with
    "mlp",        // weights file and allocation-free inference
    "classifier", // the learned mode schedule
    "hybrid",     // exact mode-schedule search (the MIQP)
    "controller", // the controller kinds behind one step
    "robot",      // measurements to state, approach, limits (model §12)
    "sim",        // closed-loop runner
    "log",        // MCAP writer of a run
];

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
    LAYERS.iter().position(|l| *l == m)
}

#[test]
fn every_module_has_a_layer() {
    let src = src_dir();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let unknown: Vec<String> =
        files.iter().filter_map(|f| module_of(&src, f)).filter(|m| layer(m).is_none()).collect::<Vec<_>>();
    assert!(unknown.is_empty(), "modules missing from LAYERS (and docs/architecture.md): {unknown:?}");
    let lib = fs::read_to_string(src.join("lib.rs")).unwrap();
    for l in LAYERS {
        assert!(lib.contains(&format!("pub mod {l};")), "LAYERS names {l}, which lib.rs does not declare");
    }
}

#[test]
fn no_import_runs_back_up_a_layer() {
    let mut bad = Vec::new();
    for (from, to, file) in edges() {
        match (layer(&from), layer(&to)) {
            (Some(a), Some(b)) if b > a => bad.push(format!("{file}: {from} (layer {a}) uses {to} (layer {b})")),
            (_, None) => bad.push(format!("{file}: {from} uses {to}, which is not a module of the crate")),
            _ => {}
        }
    }
    bad.sort();
    bad.dedup();
    assert!(bad.is_empty(), "imports against the layer order:\n{}", bad.join("\n"));
}

#[test]
fn docs_state_the_same_order() {
    let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/architecture.md");
    let text = fs::read_to_string(&doc).expect("docs/architecture.md exists");
    let order = LAYERS.join(" -> ");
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
    assert!(layer("sim") > layer("model"), "a model -> sim edge would be reported");
}
