//! Weights loading and allocation-free inference for the mode-schedule network (model §7).
//!
//! # Network
//!
//! ```text
//! z0 = (e - mean) / std                          e: the 4 classifier features
//! z1 = relu(W1 z0 + b1)    W1: [32, 4]
//! z2 = relu(W2 z1 + b2)    W2: [50, 32]
//! z3 = relu(W3 z2 + b3)    W3: [50, 50]
//! shared:       logits = Wh z3 + bh             Wh: [24, 50], logits[3 k + m]
//! per_segment:  logits[3 k .. 3 k + 3] = Wh_k z3_k + bh_k    (8 trunks, Wh_k: [3, 50])
//! mode_k = argmax_m logits[3 k + m]               (ties -> lowest m)
//! ```
//!
//! `k` is the segment (0..8), `m` the mode label in the order `stick, slide_left,
//! slide_right` ([`Mode`]). Weights are in Torch's `nn.Linear` layout: `[out, in]`,
//! row-major, `y_i = b_i + Σ_j W[i, j] x_j`.
//!
//! # File format (`format = "pushpy-modes"`, `format_version = "1"`)
//!
//! A [safetensors](https://github.com/huggingface/safetensors) file. Every tensor is
//! little-endian **F32**: it is Torch's training precision, so the file holds exactly the
//! trained parameters at half the size of F64. [`Mlp`] widens them to `f64` at load time and
//! evaluates in `f64`; against Torch's `f32` forward pass the logits agree to `1e-5`.
//!
//! Tensors (all required, no others allowed):
//!
//! | name                                   | shape     | architecture  |
//! |----------------------------------------|-----------|---------------|
//! | `norm.mean`, `norm.std`                | `[n]`     | both          |
//! | `trunk.0.weight`, `trunk.0.bias`       | `[32, n]`, `[32]`  | `shared` |
//! | `trunk.1.weight`, `trunk.1.bias`       | `[50, 32]`, `[50]` | `shared` |
//! | `trunk.2.weight`, `trunk.2.bias`       | `[50, 50]`, `[50]` | `shared` |
//! | `head.weight`, `head.bias`             | `[24, 50]`, `[24]` | `shared` |
//! | `seg{k}.trunk.{j}.weight` / `.bias`    | as `trunk.{j}`     | `per_segment`, `k = 0..8` |
//! | `seg{k}.head.weight`, `seg{k}.head.bias` | `[3, 50]`, `[3]` | `per_segment`, `k = 0..8` |
//!
//! Every value must be finite and every `norm.std` entry `> 0`. The network reads `n = 4`
//! inputs, the tracking error of [`crate::classifier::features`], or `n = 5`: the error and
//! the track's turn direction ([`crate::classifier::turn`]), for a slider that is not its own
//! mirror image, whose network cannot tell the turns apart by the mirror.
//!
//! Metadata (`__metadata__`, all values strings; no other keys allowed):
//!
//! | key              | value                                                        |
//! |------------------|--------------------------------------------------------------|
//! | `format`         | `pushpy-modes`                                               |
//! | `format_version` | `2` (`1`: a file from before label settings were recorded, see below) |
//! | `pusher`         | `point` or `line`; must equal [`Expect::pusher`]             |
//! | `architecture`   | `shared` or `per_segment`                                    |
//! | `hidden`         | `32,50,50`                                                   |
//! | `segments`       | segment lengths, e.g. `1,5,5,5,5,5,5,4`; must equal [`Expect::segments`] written the same way (8 entries, no spaces) |
//! | `mode_order`     | `stick,slide_left,slide_right`                               |
//! | `symmetry`       | `true` or `false`: whether the network was trained on mirrored inputs (see [`crate::classifier`]) |
//! | `dataset_digest` | non-empty lowercase or uppercase hex digest of the training set |
//! | `train_report`   | optional, a JSON document                                    |
//! | `mpc_settings`   | the [`MpcSettings`] the labels were made with, as JSON; its `pusher` and `segments` must equal the keys above |
//! | `slider_params`  | the [`SliderParams`] of the labels, as JSON                  |
//! | `pusher_params`  | the [`PusherParams`] of the labels, as JSON; its `kind` must equal `pusher` |
//!
//! The last three are required in version 2 and not allowed in version 1. Each must parse as
//! its type (unknown fields are errors, missing ones take the type's serde defaults) and
//! validate, and slider and pusher must form a valid [`Model`]. They are what
//! [`crate::provenance::check`] compares with a controller; a version 1 file loads with
//! [`WeightsMeta::labelled_with`] = `None`, which a learned controller refuses unless
//! overridden.
//!
//! `python/trainer/export.py` writes and validates the same format.

