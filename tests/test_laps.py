"""Closed-loop laps: controllers on both pushers, metrics, outputs, MCAP, the CLI's errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

import pushpy
from pushpy import cli, laps
from pushpy import shipped as SHIPPED

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "crates" / "pushcore" / "tests" / "fixtures"
RANDOM_WEIGHTS = {"point": FIXTURES / "point_shared.safetensors", "line": FIXTURES / "line_per_segment.safetensors"}
PERIOD = float(pushpy.Track.eight().period)
START = math.hypot(*laps.NOMINAL_OFFSET[:2])  # 20 mm


def _short(tmp_path: Path, **kw) -> laps.LapsConfig:
    base = dict(pusher="point", controller="fom", duration=2.0, rate=50.0, out=str(tmp_path / "out"), progress=False)
    base.update(kw)
    return laps.LapsConfig(**base)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory):
    """One short nominal run with every output written."""
    out = tmp_path_factory.mktemp("laps") / "run"
    cfg = laps.LapsConfig(pusher="point", controller="fom", duration=2.0, rate=50.0, out=str(out), progress=False)
    trace, m, paths = laps.run(cfg)
    return out, trace, m, paths


# ---------------------------------------------------------------------------------------
# Closed loop


@pytest.mark.parametrize("pusher", ["point", "line"])
@pytest.mark.parametrize(
    ("controller", "duration", "rate", "bound"),
    [
        # the family of modes removes most of the 20 mm start offset in 3 s (about 2 mm left)
        ("fom", 3.0, 50.0, 0.5 * START),
        # MIQP at a slow 10 Hz for 2 s: still clearly converging
        ("miqp", 2.0, 10.0, 0.9 * START),
        # sticking only: must not diverge
        ("stick", 3.0, 50.0, START),
    ],
)
def test_controllers_reduce_the_start_offset(tmp_path, pusher, controller, duration, rate, bound):
    trace, m, paths = laps.run(_short(tmp_path, pusher=pusher, controller=controller, duration=duration, rate=rate),
                               write=False)  # fmt: skip
    assert paths == {}
    assert not (tmp_path / "out").exists()
    assert len(trace["t"]) == round(duration * rate) == m["steps"]
    pos, _ = laps.errors(trace)
    assert pos[0] == pytest.approx(START)
    assert m["final_position_error_m"] < bound
    assert m["fallback_safe_stop"] == 0


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_shipped_learned_controller_tracks(tmp_path, pusher):
    shipped = SHIPPED.model_path(pusher)
    assert shipped.is_file(), f"{shipped} is committed with the project"
    trace, m, _ = laps.run(_short(tmp_path, pusher=pusher, controller="learned", model=str(shipped), duration=3.0),
                           write=False)  # fmt: skip
    pos, ang = laps.errors(trace)
    assert np.isfinite(pos).all() and np.isfinite(ang).all()
    assert m["final_position_error_m"] < 0.5 * START
    assert m["fallback_safe_stop"] == 0


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_random_weights_keep_the_loop_sane(tmp_path, pusher):
    # Random weights predict arbitrary schedules: the loop must stay finite and bounded
    # (no run-away error, no exception), not track.
    trace, _, _ = laps.run(_short(tmp_path, pusher=pusher, controller="learned", model=str(RANDOM_WEIGHTS[pusher]),
                                  duration=3.0), write=False)  # fmt: skip
    pos, ang = laps.errors(trace)
    assert np.isfinite(pos).all() and np.isfinite(ang).all()
    assert pos.max() < 0.1


def test_mismatch_plant_and_noise_change_the_run(tmp_path):
    nominal, _, _ = laps.run(_short(tmp_path), write=False)
    mismatch, _, _ = laps.run(_short(tmp_path, scenario="mismatch", noise=0.0005, latency_periods=1), write=False)
    assert not np.allclose(nominal["x"], mismatch["x"])
    assert not np.allclose(mismatch["x"], mismatch["x_meas"])  # noise on the measurement only
    r = laps.resolve(_short(tmp_path, scenario="mismatch", noise=0.0009, latency_periods=2))
    assert (r.plant_mu_p, r.plant_c) == (laps.MISMATCH_MU_P, laps.MISMATCH_C_SCALE)
    assert r.pose_noise_std == pytest.approx((0.0009, 0.0009, 0.02))
    assert r.latency == pytest.approx(2 / 50.0)


def test_perturbed_scenario_pushes_sideways_with_alternating_sign(tmp_path):
    r = laps.resolve(laps.LapsConfig(controller="fom", scenario="perturbed", out=str(tmp_path)))
    assert r.laps == 1.0 and r.start_offset == (0.0, 0.0, 0.0, 0.0)
    assert [p[0] / PERIOD for p in r.pushes] == pytest.approx(laps.PUSH_FRACTIONS)
    track = pushpy.Track.eight()
    for i, (t, dx, dy, dth) in enumerate(r.pushes):
        heading = track.pose(t)[2]
        assert math.hypot(dx, dy) == pytest.approx(laps.PUSH_LATERAL)
        assert dx * math.cos(heading) + dy * math.sin(heading) == pytest.approx(0.0, abs=1e-12)  # sideways
        assert dth == pytest.approx(laps.PUSH_TURN * (-1) ** i)


# ---------------------------------------------------------------------------------------
# Metrics


def test_metrics_json_matches_a_recomputation_from_the_trace(written):
    out, trace, m, _ = written
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["config"]["controller"] == "fom"
    again = laps.metrics(trace, PERIOD)
    # Everything but what the run adds beside the trace (no learned model: no mismatch).
    assert doc["metrics"].pop("model_mismatch") == []
    assert doc["metrics"].keys() == again.keys()
    for k, v in again.items():
        if isinstance(v, float):
            assert doc["metrics"][k] == pytest.approx(v, rel=1e-12), k
        else:
            assert doc["metrics"][k] == v, k
    # independently: the run is shorter than a lap, so the window is its last quarter
    x, xs, t = trace["x"], trace["x_star"], trace["t"]
    w = t >= 0.75 * 2.0 - 1e-9
    e = np.sqrt(((x[w, :2] - xs[w, :2]) ** 2).sum(axis=1))
    assert "last quarter" in m["window"]
    assert m["position_error_rms_m"] == pytest.approx(np.sqrt(np.mean(e**2)))
    assert m["position_error_max_m"] == pytest.approx(e.max())
    assert m["compute_time_p99_ms"] == pytest.approx(1e3 * np.percentile(trace["compute_time"], 99))
    assert m["bandwidth_hz"] == pytest.approx(1e3 / m["compute_time_p99_ms"])
    assert m["stick_share"] == pytest.approx(np.mean(trace["contact"] == 0))
    assert "| position error RMS [mm] |" in (out / "metrics.md").read_text()


def _synthetic(err: np.ndarray, rate: float = 100.0, push_rows=()) -> dict:
    n = len(err)
    x = np.zeros((n, 4))
    x[:, 0] = err
    x[:, 2] = np.linspace(-3.0, 3.0, n)  # theta* = 0: orientation errors wrap
    sched = np.zeros((n, 8), dtype=np.uint8)
    sched[n // 2 :, 0] = 1
    sched[-1] = 255
    return {"t": np.arange(n) / rate, "x": x, "x_star": np.zeros((n, 4)), "compute_time": np.full(n, 1e-3),
            "fallback": np.r_[np.zeros(n - 1, int), 2], "contact": np.zeros(n, np.int8), "schedule": sched,
            "push_rows": list(push_rows)}  # fmt: skip


def test_metrics_on_a_synthetic_trace():
    rate, n = 100.0, int(1.5 * PERIOD * 100)
    err = np.full(n, 0.001)
    err[n - int(PERIOD * rate) - 5 :] = 0.002  # only the last lap counts
    m = laps.metrics(_synthetic(err, rate), PERIOD)
    assert m["window"] == "last lap"
    assert m["position_error_mean_m"] == pytest.approx(0.002)
    assert m["mode_switches"] == 1  # the safe-stop row is not a mode
    assert (m["fallback_safe_stop"], m["fallback_family"]) == (1, 0)
    assert m["orientation_error_max_rad"] <= math.pi


def test_recovery_time():
    rate = 100.0
    err = np.full(600, 0.001)
    err[100:150] = 0.02  # push at row 100, back under 5 mm at row 150 for good
    err[300:320] = 0.02  # push at row 300, back at 320 ...
    err[360] = 0.006  # ... but over again before 0.5 s have passed: recovered at 361
    t = np.arange(600) / rate
    assert laps.recovery_times(t, err, [100, 300]) == pytest.approx([0.5, 0.61])
    err[550:] = 0.01  # a push near the end that is never recovered within the run
    assert laps.recovery_times(t, err, [100, 300, 550])[2] is None


# ---------------------------------------------------------------------------------------
# Outputs


def test_mcap_reads_back(written):
    out, trace, _, paths = written
    assert set(paths) == {"metrics.json", "metrics.md", "track.png", "error.png", "modes.png", "compute.png", "run.mcap"}
    assert all(p.stat().st_size > 0 for p in paths.values())
    assert sorted(p.name for p in out.iterdir()) == sorted(paths)  # no staging or tmp files
    rows = len(trace["t"])
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
        assert {"/run", "/tf", "/scene", "/metrics"} <= counts.keys()
        assert counts["/tf"] == 2 * rows and counts["/metrics"] == rows and counts["/run"] == 1
        pos = [json.loads(m.data)["position_error"] for _, _, m in reader.iter_messages(topics=["/metrics"])]
    np.testing.assert_allclose(pos, laps.errors(trace)[0], rtol=1e-12, atol=1e-15)


class _Interrupting:
    """Wraps pushpy.Sim and raises on its second chunk, as Ctrl-C would."""

    def __init__(self, exc: BaseException, **kw):
        self.inner, self.exc, self.calls = pushpy.Sim(**kw), exc, 0

    def advance(self, until: float) -> None:
        self.calls += 1
        if self.calls == 2:
            raise self.exc
        self.inner.advance(until)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), RuntimeError("boom")])
def test_interrupted_run_leaves_no_files(tmp_path, monkeypatch, capsys, exc):
    monkeypatch.setattr(laps.runner, "Sim", lambda **kw: _Interrupting(exc, **kw))
    out = tmp_path / "out"
    argv = ["laps", "--controller", "fom", "--duration", "3", "--rate", "50", "--quiet", "--out", str(out)]
    if isinstance(exc, KeyboardInterrupt):
        assert cli.main(argv) == 130
        assert "interrupted" in capsys.readouterr().err
    else:
        with pytest.raises(RuntimeError):
            cli.main(argv)
    assert not out.exists() or list(out.iterdir()) == []


def test_failure_while_writing_leaves_no_files(tmp_path, monkeypatch):
    from pushpy import plots

    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(plots, "mode_timeline", fail)
    with pytest.raises(OSError, match="disk full"):
        laps.run(_short(tmp_path, duration=0.5))
    assert list((tmp_path / "out").iterdir()) == []


# ---------------------------------------------------------------------------------------
# Command line


def test_cli_laps_json_and_scenario_file(tmp_path, capsys):
    scen = tmp_path / "s.json"
    scen.write_text(json.dumps({"controller": "stick", "plant-mu-p": 0.25, "duration": 100, "pushes": "0.5:0:0.01:0"}))
    out = tmp_path / "o"
    argv = ["laps", "--scenario-file", str(scen), "--duration", "1", "--rate", "50", "--quiet", "--no-mcap",
            "--json", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    cfg = doc["config"]
    assert (cfg["controller"], cfg["plant_mu_p"], cfg["duration"]) == ("stick", 0.25, 1.0)  # the flag wins
    assert cfg["pushes"] == [[0.5, 0.0, 0.01, 0.0]] and doc["metrics"]["push_times_s"] == [0.5]
    assert not (out / "run.mcap").exists() and (out / "metrics.json").exists()


BAD = [
    (["--scenario", "windy"], "unknown scenario"),
    (["--pushes", "1:0:0.01"], "pushes"),
    (["--pushes", "1:a:0:0"], "pushes"),
    (["--pushes", "99:0:0.01:0"], "not inside the run"),
    (["--rate", "-5"], "rate"),
    (["--noise", "-1"], "noise"),
    (["--latency", "0.01", "--latency-periods", "1"], "not both"),
    (["--controller", "learned", "--model", "/nonexistent/m.safetensors"], "not found"),
    (["--mpc", '{"qq": [1, 1, 1, 1]}'], "unknown field `qq`"),
    (["--mpc", '{"q": [1, 1, 1]}'], 'mpc settings {"q": [1, 1, 1]}: invalid settings: invalid length 3'),
    (["--mpc", '{"r": [1, 1, 1]}', "--pusher", "line"], 'mpc settings {"r": [1, 1, 1]}'),
]


@pytest.mark.parametrize(("flags", "message"), BAD)
def test_cli_bad_flags_exit_2(tmp_path, capsys, flags, message):
    argv = ["laps", "--controller", "fom", "--duration", "2", "--quiet", "--out", str(tmp_path / "o"), *flags]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pushpy laps: error:") and message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [('{"controler": "fom"}', "unknown key 'controler'"), ('{"controller": ', "invalid JSON"), ("[1]", "JSON object"),
     ('{"rate": "fast"}', "rate must be a finite number")],
)  # fmt: skip
def test_cli_bad_scenario_file_exit_2(tmp_path, capsys, text, message):
    scen = tmp_path / "s.json"
    scen.write_text(text)
    assert cli.main(["laps", "--scenario-file", str(scen), "--controller", "fom", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pushpy laps: error:") and message in err and err.count("\n") == 1


@pytest.mark.parametrize("full", [False, True])
def test_demo_falls_back_to_fom_without_models(tmp_path, capsys, full):
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--models", str(tmp_path / "none"), "--laps", "0.02", "--quiet"]
    assert cli.main(argv + (["--full"] if full else [])) == 0
    cap = capsys.readouterr()
    # The quick demo: the point pusher on the square; --full (make experiments): both pushers on
    # the square and the point pusher on the disk. Each on both plants (built-in and MuJoCo).
    runs = (("point", "square", "point"), ("line", "square", "line"), ("point", "disk", "point-disk"))
    runs = runs if full else runs[:1]
    assert cap.err.count("running the family-of-modes baseline (fom)") == 2 * len(runs)
    assert cap.out.count("| position error RMS [mm] |") == 2 * len(runs)
    assert ("`make experiments` or `pushpy demo --full`" in cap.out) is not full
    for kind, slider, stem in runs:
        for name, plant in ((stem, "builtin"), (f"{stem}-mujoco", "mujoco")):
            doc = json.loads((out / name / "metrics.json").read_text())
            cfg = doc["config"]
            assert (cfg["pusher"], cfg["slider"], cfg["controller"], cfg["plant"]) == (kind, slider, "fom", plant)
            assert (out / name / "run.mcap").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(n for _, _, s in runs for n in (s, f"{s}-mujoco"))


def test_demo_uses_the_shipped_models_from_any_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["demo", "--out", "demo", "--laps", "0.02", "--quiet", "--no-mujoco"]) == 0
    cap = capsys.readouterr()
    assert "not found" not in cap.err
    doc = json.loads((tmp_path / "demo" / "point" / "metrics.json").read_text())
    assert doc["config"]["controller"] == "learned"
    assert Path(doc["config"]["model"]) == SHIPPED.model_path("point")


def test_compare_skips_a_missing_model(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--pusher", "point", "--laps", "0.03", "--model", str(tmp_path / "none.safetensors"),
            "--quiet", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    doc = json.loads((out / "compare.json").read_text())
    # Without the model, learned modes and the real-time search (whose hint it is) are
    # skipped; the paper's plain search, the family of modes and sticking run.
    assert list(doc["controllers"]) == ["miqp-plain", "fom", "stick"]
    assert doc["controllers"]["miqp-plain"]["rate_hz"] == 20.0 and doc["controllers"]["fom"]["rate_hz"] == 250.0
    assert any("learned skipped" in n for n in doc["notes"]) and any("miqp skipped" in n for n in doc["notes"])
    assert doc["compute_charge"] == "measured"
    md = (out / "compare.md").read_text()
    assert "250 Hz vs MIQP 20 Hz" in md and "| miqp-plain | 20 |" in md and "Compute charged: measured" in md


def test_sweep_runs_every_case_and_reports_them(tmp_path, monkeypatch):
    # Short runs: the sweep's contract (one row per case, overrides reach the plant, the
    # table and the JSON agree, the exit code reflects the tracking limit), not its numbers.
    out = tmp_path / "sweep"
    argv = ["sweep", "--pusher", "point", "--controller", "fom", "--laps", "0.02", "--rate", "50", "--quiet",
            "--out", str(out)]  # fmt: skip
    rc = cli.main(argv)
    doc = json.loads((out / "sweep.json").read_text())
    assert [r["case"] for r in doc["rows"]] == [c for c, _ in laps.SWEEP_CASES]
    # 0.75 s from a 20 mm start: no case is back under 5 mm yet, so none tracks and the
    # command says so with its exit code.
    assert all(not r["tracking"] for r in doc["rows"]) and rc == 1
    means = [r["metrics"]["position_error_mean_m"] for r in doc["rows"]]
    assert len(set(means)) == len(means), "every override must change the run"
    md = (out / "sweep.md").read_text()
    assert md.count("| NO |") == len(laps.SWEEP_CASES) and "plant mu_p 0.2" in md
    monkeypatch.setattr(laps.batch, "SWEEP_TRACKING_LIMIT", 1.0)
    assert cli.main(argv) == 0


def test_sweep_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="laps"):
        laps.sweep("point", "fom", laps=-1.0, out=tmp_path)
    with pytest.raises(ValueError, match="controller"):
        laps.sweep("point", "pid", out=tmp_path)


def test_openloop_demo_shows_why_feedback_is_needed(tmp_path, capsys):
    assert cli.main(["openloop", "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "openloop.json").read_text())
    # The line pusher is open-loop stable: on the track, the model's own pusher velocity
    # keeps the plant within a fraction of a millimetre over a lobe (the velocity hold turns
    # the heading by omega T / 2), and a start offset persists but does not grow.
    assert rows["line"]["max_position_error_m"] < 0.5e-3
    assert rows["line (offset 20 mm, 0.1 rad)"]["max_position_error_m"] < 0.021
    # The point pusher is open-loop unstable: even from the track, rounding grows into a
    # large error within one lobe.
    assert rows["point"]["max_position_error_m"] > 0.01
    for kind in ("point", "line"):
        assert rows[f"{kind} (offset 20 mm, 0.1 rad)"]["final_position_error_m"] > 0.01
        assert (tmp_path / f"openloop_{kind}.png").is_file()
    assert "open-loop plant demo" in capsys.readouterr().out


def test_mpc_settings_reach_the_controller(tmp_path):
    paper = pushpy.Mpc("point", pushpy.Track.eight()).settings
    base, _, _ = laps.run(_short(tmp_path), write=False)
    same, _, _ = laps.run(_short(tmp_path, mpc={"q": list(paper["q"])}), write=False)
    np.testing.assert_array_equal(base["x"], same["x"])  # the paper's own values: the same run
    q = list(paper["q"])
    q[3] = 3000.0
    tuned, m, _ = laps.run(_short(tmp_path, mpc={"q": q}), write=True)
    assert not np.allclose(base["x"], tuned["x"])
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["config"]["mpc"] == {"q": q}
    assert '"q":[30.0,30.0,1.0,3000.0]' in (tmp_path / "out" / "metrics.md").read_text().replace(" ", "")


@pytest.mark.parametrize(
    ("text", "message"), [("[1]", "JSON object"), ("{bad", "invalid JSON"), ("/nonexistent.json", "cannot read")]
)
def test_cli_mpc_flag_needs_a_json_object(tmp_path, capsys, text, message):
    with pytest.raises(SystemExit) as e:
        cli.main(["laps", "--controller", "fom", "--mpc", text, "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_compare_and_sweep_pass_mpc_settings_on(tmp_path):
    mpc = {"q": [30.0, 30.0, 1.0, 3000.0]}
    # The weights were labelled with q[3] = 0: the learned run needs the override.
    with pytest.warns(pushpy.ModelMismatchWarning, match=r"mpc\.q\[3\]"):
        doc, paths = laps.compare("point", "nominal", laps=0.01, out=tmp_path / "c", model=str(RANDOM_WEIGHTS["point"]),
                                  rate=50.0, miqp_rate=20.0, progress=False, mpc=mpc,
                                  allow_model_mismatch=True)  # fmt: skip
    assert doc["mpc"] == mpc and '"q":[30.0,30.0,1.0,3000.0]' in paths["md"].read_text()
    for ctrl in laps.CONTROLLERS:
        run_doc = json.loads((tmp_path / "c" / ctrl / "metrics.json").read_text())
        assert run_doc["config"]["mpc"] == mpc
    doc, paths = laps.sweep("point", "fom", laps=0.01, rate=50.0, out=tmp_path / "s", progress=False, mpc=mpc)
    assert doc["mpc"] == mpc and "MPC settings" in paths["md"].read_text()
