"""The runner's clock from Python: the sensing model of model §13 (camera rate, noise, latency, loss)
and the compute charge, through LapsConfig and the CLI, on both plants."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pushpy
from pushpy import cli, laps


def _cfg(tmp_path: Path, **kw) -> laps.LapsConfig:
    base = dict(pusher="point", controller="fom", duration=2.0, rate=250.0, out=str(tmp_path / "out"), progress=False)
    base.update(kw)
    return laps.LapsConfig(**base)


def test_the_default_is_ideal_sensing_and_no_charge(tmp_path):
    r = laps.resolve(_cfg(tmp_path))
    assert r.sensing == {"case": "ideal", "seed": 0}
    assert r.compute_charge is None
    trace, m, _ = laps.run(r, write=False)
    assert np.array_equal(trace["frame_time"], trace["t"])
    assert m["deadline_misses"] == 0 and m["frame_age_mean_ms"] == 0.0


def test_realistic_frames_are_late_and_some_lost(tmp_path):
    trace, m, _ = laps.run(_cfg(tmp_path, sensing="realistic", duration=4.0), write=False)
    age = trace["t"] - trace["frame_time"]
    age = age[np.isfinite(age)]
    assert age.min() >= 0.010 - 1e-9, "no frame reaches the controller before the camera's latency"
    # 120 Hz frames 10 ms late: on average ~14 ms old at a 250 Hz controller (plus losses).
    assert 12.0 < m["frame_age_mean_ms"] < 20.0
    # The measured state is noisy: the slider's measured position is off the true one by
    # about 0.5 mm per axis.
    err = (trace["x_meas"][:, :2] - trace["x"][:, :2])[np.isfinite(trace["x_meas"][:, 0])]
    assert 0.3e-3 < float(np.std(err)) < 1.5e-3


def test_overrides_of_a_case_and_bad_sensing(tmp_path):
    r = laps.resolve(_cfg(tmp_path, sensing={"case": "realistic", "camera_rate": 60.0, "seed": 3}))
    assert r.sensing == {"case": "realistic", "camera_rate": 60.0, "seed": 3}
    with pytest.raises(ValueError, match="unknown sensing keys"):
        laps.resolve(_cfg(tmp_path, sensing={"camera_rat": 60.0}))
    with pytest.raises(ValueError, match="sensing case"):
        laps.resolve(_cfg(tmp_path, sensing="foggy"))
    with pytest.raises(pushpy.SettingsError, match="drop_rate"):
        laps.resolve(_cfg(tmp_path, sensing={"drop_rate": 1.5}))
    with pytest.raises(ValueError, match="compute_charge"):
        laps.resolve(_cfg(tmp_path, compute_charge="slow"))


def test_a_charge_over_the_period_misses_deadlines(tmp_path):
    trace, m, _ = laps.run(_cfg(tmp_path, compute_charge=0.006, duration=1.0), write=False)
    assert m["deadline_misses"] > 0 and m["steps_skipped_busy"] > 0
    assert m["deadline_misses"] == int(np.sum(trace["deadline"] == 1))
    # Measured: a step is a miss exactly when its own compute time exceeded the period.
    tr2, m2, _ = laps.run(_cfg(tmp_path, compute_charge="measured", duration=1.0), write=False)
    ran = tr2["deadline"] != 2
    over = tr2["compute_time"][ran] > 1 / 250 + 1e-9
    assert np.array_equal(tr2["deadline"][ran] == 1, over)
    assert m2["deadline_misses"] == int(over.sum())


def test_the_cli_folds_single_flags_into_the_case(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = cli.main(["laps", "--controller", "fom", "--duration", "1", "--sensing", "realistic", "--camera-rate", "60",
                   "--frame-latency", "0.02", "--out", str(out), "--quiet", "--no-mcap", "--json"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["config"]["sensing"] == {"case": "realistic", "camera_rate": 60.0, "latency": 0.02, "seed": 0}
    assert doc["metrics"]["frame_age_mean_ms"] > 20.0


def test_mujoco_frames_are_on_its_time_grid(tmp_path):
    trace, m, _ = laps.run(_cfg(tmp_path, plant="mujoco", sensing="realistic", duration=1.0), write=False)
    ft = trace["frame_time"][np.isfinite(trace["frame_time"])]
    assert len(ft) > 0
    assert np.allclose(np.round(ft / 1e-3) * 1e-3, ft, atol=1e-9), "frames at MuJoCo's 1 ms steps"
    assert m["frame_age_mean_ms"] >= 10.0
