"""Dataset generation: determinism across executors, resumability (model §7)."""

import json
import os

import numpy as np
import pytest

from trainer import dataset as ds

CFG = ds.DatasetConfig(pusher="point", n_train=24, n_val=8, shard_size=8, seed=11)


def _labels(out):
    return np.concatenate([ds.load(out, "train")["label"], ds.load(out, "val")["label"]])


def test_sampling_is_deterministic_and_on_the_face():
    t1, x1 = ds.sample_states(CFG, "train", 0)
    t2, x2 = ds.sample_states(CFG, "train", 0)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(x1, x2)
    assert np.all(np.abs(x1[:, 3]) <= 0.045)
    t3, _ = ds.sample_states(CFG, "train", 1)
    assert not np.array_equal(t1, t3)


def test_pool_and_ray_give_identical_labels(tmp_path):
    a = ds.generate(CFG, tmp_path / "pool", executor="pool", workers=2, progress=False)
    b = ds.generate(CFG, tmp_path / "ray", executor="ray", workers=2, progress=False)
    assert a["complete"] and b["complete"]
    assert a["digest"] == b["digest"]
    np.testing.assert_array_equal(_labels(tmp_path / "pool"), _labels(tmp_path / "ray"))
    lab = ds.load(tmp_path / "pool", "train")
    assert len(lab["label"]) == 24
    assert set("".join(lab["label"])) <= set("012")
    assert np.all(np.isfinite(lab["objective"]))


def test_killed_run_resumes_to_the_same_dataset(tmp_path):
    ref = ds.generate(CFG, tmp_path / "ref", executor="pool", workers=1, progress=False)

    class Killed(Exception):
        pass

    seen = []

    def kill_after_two(res):
        seen.append(res.index)
        if len(seen) == 2:
            raise Killed

    with pytest.raises(Killed):
        ds.generate(CFG, tmp_path / "run", executor="pool", workers=1, progress=False, on_shard=kill_after_two)
    m = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert not m["complete"] and len(m["shards"]) == 2
    # A half-written shard left by a kill is a temporary file, never a shard.
    (tmp_path / "run" / "train-00002.parquet.tmp123").write_bytes(b"garbage")
    # A corrupt shard is redone.
    (tmp_path / "run" / "train-00001.parquet").write_bytes(b"not parquet")
    redone = []
    done = ds.generate(CFG, tmp_path / "run", executor="pool", workers=1, progress=False, on_shard=redone.append)
    assert done["complete"] and done["digest"] == ref["digest"]
    # Only the corrupt shard and the two never written are labelled again.
    assert sorted((r.split, r.index) for r in redone) == [("train", 1), ("train", 2), ("val", 0)]
    assert not any(p.endswith(".parquet") and "tmp" in p for p in os.listdir(tmp_path / "run") if p.endswith(".parquet"))


def test_other_settings_in_the_same_directory_are_refused(tmp_path):
    ds.generate(CFG, tmp_path, executor="pool", workers=1, progress=False)
    with pytest.raises(ValueError, match="other settings"):
        ds.generate(ds.DatasetConfig(pusher="point", n_train=24, n_val=8, shard_size=8, seed=12), tmp_path,
                    workers=1, progress=False)  # fmt: skip


def test_the_hint_changes_the_work_never_a_label(tmp_path):
    """The shipped model's prediction as each search's first incumbent (``--hint auto``, the
    default) gives the labels and objectives of ``--hint none``; the manifest records it, and
    a resume with another hint is refused."""
    hint = ds.resolve_hint(CFG, "auto")
    assert hint is not None and hint.endswith("point.safetensors")
    assert ds.resolve_hint(CFG, "none") is None and ds.resolve_hint(CFG, None) is None
    with_hint = ds.generate(CFG, tmp_path / "hint", workers=1, progress=False)
    without = ds.generate(CFG, tmp_path / "none", workers=1, progress=False, hint="none")
    assert with_hint["hint"]["file"] == "point.safetensors" and len(with_hint["hint"]["sha256"]) == 64
    assert without["hint"] is None
    for split in ("train", "val"):
        a, b = ds.load(tmp_path / "hint", split), ds.load(tmp_path / "none", split)
        np.testing.assert_array_equal(a["label"], b["label"])
        np.testing.assert_allclose(a["objective"], b["objective"], rtol=1e-9, atol=1e-12)
        assert list(a["status"]) == list(b["status"])
    with pytest.raises(ValueError, match="hint"):
        ds.generate(CFG, tmp_path / "hint", workers=1, progress=False, hint="none")


def test_a_hint_that_does_not_load_is_an_error(tmp_path):
    import pushpy

    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a model")
    with pytest.raises(pushpy.WeightsError):
        ds.resolve_hint(CFG, bad)
    line = ds.DatasetConfig(pusher="line", n_train=8, n_val=0, shard_size=8)
    # The point pusher's model is no hint for the line pusher's searches.
    with pytest.raises(pushpy.WeightsError):
        ds.resolve_hint(line, ds.resolve_hint(CFG, "auto"))
    # Each slider takes its own shipped model; one that does not load is no hint.
    disk = ds.DatasetConfig(pusher="point", slider="disk", n_train=8, n_val=0, shard_size=8)
    assert ds.resolve_hint(disk, "auto").endswith("point-disk.safetensors")


def test_an_asymmetric_face_samples_errors_at_every_scale_and_the_others_as_before():
    # The square, the disk and the tee's face 0 draw no scale factor: their samples (and the
    # manifests' config) are those of the datasets made before it.
    for cfg in (CFG, ds.DatasetConfig(slider="tee", n_train=8, n_val=0, shard_size=8)):
        assert cfg.error_scale == ds.NO_ERROR_SCALE and "error_scale" not in ds._config_json(cfg)
    import pushpy

    # The draws of the sampler as it was before the factor, written out.
    track, pusher = pushpy.Track.eight(), CFG.make_pusher()
    rng = np.random.default_rng([CFG.seed, 0, 1])
    ts = rng.uniform(0.0, float(track.period), CFG.shard_count("train", 1))
    e = rng.normal(0.0, ds.ERROR_STD, (len(ts), 4))
    p_star = track.nominal(ts, pusher)[0][:, 3]
    while (bad := np.abs(p_star + e[:, 3]) > pusher.p_max).any():
        e[bad] = rng.normal(0.0, ds.ERROR_STD, (int(bad.sum()), 4))
    got_t, got_x = ds.sample_states(CFG, "train", 1)
    assert np.array_equal(got_t, ts) and np.array_equal(got_x[:, 3], p_star + e[:, 3])
    scaled = ds.DatasetConfig(slider="tee", slider_params={"face": 3}, n_train=400, n_val=0, shard_size=400)
    assert scaled.error_scale == ds.ASYMMETRIC_ERROR_SCALE
    assert ds._config_json(scaled)["error_scale"] == list(ds.ASYMMETRIC_ERROR_SCALE)
    ts, xs = ds.sample_states(scaled, "train", 0)
    pusher = scaled.make_pusher()
    e = xs - pushpy.Track.eight().nominal(ts, pusher)[0]
    angle = np.abs(np.angle(np.exp(1j * e[:, 2])))
    # Errors from a tenth of a degree to tens of degrees, every contact inside the face.
    assert (angle < 2e-3).mean() > 0.05 and (angle > 0.2).mean() > 0.05
    assert (np.abs(xs[:, 3]) <= pusher.p_max).all()
    with pytest.raises(ValueError, match="error_scale"):
        ds.DatasetConfig(error_scale=(0.0, 1.0))