pub use crate::error::{WeightsError, FORMAT_VERSION, LEGACY_FORMAT_VERSION};
use crate::geometry::{Slider, SliderParams};
use crate::model::{Mode, Model, PusherKind, PusherParams};
use crate::mpc::MpcSettings;
use crate::provenance::LabelSettings;
use safetensors::tensor::Metadata;
use safetensors::{Dtype, SafeTensorError, SafeTensors};
use std::collections::HashMap;
use std::path::Path;

/// Number of input features: the tracking error.
pub const N_INPUT: usize = 4;
/// Number of input features with the turn direction (a network reads [`N_INPUT`] or these).
pub const N_FEATURES: usize = 5;
/// Number of schedule segments the network predicts.
pub const N_SEGMENTS: usize = 8;
/// Number of modes per segment.
pub const N_MODES: usize = 3;
/// Number of logits, `N_SEGMENTS * N_MODES`, segment-major.
pub const N_LOGITS: usize = N_SEGMENTS * N_MODES;
/// Hidden layer widths.
pub const HIDDEN: [usize; 3] = [32, 50, 50];
/// Value of the `format` metadata key.
pub const FORMAT: &str = "pushpy-modes";
/// The metadata keys holding the label settings (version 2 only).
pub const LABEL_METADATA: [&str; 3] = ["mpc_settings", "slider_params", "pusher_params"];
/// Value of the `mode_order` metadata key.
pub const MODE_ORDER: &str = "stick,slide_left,slide_right";

const MAX_WIDTH: usize = 50;
const HIDDEN_STR: &str = "32,50,50";
/// Every metadata key a file may hold.
pub const KNOWN_METADATA: [&str; 13] = [
    "format",
    "format_version",
    "pusher",
    "architecture",
    "hidden",
    "segments",
    "mode_order",
    "symmetry",
    "dataset_digest",
    "train_report",
    "mpc_settings",
    "slider_params",
    "pusher_params",
];

/// What the caller requires of a weights file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Expect<'a> {
    /// The pusher the controller runs.
    pub pusher: PusherKind,
    /// The MPC's segment lengths (the schedule the network predicts); must have
    /// [`N_SEGMENTS`] entries to match any valid file.
    pub segments: &'a [usize],
}

/// Trunk-and-head layout of the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Architecture {
    /// One trunk, one `50 -> 24` head.
    Shared,
    /// One trunk and `50 -> 3` head per segment.
    PerSegment,
}

impl Architecture {
    /// `"shared"` or `"per_segment"`.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::Shared => "shared",
            Architecture::PerSegment => "per_segment",
        }
    }

    /// Parses [`Architecture::name`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "shared" => Some(Architecture::Shared),
            "per_segment" => Some(Architecture::PerSegment),
            _ => None,
        }
    }
}

/// The validated metadata of a weights file.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightsMeta {
    /// `format_version` of the file (1 or 2).
    pub format_version: u32,
    /// Pusher the network was trained for.
    pub pusher: PusherKind,
    /// Network layout.
    pub architecture: Architecture,
    /// Segment lengths of the predicted schedule.
    pub segments: Vec<usize>,
    /// Whether the network expects mirrored inputs on `ω* > 0` (see [`crate::classifier`]).
    pub symmetry: bool,
    /// Hex digest of the training set.
    pub dataset_digest: String,
    /// Optional training report (JSON).
    pub train_report: Option<String>,
    /// The settings the labels were made with; `None` for a version 1 file. Boxed: the
    /// classifier sits in the controller, and only loading reads this.
    pub labelled_with: Option<Box<LabelSettings>>,
}

/// A dense layer, `[out, in]` row-major weights.
#[derive(Debug, Clone, PartialEq)]
struct Dense {
    w: Vec<f64>,
    b: Vec<f64>,
    n_in: usize,
}

impl Dense {
    /// `y[i] = W[i, :] x[..n_in] + b[i]` for every output `i`, then ReLU if asked.
    #[inline]
    fn apply(&self, x: &[f64], y: &mut [f64], relu: bool) {
        let x = &x[..self.n_in];
        for (i, (row, bi)) in self.w.chunks_exact(self.n_in).zip(&self.b).enumerate() {
            let mut s = *bi;
            for (wij, xj) in row.iter().zip(x) {
                s += wij * xj;
            }
            y[i] = if relu { s.max(0.0) } else { s };
        }
    }
}

