//! The mode network: Torch parity, weight-file validation, allocation-free inference.
//!
//! Fixtures in `tests/fixtures/` are made by `python/trainer/make_fixtures.py`
//! (`PYTHONPATH=python .venv/bin/python -m trainer.make_fixtures` from the repository root).

use proptest::prelude::*;
use pushcore::classifier::Classifier;
use pushcore::mlp::{Architecture, Expect, Mlp, WeightsError, KNOWN_METADATA, LABEL_METADATA, N_LOGITS, N_MODES};
use pushcore::provenance::{check, LabelSettings};
use pushcore::{Error, Mode, Model, MpcSettings, PusherKind, State, Track};
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use std::collections::HashMap;
use std::path::PathBuf;

const SEGMENTS: [usize; 8] = [1, 5, 5, 5, 5, 5, 5, 4];
const POINT: Expect<'static> = Expect { pusher: PusherKind::Point, segments: &SEGMENTS };
const LINE: Expect<'static> = Expect { pusher: PusherKind::Line, segments: &SEGMENTS };

fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixture_path(name)).unwrap()
}

fn f32_tensor(st: &SafeTensors<'_>, name: &str) -> (Vec<usize>, Vec<f64>) {
    let t = st.tensor(name).unwrap();
    assert_eq!(t.dtype(), Dtype::F32);
    let v = t.data().chunks_exact(4).map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap()))).collect();
    (t.shape().to_vec(), v)
}

// ---------------------------------------------------------------------------------------
// Torch parity

fn check_parity(weights: &str, io: &str, expect: &Expect<'_>, arch: Architecture) {
    let mlp = Mlp::load(fixture_path(weights), expect).unwrap();
    assert_eq!(mlp.meta().architecture, arch);
    assert_eq!(mlp.meta().pusher, expect.pusher);
    let bytes = fixture(io);
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (ishape, inputs) = f32_tensor(&st, "inputs");
    let (lshape, logits) = f32_tensor(&st, "logits");
    assert_eq!(ishape, [1000, 4]);
    assert_eq!(lshape, [1000, N_LOGITS]);
    let mut worst = 0.0f64;
    let mut out = [0.0; N_LOGITS];
    for (e, torch) in inputs.chunks_exact(4).zip(logits.chunks_exact(N_LOGITS)) {
        let e: [f64; 4] = e.try_into().unwrap();
        mlp.logits(&e, &mut out);
        for (a, b) in out.iter().zip(torch) {
            worst = worst.max((a - b).abs());
        }
        // The argmax agrees wherever Torch's is not a near-tie.
        let modes = mlp.predict(&e);
        for (k, seg) in torch.chunks_exact(N_MODES).enumerate() {
            let mut sorted = seg.to_vec();
            sorted.sort_by(|a, b| b.total_cmp(a));
            if sorted[0] - sorted[1] > 1e-4 {
                let best = seg.iter().position(|&v| v == sorted[0]).unwrap();
                assert_eq!(modes[k] as usize, best, "segment {k} at e = {e:?}");
            }
        }
    }
    assert!(worst < 1e-5, "{weights}: max |Rust - Torch| = {worst:e}");
}

#[test]
fn point_shared_matches_torch() {
    check_parity("point_shared.safetensors", "point_shared_io.safetensors", &POINT, Architecture::Shared);
}

#[test]
fn line_per_segment_matches_torch() {
    check_parity("line_per_segment.safetensors", "line_per_segment_io.safetensors", &LINE, Architecture::PerSegment);
}

#[test]
fn fixture_metadata_is_read() {
    let mlp = Mlp::from_bytes(&fixture("point_shared.safetensors"), &POINT).unwrap();
    let meta = mlp.meta();
    assert_eq!(meta.segments, SEGMENTS);
    assert!(meta.symmetry);
    assert_eq!(meta.dataset_digest.len(), 64);
    assert!(meta.train_report.as_deref().unwrap().contains("fixture"));
    let line = Mlp::from_bytes(&fixture("line_per_segment.safetensors"), &LINE).unwrap();
    assert!(!line.meta().symmetry);
}

#[test]
fn fixtures_record_the_paper_label_settings() {
    for (name, expect) in [("point_shared.safetensors", POINT), ("line_per_segment.safetensors", LINE)] {
        let mlp = Mlp::from_bytes(&fixture(name), &expect).unwrap();
        assert_eq!(mlp.meta().format_version, 2);
        let rec = mlp.meta().labelled_with.as_deref().unwrap();
        let paper = LabelSettings::of(&Model::paper(expect.pusher), &MpcSettings::paper(expect.pusher));
        assert_eq!(*rec, paper, "{name}");
        // The project's default controller differs only in the observer, which is ignored.
        let c = check(Some(rec), &Model::paper(expect.pusher), &MpcSettings::default_for(expect.pusher));
        assert!(c.is_match() && !c.ignored.is_empty(), "{name}: {c:?}");
    }
}

