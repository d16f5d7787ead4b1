"""Weights export (trainer.export) against the Torch module (trainer.model)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from trainer.export import (
    BadNormalisation,
    Corrupt,
    MetadataMismatch,
    NonFinite,
    Truncated,
    WeightsError,
    export,
    load_bytes,
    load_numpy,
    numpy_logits,
)
from trainer.model import ModeNet
from trainer.settings import preset

SIGMA = np.array([0.03, 0.03, 0.4, 0.025])
PAPER = {k: preset(k, "paper") for k in ("point", "line")}


def make_net(architecture: str, seed: int = 0) -> ModeNet:
    torch.manual_seed(seed)
    net = ModeNet(architecture)
    net.set_normalisation([0.001, -0.002, 0.01, 0.0], SIGMA * 1.1)
    return net


def write(tmp_path: Path, net: ModeNet, pusher: str = "point") -> Path:
    path = tmp_path / f"{net.architecture}.safetensors"
    export(net, path, pusher=pusher, symmetry=True, dataset_digest="ab12", labelled_with=PAPER[pusher],
           report={"acc": 0.9})  # fmt: skip
    return path


def inputs(n: int = 500) -> np.ndarray:
    return (np.random.default_rng(1).standard_normal((n, 4)) * SIGMA * 2).astype(np.float32)


@pytest.mark.parametrize("architecture", ["shared", "per_segment"])
def test_round_trip_is_exact(tmp_path: Path, architecture: str) -> None:
    net = make_net(architecture)
    params, meta = load_numpy(write(tmp_path, net), expect_pusher="point")
    expected = net.file_tensors()
    assert set(params) == set(expected)
    for name, t in expected.items():
        np.testing.assert_array_equal(params[name], t.detach().numpy(), err_msg=name)
        assert params[name].dtype == np.float32
    assert meta.architecture == architecture
    assert meta.pusher == "point"
    assert meta.symmetry is True
    assert meta.segments == (1, 5, 5, 5, 5, 5, 5, 4)
    assert meta.dataset_digest == "ab12"
    assert meta.train_report == {"acc": 0.9}
    assert meta.format_version == 2
    assert meta.labelled_with == PAPER["point"]


@pytest.mark.parametrize("architecture", ["shared", "per_segment"])
def test_numpy_logits_match_torch(tmp_path: Path, architecture: str) -> None:
    net = make_net(architecture, seed=3)
    params, meta = load_numpy(write(tmp_path, net))
    e = inputs()
    ours = numpy_logits(params, meta, e)
    assert ours.shape == (len(e), 24)
    with torch.no_grad():
        # Same f32 parameters evaluated in float64: only rounding differences remain.
        exact = net.double()(torch.from_numpy(e.astype(np.float64))).reshape(len(e), 24)
        np.testing.assert_allclose(ours, exact.numpy(), rtol=0, atol=1e-6)
        single = net.float()(torch.from_numpy(e)).reshape(len(e), 24)
        np.testing.assert_allclose(ours, single.numpy(), rtol=0, atol=1e-5)


def test_forward_shape_and_segment_major_layout() -> None:
    net = make_net("shared")
    e = torch.from_numpy(inputs(7))
    out = net(e)
    assert out.shape == (7, 8, 3)
    flat = net.nets[0]((e - net.norm_mean) / net.norm_std)
    torch.testing.assert_close(out.reshape(7, 24), flat)


def test_rejects_a_truncated_file(tmp_path: Path) -> None:
    data = write(tmp_path, make_net("shared")).read_bytes()
    n = 8 + int.from_bytes(data[:8], "little")
    for cut in (0, 5, n // 2, n + 10, len(data) - 1):
        with pytest.raises(Truncated):
            load_bytes(data[:cut])


def test_rejects_the_wrong_pusher(tmp_path: Path) -> None:
    path = write(tmp_path, make_net("shared"), pusher="point")
    with pytest.raises(MetadataMismatch, match="pusher"):
        load_numpy(path, expect_pusher="line")


def test_rejects_a_corrupt_header(tmp_path: Path) -> None:
    data = bytearray(write(tmp_path, make_net("shared")).read_bytes())
    data[8] ^= 0xFF
    with pytest.raises(Corrupt):
        load_bytes(bytes(data))


def test_export_refuses_invalid_nets_and_leaves_the_file(tmp_path: Path) -> None:
    net = make_net("shared")
    path = write(tmp_path, net)
    before = path.read_bytes()
    with torch.no_grad():
        net.nets[0].head.bias[0] = float("nan")
    with pytest.raises(NonFinite):
        write(tmp_path, net)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    with pytest.raises(ValueError):
        net.set_normalisation([0, 0, 0, 0], [1, 0, 1, 1])
    with torch.no_grad():
        net.norm_std[1] = -1.0
        net.nets[0].head.bias[0] = 0.0
    with pytest.raises(BadNormalisation):
        write(tmp_path, net)
    assert issubclass(WeightsError, ValueError)


def test_reads_the_rust_fixtures() -> None:
    fixtures = Path(__file__).resolve().parents[1] / "crates/pushcore/tests/fixtures"
    _, meta = load_numpy(fixtures / "point_shared.safetensors", expect_pusher="point")
    assert meta.architecture == "shared"
    _, meta = load_numpy(fixtures / "line_per_segment.safetensors", expect_pusher="line")
    assert meta.architecture == "per_segment"


def test_reading_does_not_need_torch() -> None:
    import subprocess
    import sys

    code = "import sys, trainer.export; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_files_are_standard_safetensors_and_reproducible(tmp_path: Path) -> None:
    from safetensors.numpy import load_file

    net = make_net("per_segment")
    path = write(tmp_path, net)
    theirs = load_file(path)
    ours, _ = load_numpy(path)
    assert set(theirs) == set(ours)
    for name in ours:
        np.testing.assert_array_equal(theirs[name], ours[name])
    again = tmp_path / "again.safetensors"
    export(net, again, pusher="point", symmetry=True, dataset_digest="ab12", labelled_with=PAPER["point"],
           report={"acc": 0.9})  # fmt: skip
    assert again.read_bytes() == path.read_bytes()


FIXTURE = (Path(__file__).resolve().parents[1] / "crates/pushcore/tests/fixtures/point_shared.safetensors").read_bytes()


@settings(max_examples=200, deadline=None)
@given(
    edits=st.lists(st.tuples(st.integers(0, len(FIXTURE) - 1), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.none() | st.integers(0, len(FIXTURE)),
)
def test_mutated_files_raise_weights_errors_only(edits: list[tuple[int, int]], cut: int | None) -> None:
    data = bytearray(FIXTURE)
    header_end = 8 + int.from_bytes(FIXTURE[:8], "little")
    for pos, value in edits:
        data[pos % header_end if pos % 2 else pos] = value
    try:
        load_bytes(bytes(data[:cut]))
    except WeightsError:
        pass


def test_a_network_that_reads_the_turn_direction(tmp_path: Path) -> None:
    """Five inputs (the error and the turn direction, for a slider that is not its own mirror
    image): written, read by numpy and by the Rust classifier, which gives it the track's turn."""
    import pushpy

    torch.manual_seed(5)
    net = ModeNet("shared", n_input=5)
    net.set_normalisation([0.0, 0.0, 0.0, 0.0, 0.0], [*(SIGMA * 1.1), 1.0])
    path = tmp_path / "turn.safetensors"
    export(net, path, pusher="point", symmetry=False, dataset_digest="ab12", labelled_with=PAPER["point"])
    params, meta = load_numpy(path, expect_pusher="point")
    assert params["norm.mean"].shape == (5,) and params["trunk.0.weight"].shape == (32, 5)
    track = pushpy.Track.eight()
    pusher = pushpy.PointPusher()
    learned = pushpy.LearnedMpc(path, pusher, track, allow_model_mismatch=True, paper=True)
    hybrid = pushpy.HybridMpc(pusher=pusher, track=track, paper=True)
    period = float(track.period)
    ts = np.array([0.1, 0.3, 0.6, 0.8]) * period  # two times on each lobe
    xs = np.asarray(track.nominal(ts, pusher)[0]) + inputs(4).astype(np.float64)
    feats, _ = hybrid.features(ts, xs, symmetry=False)
    turn = np.sign(np.asarray(track.twist(ts))[:, 2])
    assert list(turn) == [1.0, 1.0, -1.0, -1.0]
    logits = numpy_logits(params, meta, np.column_stack([feats, turn]))
    for k in range(len(ts)):
        want = "".join(str(int(m)) for m in logits[k].reshape(8, 3).argmax(axis=1))
        assert learned.predict(float(ts[k]), xs[k]) == want
    # The same inputs with the other turn give other logits: the input is read.
    other = numpy_logits(params, meta, np.column_stack([feats, -turn]))
    assert not np.allclose(logits, other)