/// Three hidden layers and a head.
#[derive(Debug, Clone, PartialEq)]
struct Net {
    trunk: [Dense; 3],
    head: Dense,
}

impl Net {
    /// Head output for a normalised input into `out` (as long as the head's output).
    #[inline]
    fn forward(&self, z0: &[f64; N_FEATURES], out: &mut [f64]) {
        let mut a = [0.0; MAX_WIDTH];
        let mut b = [0.0; MAX_WIDTH];
        self.trunk[0].apply(z0, &mut a, true);
        self.trunk[1].apply(&a, &mut b, true);
        self.trunk[2].apply(&b, &mut a, true);
        self.head.apply(&a, out, false);
    }
}

/// The loaded mode-schedule network. Immutable after loading; inference allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    meta: WeightsMeta,
    /// Inputs the network reads: [`N_INPUT`] or [`N_FEATURES`].
    n_input: usize,
    mean: [f64; N_FEATURES],
    std: [f64; N_FEATURES],
    /// One net (shared) or [`N_SEGMENTS`] nets (per segment).
    nets: Vec<Net>,
}

impl Mlp {
    /// Reads and validates a weights file (see the module docs for the format).
    pub fn load(path: impl AsRef<Path>, expect: &Expect<'_>) -> crate::Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| crate::Error::Io(format!("{}: {e}", path.display())))?;
        Ok(Self::from_bytes(&bytes, expect)?)
    }

    /// Validates a weights file held in memory. Never panics, whatever the bytes.
    pub fn from_bytes(bytes: &[u8], expect: &Expect<'_>) -> Result<Self, WeightsError> {
        let (metadata, data) = parse(bytes)?;
        let meta = read_meta(&metadata, expect)?;
        let mut tensors = Tensors { metadata: &metadata, data, seen: Vec::new() };
        let n_input = tensors.input_width("norm.mean");
        let mean = tensors.take_norm("norm.mean", n_input)?;
        let std = tensors.take_norm("norm.std", n_input)?;
        if let Some((index, &value)) = std[..n_input].iter().enumerate().find(|(_, s)| **s <= 0.0) {
            return Err(WeightsError::BadNormalisation { index, value });
        }
        let nets = match meta.architecture {
            Architecture::Shared => vec![tensors.take_net("", N_LOGITS, n_input)?],
            Architecture::PerSegment => (0..N_SEGMENTS)
                .map(|k| tensors.take_net(&format!("seg{k}."), N_MODES, n_input))
                .collect::<Result<_, _>>()?,
        };
        tensors.finish()?;
        Ok(Mlp { meta, n_input, mean, std, nets })
    }

    /// The file's metadata.
    pub fn meta(&self) -> &WeightsMeta {
        &self.meta
    }

    /// Inputs the network reads: [`N_INPUT`] (the tracking error) or [`N_FEATURES`] (and the
    /// turn direction).
    pub fn n_input(&self) -> usize {
        self.n_input
    }

    /// The segment-major logits `out[3 k + m]` for the tracking error `input` (a network that
    /// also reads the turn direction is given 0, a straight track). Allocation-free.
    pub fn logits(&self, input: &[f64; N_INPUT], out: &mut [f64; N_LOGITS]) {
        let mut full = [0.0; N_FEATURES];
        full[..N_INPUT].copy_from_slice(input);
        self.logits_features(&full, out);
    }

    /// The segment-major logits for the features with the turn direction; a network of
    /// [`N_INPUT`] inputs reads the first four. Allocation-free.
    pub fn logits_features(&self, input: &[f64; N_FEATURES], out: &mut [f64; N_LOGITS]) {
        let mut z0 = [0.0; N_FEATURES];
        for i in 0..self.n_input {
            z0[i] = (input[i] - self.mean[i]) / self.std[i];
        }
        match self.meta.architecture {
            // `from_bytes` builds exactly one net for `Shared`.
            Architecture::Shared => self.nets[0].forward(&z0, out),
            Architecture::PerSegment => {
                for (net, seg) in self.nets.iter().zip(out.chunks_exact_mut(N_MODES)) {
                    net.forward(&z0, seg);
                }
            }
        }
    }