// ---------------------------------------------------------------------------------------
// Refusals

struct Owned {
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// Re-serialises the valid point fixture after `edit` has changed its tensors or metadata.
fn rebuild(edit: impl FnOnce(&mut Vec<(String, Owned)>, &mut HashMap<String, String>)) -> Vec<u8> {
    let bytes = fixture("point_shared.safetensors");
    let (_, md) = SafeTensors::read_metadata(&bytes).unwrap();
    let mut meta = md.metadata().clone().unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let mut tensors: Vec<(String, Owned)> = st
        .tensors()
        .into_iter()
        .map(|(n, t)| {
            let o = Owned { dtype: t.dtype(), shape: t.shape().to_vec(), data: t.data().to_vec() };
            (n, o)
        })
        .collect();
    edit(&mut tensors, &mut meta);
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .map(|(n, o)| {
            let v = TensorView::new(o.dtype, o.shape.clone(), &o.data).unwrap();
            (n.clone(), v)
        })
        .collect();
    safetensors::serialize(views, Some(meta)).unwrap()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn tensor_mut<'a>(t: &'a mut [(String, Owned)], name: &str) -> &'a mut Owned {
    &mut t.iter_mut().find(|(n, _)| n == name).unwrap().1
}

fn point_err(bytes: &[u8]) -> WeightsError {
    Mlp::from_bytes(bytes, &POINT).unwrap_err()
}

#[test]
fn rebuilding_without_edits_is_valid() {
    Mlp::from_bytes(&rebuild(|_, _| {}), &POINT).unwrap();
}

#[test]
fn refuses_a_truncated_file() {
    let bytes = fixture("point_shared.safetensors");
    let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    for len in [0, 5, 8, 9, header_end / 2, header_end, bytes.len() / 2, bytes.len() - 1] {
        let e = point_err(&bytes[..len]);
        assert!(matches!(e, WeightsError::Truncated { found, .. } if found == len), "length {len}: {e:?}");
    }
}

#[test]
fn refuses_flipped_header_bytes() {
    let bytes = fixture("point_shared.safetensors");
    // The opening brace of the JSON header, then a byte inside it.
    for pos in [8, 20] {
        let mut bad = bytes.clone();
        bad[pos] ^= 0xff;
        let e = point_err(&bad);
        assert!(matches!(e, WeightsError::Corrupt(_)), "byte {pos}: {e:?}");
    }
}

#[test]
fn refuses_trailing_bytes() {
    let mut bytes = fixture("point_shared.safetensors");
    bytes.extend_from_slice(&[0; 4]);
    assert!(matches!(point_err(&bytes), WeightsError::Corrupt(_)));
}

#[test]
fn refuses_offsets_that_overflow() {
    // Offsets summing to near u64::MAX (8 * (2^61 - 1) = 2^64 - 8) make safetensors 0.8.0
    // overflow `end + 8 + n` (with overflow checks on, `read_metadata` panics on these bytes).
    let mut entries = Vec::new();
    let size = (1u64 << 61) - 1;
    for i in 0..8u64 {
        entries.push(format!(
            "\"t{i}\":{{\"dtype\":\"U8\",\"shape\":[{size}],\"data_offsets\":[{},{}]}}",
            i * size,
            (i + 1) * size
        ));
    }
    let header = format!("{{{}}}", entries.join(","));
    let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(header.as_bytes());
    assert!(matches!(point_err(&bytes), WeightsError::Truncated { .. }));
}

#[test]
fn refuses_a_wrong_shape() {
    let bad = rebuild(|t, _| {
        let o = tensor_mut(t, "trunk.1.bias");
        o.shape = vec![49];
        o.data.truncate(49 * 4);
    });
    assert_eq!(
        point_err(&bad),
        WeightsError::WrongShape { name: "trunk.1.bias".into(), expected: vec![50], found: vec![49] }
    );
    // Same number of elements, transposed.
    let bad = rebuild(|t, _| tensor_mut(t, "trunk.0.weight").shape = vec![4, 32]);
    assert!(matches!(point_err(&bad), WeightsError::WrongShape { .. }));
}

