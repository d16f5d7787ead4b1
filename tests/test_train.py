"""Training on a small dataset: beats the majority baseline; Rust predicts what Torch does."""

import numpy as np
import pytest

import pushpy
from trainer import dataset as ds
from trainer.train import TrainConfig, mirror_labels, train

# One worker computes the module's fixture once (`make test` runs `--dist loadgroup`).
pytestmark = pytest.mark.xdist_group("train")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    cfg = ds.DatasetConfig(pusher="point", n_train=900, n_val=300, shard_size=300, seed=5)
    ds.generate(cfg, root / "data", executor="pool", workers=2, progress=False)
    report = train(root / "data", root / "model", TrainConfig(epochs=150, patience=25, regret_samples=60, seed=1))
    return root, report


def test_beats_majority_baseline(trained):
    _, report = trained
    acc = np.array(report["segment_accuracy"])
    base = np.array(report["majority_baseline_accuracy"])
    assert np.all(acc >= base - 0.02), (acc, base)
    assert acc[0] > base[0] + 0.05, (acc, base)
    assert acc.mean() > base.mean() + 0.03
    assert np.isfinite(report["regret"]["median"])


def test_rust_predicts_what_torch_predicts(trained):
    import torch

    from trainer.model import ModeNet

    root, _ = trained
    path = root / "model" / "point.safetensors"
    learned = pushpy.LearnedMpc(str(path), "point", pushpy.Track.eight())
    from trainer.export import load_numpy, numpy_logits

    params, meta = load_numpy(path, expect_pusher="point")
    val = ds.load(root / "data", "val")
    ts = val["t"][:100]
    xs_star, _ = pushpy.Track.eight().nominal(ts, "point")
    xs = xs_star + np.stack([val[k][:100] for k in ("ex_world", "ey_world", "etheta", "ep")], axis=1)
    feats = np.stack([val[f"f{k}"][:100] for k in range(4)], axis=1)
    pred_np = numpy_logits(params, meta, feats).reshape(-1, 8, 3).argmax(-1)
    for i in range(100):
        sched = pred_np[i]
        if val["mirrored"][i]:
            sched = mirror_labels(sched)
        assert learned.predict(float(ts[i]), xs[i]) == "".join(str(int(m)) for m in sched)
    assert isinstance(ModeNet, type) and torch is not None
    r = learned.step(float(ts[0]), xs[0])
    assert r.status in ("solved", "almost_solved") or r.fallback != "none"


def test_loader_refuses_a_model_for_the_other_pusher(trained):
    root, _ = trained
    with pytest.raises(pushpy.WeightsError, match="pusher"):
        pushpy.LearnedMpc(str(root / "model" / "point.safetensors"), "line")
    with pytest.raises(pushpy.PushError):
        pushpy.LearnedMpc(str(root / "missing.safetensors"), "point")


def test_modemap_figure(trained, tmp_path):
    from pushpy import modemap

    root, _ = trained
    res = modemap.modemap("point", root / "model" / "point.safetensors", tmp_path, n=7)
    assert (tmp_path / "modemap_point.png").stat().st_size > 1000
    assert 0.0 <= res["agreement"] <= 1.0