    /// The predicted mode of each segment: argmax of its logits, ties going to the lowest
    /// mode index. Allocation-free. A non-finite input yields NaN logits and hence
    /// [`Mode::Stick`] for every segment; callers validate the state before.
    pub fn predict(&self, input: &[f64; N_INPUT]) -> [Mode; N_SEGMENTS] {
        let mut logits = [0.0; N_LOGITS];
        self.logits(input, &mut logits);
        argmax_schedule(&logits)
    }

    /// [`Mlp::predict`] for the features with the turn direction. Allocation-free.
    pub fn predict_features(&self, input: &[f64; N_FEATURES]) -> [Mode; N_SEGMENTS] {
        let mut logits = [0.0; N_LOGITS];
        self.logits_features(input, &mut logits);
        argmax_schedule(&logits)
    }
}

/// Per-segment argmax of segment-major logits; ties (and NaN) go to the lowest mode index.
pub fn argmax_schedule(logits: &[f64; N_LOGITS]) -> [Mode; N_SEGMENTS] {
    let mut modes = [Mode::Stick; N_SEGMENTS];
    for (mode, seg) in modes.iter_mut().zip(logits.chunks_exact(N_MODES)) {
        let mut best = 0;
        for m in 1..N_MODES {
            if seg[m] > seg[best] {
                best = m;
            }
        }
        *mode = Mode::ALL[best];
    }
    modes
}

/// Parses the container into its metadata and data section.
///
/// `safetensors` 0.8.0 computes `offsets_end + 8 + header_len` unchecked, which overflows (a
/// panic with overflow checks, a wrap-around otherwise) for a header whose offsets sum to
/// near `u64::MAX`; so the declared offsets are bounded by the file size before the crate
/// sees them.
fn parse(bytes: &[u8]) -> Result<(Metadata, &[u8]), WeightsError> {
    let Some(prefix) = bytes.get(..8) else {
        return Err(WeightsError::Truncated { expected: 8, found: bytes.len() });
    };
    let mut n = [0u8; 8];
    n.copy_from_slice(prefix);
    let header_end = u64::from_le_bytes(n).saturating_add(8);
    if header_end > bytes.len() as u64 {
        return Err(WeightsError::Truncated { expected: header_end, found: bytes.len() });
    }
    // header_end <= bytes.len(), so the casts are lossless.
    let (header, data) = bytes[8..].split_at(header_end as usize - 8);
    let mut max_offset = 0u64;
    if let Ok(serde_json::Value::Object(map)) = serde_json::from_slice(header) {
        for (name, info) in &map {
            if name == "__metadata__" {
                continue;
            }
            if let Some(offsets) = info.get("data_offsets").and_then(|o| o.as_array()) {
                for o in offsets.iter().filter_map(|o| o.as_u64()) {
                    max_offset = max_offset.max(o);
                }
            }
        }
    }
    // An ill-formed header falls through to the crate, which reports it.
    if max_offset > data.len() as u64 {
        return Err(WeightsError::Truncated { expected: header_end.saturating_add(max_offset), found: bytes.len() });
    }
    match SafeTensors::read_metadata(bytes) {
        Ok((_, metadata)) => Ok((metadata, data)),
        Err(SafeTensorError::HeaderTooSmall | SafeTensorError::InvalidHeaderLength) => {
            Err(WeightsError::Truncated { expected: header_end, found: bytes.len() })
        }
        Err(SafeTensorError::MetadataIncompleteBuffer) => {
            Err(WeightsError::Corrupt("tensor data does not cover the file exactly".into()))
        }
        Err(other) => Err(WeightsError::Corrupt(other.to_string())),
    }
}