#[test]
fn refuses_a_wrong_dtype() {
    let bad = rebuild(|t, _| {
        let o = tensor_mut(t, "head.bias");
        let v: Vec<u8> = o
            .data
            .chunks_exact(4)
            .flat_map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap())).to_le_bytes())
            .collect();
        o.dtype = Dtype::F64;
        o.data = v;
    });
    assert_eq!(point_err(&bad), WeightsError::WrongDtype { name: "head.bias".into(), found: "F64".into() });
}

#[test]
fn refuses_the_wrong_pusher() {
    let bytes = fixture("point_shared.safetensors");
    assert_eq!(
        Mlp::from_bytes(&bytes, &LINE).unwrap_err(),
        WeightsError::MetadataMismatch { key: "pusher", expected: "line".into(), found: "point".into() }
    );
}

#[test]
fn refuses_other_segments() {
    let bytes = fixture("point_shared.safetensors");
    let segs = [2, 5, 5, 5, 5, 5, 5, 3];
    let e = Mlp::from_bytes(&bytes, &Expect { pusher: PusherKind::Point, segments: &segs }).unwrap_err();
    assert!(matches!(e, WeightsError::MetadataMismatch { key: "segments", .. }));
    let bad = rebuild(|_, m| {
        m.insert("segments".into(), "1,5,5".into());
    });
    assert!(matches!(point_err(&bad), WeightsError::InvalidMetadata { key: "segments", .. }));
}

#[test]
fn refuses_nan_and_infinite_weights() {
    for v in [f32::NAN, f32::INFINITY] {
        let bad = rebuild(|t, _| {
            let o = tensor_mut(t, "trunk.2.weight");
            o.data[40..44].copy_from_slice(&v.to_le_bytes());
        });
        assert_eq!(point_err(&bad), WeightsError::NonFinite("trunk.2.weight".into()));
    }
}

#[test]
fn refuses_a_bad_normalisation() {
    let bad = rebuild(|t, _| tensor_mut(t, "norm.std").data = f32_bytes(&[0.03, 0.0, 0.4, 0.02]));
    assert_eq!(point_err(&bad), WeightsError::BadNormalisation { index: 1, value: 0.0 });
}

#[test]
fn refuses_missing_metadata() {
    for key in ["format", "format_version", "pusher", "dataset_digest", "symmetry"] {
        let bad = rebuild(|_, m| {
            m.remove(key);
        });
        assert_eq!(point_err(&bad), WeightsError::MissingMetadata(key));
    }
}

#[test]
fn refuses_an_unsupported_version() {
    for v in ["3", "0", "2.0", ""] {
        let bad = rebuild(|_, m| {
            m.insert("format_version".into(), v.into());
        });
        assert_eq!(point_err(&bad), WeightsError::UnsupportedVersion { found: v.into() });
    }
}

fn strip_to_version_1(m: &mut HashMap<String, String>) {
    for k in LABEL_METADATA {
        m.remove(k);
    }
    m.insert("format_version".into(), "1".into());
}

#[test]
fn reads_a_version_1_file_without_label_settings() {
    let old = rebuild(|_, m| strip_to_version_1(m));
    let mlp = Mlp::from_bytes(&old, &POINT).unwrap();
    assert_eq!(mlp.meta().format_version, 1);
    assert!(mlp.meta().labelled_with.is_none());
    let c = check(None, &Model::paper(PusherKind::Point), &MpcSettings::paper(PusherKind::Point));
    assert!(c.unrecorded && c.accept(false).is_err());
    // Version 1 with any label key is not a file either version defines.
    for key in LABEL_METADATA {
        let bad = rebuild(|_, m| {
            let v = m[key].clone();
            strip_to_version_1(m);
            m.insert(key.into(), v);
        });
        assert!(
            matches!(point_err(&bad), WeightsError::InvalidMetadata { key: "format_version", .. }),
            "{key}: {:?}",
            point_err(&bad)
        );
    }
}

#[test]
fn version_2_needs_every_label_key() {
    for key in LABEL_METADATA {
        let bad = rebuild(|_, m| {
            m.remove(key);
        });
        assert_eq!(point_err(&bad), WeightsError::MissingMetadata(key));
    }
}