fn read_meta(metadata: &Metadata, expect: &Expect<'_>) -> Result<WeightsMeta, WeightsError> {
    let empty = HashMap::new();
    let md = metadata.metadata().as_ref().unwrap_or(&empty);
    let mut unknown: Vec<&String> = md.keys().filter(|k| !KNOWN_METADATA.contains(&k.as_str())).collect();
    unknown.sort_unstable();
    if let Some(k) = unknown.first() {
        return Err(WeightsError::UnknownMetadata(k.to_string()));
    }
    let get = |key: &'static str| md.get(key).map(String::as_str).ok_or(WeightsError::MissingMetadata(key));
    let require = |key: &'static str, expected: &str| {
        let found = get(key)?;
        if found == expected {
            Ok(found)
        } else {
            Err(WeightsError::MetadataMismatch { key, expected: expected.to_string(), found: found.to_string() })
        }
    };
    require("format", FORMAT)?;
    let format_version = match get("format_version")? {
        FORMAT_VERSION => 2,
        LEGACY_FORMAT_VERSION => 1,
        other => return Err(WeightsError::UnsupportedVersion { found: other.to_string() }),
    };
    require("pusher", expect.pusher.name())?;
    let segments_str = get("segments")?;
    let segments: Vec<usize> = segments_str
        .split(',')
        .map(|s| s.parse::<usize>().ok().filter(|&n| n > 0 && s == n.to_string()))
        .collect::<Option<_>>()
        .filter(|v: &Vec<usize>| v.len() == N_SEGMENTS)
        .ok_or_else(|| WeightsError::InvalidMetadata {
            key: "segments",
            found: segments_str.to_string(),
            reason: "must be 8 comma-separated positive integers",
        })?;
    if segments != expect.segments {
        return Err(WeightsError::MetadataMismatch {
            key: "segments",
            expected: join(expect.segments),
            found: segments_str.to_string(),
        });
    }
    require("hidden", HIDDEN_STR)?;
    require("mode_order", MODE_ORDER)?;
    let arch = get("architecture")?;
    let architecture = Architecture::parse(arch).ok_or_else(|| WeightsError::InvalidMetadata {
        key: "architecture",
        found: arch.to_string(),
        reason: "must be \"shared\" or \"per_segment\"",
    })?;
    let symmetry = match get("symmetry")? {
        "true" => true,
        "false" => false,
        other => {
            return Err(WeightsError::InvalidMetadata {
                key: "symmetry",
                found: other.to_string(),
                reason: "must be \"true\" or \"false\"",
            })
        }
    };
    let digest = get("dataset_digest")?;
    if digest.is_empty() || !digest.bytes().all(|c| c.is_ascii_hexdigit()) {
        return Err(WeightsError::InvalidMetadata {
            key: "dataset_digest",
            found: digest.to_string(),
            reason: "must be a non-empty hex string",
        });
    }
    let train_report = match md.get("train_report") {
        None => None,
        Some(r) if serde_json::from_str::<serde_json::Value>(r).is_ok() => Some(r.clone()),
        Some(r) => {
            return Err(WeightsError::InvalidMetadata {
                key: "train_report",
                found: r.chars().take(80).collect(),
                reason: "must be a JSON document",
            })
        }
    };
    let labelled_with = match format_version {
        1 => {
            if LABEL_METADATA.iter().any(|k| md.contains_key(*k)) {
                return Err(WeightsError::InvalidMetadata {
                    key: "format_version",
                    found: LEGACY_FORMAT_VERSION.to_string(),
                    reason: "version 1 files hold no label settings (mpc_settings, slider_params, pusher_params); \
                             a file recording them is version 2",
                });
            }
            None
        }
        _ => Some(Box::new(read_label_settings(&get, expect.pusher, &segments)?)),
    };
    Ok(WeightsMeta {
        format_version,
        pusher: expect.pusher,
        architecture,
        segments,
        symmetry,
        dataset_digest: digest.to_string(),
        train_report,
        labelled_with,
    })
}

fn read_label_settings<'a>(
    get: &impl Fn(&'static str) -> Result<&'a str, WeightsError>,
    pusher: PusherKind,
    segments: &[usize],
) -> Result<LabelSettings, WeightsError> {
    let bad = |key: &'static str, reason: String| WeightsError::InvalidLabelSettings { key, reason };
    // Serde would also read a struct from an array of its fields in order; the format (and
    // the Python reader) only defines objects.
    let object = |key: &'static str| -> Result<&'a str, WeightsError> {
        let text = get(key)?;
        match serde_json::from_str::<serde_json::Value>(text) {
            Ok(serde_json::Value::Object(_)) => Ok(text),
            Ok(_) => Err(bad(key, "must be a JSON object".into())),
            Err(e) => Err(bad(key, e.to_string())),
        }
    };
    let mpc = MpcSettings::from_json(object("mpc_settings")?).map_err(|e| bad("mpc_settings", e.to_string()))?;
    let slider: SliderParams =
        serde_json::from_str(object("slider_params")?).map_err(|e| bad("slider_params", e.to_string()))?;
    let pusher_params: PusherParams =
        serde_json::from_str(object("pusher_params")?).map_err(|e| bad("pusher_params", e.to_string()))?;
    if mpc.pusher != pusher {
        return Err(bad(
            "mpc_settings",
            format!("its pusher is {:?}, the file's is {:?}", mpc.pusher.name(), pusher.name()),
        ));
    }
    if mpc.segments[..] != *segments {
        return Err(bad(
            "mpc_settings",
            format!("its segments are {}, the file's {}", join(&mpc.segments), join(segments)),
        ));
    }
    if pusher_params.kind != pusher {
        return Err(bad(
            "pusher_params",
            format!("its kind is {:?}, the file's pusher {:?}", pusher_params.kind.name(), pusher.name()),
        ));
    }
    Slider::new(slider).map_err(|e| bad("slider_params", e.to_string()))?;
    Model::new(slider, pusher_params).map_err(|e| bad("pusher_params", e.to_string()))?;
    Ok(LabelSettings { mpc, slider, pusher: pusher_params })
}