#[test]
fn refuses_invalid_label_settings() {
    let cases: [(&str, &str, &str); 11] = [
        ("mpc_settings", "{not json", "mpc_settings"),
        ("mpc_settings", "[1, 2]", "mpc_settings"),
        // Serde reads a struct from an array of its fields too; the format does not.
        ("slider_params", "[0.09]", "slider_params"),
        ("mpc_settings", r#"{"q": [1, 1, 1]}"#, "mpc_settings"),
        ("mpc_settings", r#"{"max_itr": 3}"#, "mpc_settings"),
        ("mpc_settings", r#"{"pusher": "line"}"#, "mpc_settings"),
        ("mpc_settings", r#"{"horizon": 36, "segments": [2, 5, 5, 5, 5, 5, 5, 4]}"#, "mpc_settings"),
        ("slider_params", r#"{"a": -1}"#, "slider_params"),
        ("slider_params", r#"{"colour": "red"}"#, "slider_params"),
        ("pusher_params", r#"{"kind": "line"}"#, "pusher_params"),
        ("pusher_params", r#"{"mu_p": 2.0}"#, "pusher_params"),
    ];
    for (key, value, named) in cases {
        let bad = rebuild(|_, m| {
            m.insert(key.into(), value.into());
        });
        let e = point_err(&bad);
        assert!(
            matches!(&e, WeightsError::InvalidLabelSettings { key: k, .. } if *k == named),
            "{key} = {value}: {e:?}"
        );
        assert!(e.to_string().contains(named), "{e}");
    }
    // A partial document fills in from the type's defaults, as every settings document does.
    let partial = rebuild(|_, m| {
        m.insert("mpc_settings".into(), "{}".into());
        m.insert("slider_params".into(), "{}".into());
        m.insert("pusher_params".into(), "{}".into());
    });
    let mlp = Mlp::from_bytes(&partial, &POINT).unwrap();
    assert_eq!(mlp.meta().labelled_with.as_ref().unwrap().mpc, MpcSettings::paper(PusherKind::Point));
}

#[test]
fn the_format_documents_every_known_key() {
    let docs = include_str!("../src/mlp.rs");
    for key in KNOWN_METADATA {
        assert!(docs.contains(&format!("//! | `{key}`")), "{key} is not in the module docs' table");
    }
}

#[test]
fn refuses_bad_metadata_values() {
    let cases: [(&str, &str); 6] = [
        ("format", "other"),
        ("hidden", "64,64,64"),
        ("mode_order", "stick,slide_right,slide_left"),
        ("architecture", "deep"),
        ("symmetry", "yes"),
        ("dataset_digest", "not hex"),
    ];
    for (key, value) in cases {
        let bad = rebuild(|_, m| {
            m.insert(key.into(), value.into());
        });
        let e = point_err(&bad);
        let ok = match &e {
            WeightsError::MetadataMismatch { key: k, .. } | WeightsError::InvalidMetadata { key: k, .. } => *k == key,
            _ => false,
        };
        assert!(ok, "{key} = {value}: {e:?}");
    }
    let bad = rebuild(|_, m| {
        m.insert("train_report".into(), "{not json".into());
    });
    assert!(matches!(point_err(&bad), WeightsError::InvalidMetadata { key: "train_report", .. }));
    let bad = rebuild(|_, m| {
        m.insert("author".into(), "me".into());
    });
    assert_eq!(point_err(&bad), WeightsError::UnknownMetadata("author".into()));
}

#[test]
fn refuses_missing_and_unknown_tensors() {
    let bad = rebuild(|t, _| t.retain(|(n, _)| n != "head.weight"));
    assert_eq!(point_err(&bad), WeightsError::MissingTensor("head.weight".into()));
    let bad =
        rebuild(|t, _| t.push(("extra".into(), Owned { dtype: Dtype::F32, shape: vec![1], data: f32_bytes(&[1.0]) })));
    assert_eq!(point_err(&bad), WeightsError::UnknownTensor("extra".into()));
    // A shared file declared per-segment lacks the per-segment tensors.
    let bad = rebuild(|_, m| {
        m.insert("architecture".into(), "per_segment".into());
    });
    assert!(matches!(point_err(&bad), WeightsError::MissingTensor(_)));
}

#[test]
fn load_reports_io_and_weights_errors_through_the_crate_error() {
    let e = Mlp::load(fixture_path("no_such_file.safetensors"), &POINT).unwrap_err();
    assert!(matches!(e, Error::Io(_)), "{e:?}");
    let e = Mlp::load(fixture_path("point_shared.safetensors"), &LINE).unwrap_err();
    assert!(matches!(e, Error::Weights(WeightsError::MetadataMismatch { key: "pusher", .. })));
    assert!(e.to_string().contains("pusher"));
}

#[test]
fn ties_go_to_the_lowest_mode() {
    let mut logits = [0.0; N_LOGITS];
    logits[3 * 2 + 1] = 1.0;
    logits[3 * 2 + 2] = 1.0;
    logits[3 * 5 + 2] = 0.5;
    let s = pushcore::mlp::argmax_schedule(&logits);
    assert_eq!(s[0], Mode::Stick);
    assert_eq!(s[2], Mode::SlideLeft);
    assert_eq!(s[5], Mode::SlideRight);
}

// ---------------------------------------------------------------------------------------
// Any byte string: an error or a valid model, never a panic

fn check_valid(mlp: &Mlp) {
    let mut out = [0.0; N_LOGITS];
    mlp.logits(&[0.01, -0.02, 0.1, 0.005], &mut out);
    assert!(out.iter().all(|v| v.is_finite()));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        if let Ok(m) = Mlp::from_bytes(&bytes, &POINT) {
            check_valid(&m);
        }
    }

    #[test]
    fn random_headers_never_panic(
        n in 0u64..400,
        body in prop::collection::vec(any::<u8>(), 0..512),
    ) {
        // A plausible length prefix, so that the JSON parser and offsets checks are reached.
        let mut bytes = n.to_le_bytes().to_vec();
        bytes.extend_from_slice(&body);
        if let Ok(m) = Mlp::from_bytes(&bytes, &POINT) {
            check_valid(&m);
        }
    }

    #[test]
    fn mutated_files_never_panic(
        edits in prop::collection::vec((any::<bool>(), any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in prop::option::weighted(0.2, any::<prop::sample::Index>()),
    ) {
        let mut bytes = fixture("point_shared.safetensors");
        let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        for (in_header, pos, value) in edits {
            // Half of the edits land in the prefix + header, where the parsing is.
            let i = if in_header { pos.index(header_end) } else { pos.index(bytes.len()) };
            bytes[i] = value;
        }
        if let Some(c) = cut {
            let len = c.index(bytes.len());
            bytes.truncate(len);
        }
        if let Ok(m) = Mlp::from_bytes(&bytes, &POINT) {
            check_valid(&m);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Zero heap allocation in inference

#[global_allocator]
static GLOBAL: pushcore::counting::Counting = pushcore::counting::Counting;

fn count_allocs(f: impl FnOnce()) -> usize {
    pushcore::counting::counted(f).1 as usize
}

#[test]
fn inference_does_not_allocate() {
    // The counter works.
    assert!(count_allocs(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);

    let point = Mlp::from_bytes(&fixture("point_shared.safetensors"), &POINT).unwrap();
    let line = Mlp::from_bytes(&fixture("line_per_segment.safetensors"), &LINE).unwrap();
    let classifier = Classifier::new(point.clone());
    let model = Model::paper(PusherKind::Point);
    let track = Track::paper();
    let mut acc = 0usize;
    let n = count_allocs(|| {
        for i in 0..10_000 {
            let s = 1e-4 * i as f64;
            let e = [s.sin() * 0.03, s.cos() * 0.03, 0.4 * (3.0 * s).sin(), 0.01];
            acc += point.predict(std::hint::black_box(&e))[3] as usize;
            acc += line.predict(std::hint::black_box(&e))[5] as usize;
            let x = State::new(0.01, -0.01, 0.1 * s, 0.0);
            let t = 4e-3 * i as f64;
            acc += classifier.predict(&model, &track, t, std::hint::black_box(&x))[0] as usize;
        }
    });
    std::hint::black_box(acc);
    assert_eq!(n, 0, "{n} heap allocations in 10 000 predictions");
}

#[test]
fn classifier_mirrors_on_the_counter_clockwise_lobe() {
    // With symmetry, a state on the ccw lobe gets the mirrored prediction of its mirrored
    // features.
    let mlp = Mlp::from_bytes(&fixture("point_shared.safetensors"), &POINT).unwrap();
    assert!(mlp.meta().symmetry);
    let classifier = Classifier::new(mlp.clone());
    let model = Model::paper(PusherKind::Point);
    let track = Track::paper();
    let period = track.period().unwrap();
    for (i, t) in [0.1, 0.3, 0.6, 0.9].iter().map(|f| f * period).enumerate() {
        let (xs, _) = pushcore::nominal(&model, &track, t);
        let x = xs + State::new(0.01, -0.02 * i as f64, 0.3, 0.01);
        let e = pushcore::classifier::features(&model, &track, t, &x);
        let expected = if pushcore::classifier::mirrors_at(&track, t) {
            pushcore::classifier::mirror_schedule(&mlp.predict(&pushcore::classifier::mirror_features(&e)))
        } else {
            mlp.predict(&e)
        };
        assert_eq!(classifier.predict(&model, &track, t, &x), expected);
    }
}