fn join(v: &[usize]) -> String {
    v.iter().map(usize::to_string).collect::<Vec<_>>().join(",")
}

/// The file's tensors, taken one by one so that leftovers can be reported.
struct Tensors<'a> {
    metadata: &'a Metadata,
    data: &'a [u8],
    seen: Vec<String>,
}

impl<'a> Tensors<'a> {
    fn take(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f64>, WeightsError> {
        let info = self.metadata.info(name).ok_or_else(|| WeightsError::MissingTensor(name.to_string()))?;
        self.seen.push(name.to_string());
        if info.dtype != Dtype::F32 {
            return Err(WeightsError::WrongDtype { name: name.to_string(), found: info.dtype.to_string() });
        }
        if info.shape != shape {
            return Err(WeightsError::WrongShape {
                name: name.to_string(),
                expected: shape.to_vec(),
                found: info.shape.clone(),
            });
        }
        // read_metadata checked that the offsets tile the data section and match the shape.
        let (start, end) = info.data_offsets;
        let bytes = self
            .data
            .get(start..end)
            .ok_or_else(|| WeightsError::Corrupt(format!("offsets of {name:?} out of range")))?;
        let values: Vec<f64> =
            bytes.chunks_exact(4).map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect();
        if values.iter().any(|v| !v.is_finite()) {
            return Err(WeightsError::NonFinite(name.to_string()));
        }
        Ok(values)
    }

    /// The network's input width as the normalisation tensor `name` declares it: [`N_FEATURES`]
    /// if it says so, else [`N_INPUT`] (whose shape check then reports any other width).
    fn input_width(&self, name: &str) -> usize {
        match self.metadata.info(name) {
            Some(info) if info.shape == [N_FEATURES] => N_FEATURES,
            _ => N_INPUT,
        }
    }

    fn take_norm(&mut self, name: &str, n: usize) -> Result<[f64; N_FEATURES], WeightsError> {
        let v = self.take(name, &[n])?;
        let mut out = [1.0; N_FEATURES];
        out[..n].copy_from_slice(&v);
        Ok(out)
    }

    fn take_dense(&mut self, prefix: &str, n_in: usize, n_out: usize) -> Result<Dense, WeightsError> {
        let w = self.take(&format!("{prefix}.weight"), &[n_out, n_in])?;
        let b = self.take(&format!("{prefix}.bias"), &[n_out])?;
        Ok(Dense { w, b, n_in })
    }

    fn take_net(&mut self, prefix: &str, n_head: usize, n_input: usize) -> Result<Net, WeightsError> {
        let t0 = self.take_dense(&format!("{prefix}trunk.0"), n_input, HIDDEN[0])?;
        let t1 = self.take_dense(&format!("{prefix}trunk.1"), HIDDEN[0], HIDDEN[1])?;
        let t2 = self.take_dense(&format!("{prefix}trunk.2"), HIDDEN[1], HIDDEN[2])?;
        let head = self.take_dense(&format!("{prefix}head"), HIDDEN[2], n_head)?;
        Ok(Net { trunk: [t0, t1, t2], head })
    }

    fn finish(self) -> Result<(), WeightsError> {
        let extra = self.metadata.offset_keys().into_iter().filter(|n| !self.seen.contains(n)).min();
        match extra {
            Some(name) => Err(WeightsError::UnknownTensor(name)),
            None => Ok(()),
        }
    }
}
