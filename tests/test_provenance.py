"""Settings travel with data and models: manifests, weights metadata, refusal, override.

The policy (``pushcore::provenance``): a learned model serves a controller only if it was
labelled with the controller's MPC settings, slider and pusher, except for the fields that
cannot change a label (the observer ``offset_free``, the ``family`` and ``plan_switches``),
which the first tests show by labelling random states under both values.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pushpy
from pushpy import cli, laps
from pushpy import shipped as SHIPPED
from trainer import dataset as ds
from trainer import export as ex
from trainer.model import ModeNet
from trainer.settings import preset
from trainer.train import TrainConfig, train

# One worker computes the module's fixture once (`make test` runs `--dist loadgroup`).
pytestmark = pytest.mark.xdist_group("provenance")

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "crates" / "pushcore" / "tests" / "fixtures"
FIXTURE = {"point": FIXTURES / "point_shared.safetensors", "line": FIXTURES / "line_per_segment.safetensors"}
PAPER = {k: preset(k, "paper") for k in ("point", "line")}
TRACK = pushpy.Track.eight()
Q_TUNED = [30.0, 30.0, 1.0, 3000.0]
Q_DIFF = "mpc.q[3]: model labelled with 0.0, controller has 3000.0"


def copy_fixture(tmp_path: Path, pusher: str = "point") -> Path:
    """A model file recording the paper's settings."""
    dst = tmp_path / f"{pusher}.safetensors"
    shutil.copy(FIXTURE[pusher], dst)
    return dst


def rewrite(path: Path, edit, out: Path | None = None) -> Path:
    """``path`` with its metadata changed by ``edit(md)``, tensors as they are."""
    params, _ = ex.load_bytes(path.read_bytes())
    _, md, _ = ex._parse(path.read_bytes())
    edit(md)
    out = out or path
    out.write_bytes(ex.serialize(params, md))
    return out


def to_version_1(md: dict[str, str]) -> None:
    for key in ex.LABEL_METADATA.values():
        md.pop(key, None)
    md["format_version"] = "1"


# ---------------------------------------------------------------------------------------
# The policy: what cannot change a label is not compared


def _labels(pusher: str, n: int = 24, **mpc):
    cfg = ds.DatasetConfig(pusher=pusher, n_train=n, n_val=0, shard_size=n, seed=3)
    ts, xs = ds.sample_states(cfg, "train", 0)
    search = mpc.pop("search", "default")
    return pushpy.HybridMpc(pusher, TRACK, search=search, **mpc).label_batch(ts, xs)


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_the_observer_does_not_enter_the_labels(pusher):
    off = _labels(pusher, offset_free={"enabled": False})
    on = _labels(pusher, offset_free={"enabled": True, "time_constant": 0.3, "window": 0.1, "max_velocity": 0.05,
                                      "max_rate": 0.5, "jump": 0.002, "reset_jump": 0.005, "integral_gain": 3.0,
                                      "integral_limit": 0.02, "integral_window": 0.03,
                                      "integral_mirror": False})  # fmt: skip
    assert list(off["status"]) == ["ok"] * 24 == list(on["status"])
    assert len({tuple(r) for r in off["labels"]}) >= 4, "the states must not all share one label"
    np.testing.assert_array_equal(off["labels"], on["labels"])
    np.testing.assert_allclose(on["objective"], off["objective"], rtol=1e-9)


def test_the_family_does_not_enter_the_labels():
    # The plain search seeds its incumbent with the family; the label must not care.
    for search in ("plain", "default"):
        a = _labels("point", search=search)
        b = _labels("point", search=search, family=[])
        c = _labels("point", search=search, family=["22220000", "11111111"])
        assert len({tuple(r) for r in a["labels"]}) >= 4
        np.testing.assert_array_equal(a["labels"], b["labels"])
        np.testing.assert_array_equal(a["labels"], c["labels"])


def test_the_labeller_labels_about_the_tracks_own_nominal():
    # The disk's first lobe switch is planned (model §16): states sampled there about the
    # track's nominal would be labelled against another nominal by a search that plans it.
    # The dataset's labeller plans no switch, whatever the dataset's MPC settings say.
    period = TRACK.period
    ts = 0.5 * period + np.linspace(-0.8, 1.5, 12)
    xs, _ = TRACK.nominal(ts, pushpy.PointPusher(pushpy.Slider.disk()))
    xs = xs + np.array([0.0, 0.002, 0.02, 0.0])
    labels = {}
    for plan in (False, True):
        cfg = ds.DatasetConfig(slider="disk", n_train=12, n_val=0, shard_size=12, mpc={"plan_switches": plan})
        labels[plan] = ds._labeller(cfg).label_batch(ts, xs)
    np.testing.assert_array_equal(labels[False]["labels"], labels[True]["labels"])
    np.testing.assert_allclose(labels[True]["objective"], labels[False]["objective"], rtol=1e-9)
    planned = pushpy.HybridMpc(pushpy.PointPusher(pushpy.Slider.disk()), TRACK, plan_switches=True).label_batch(ts, xs)
    assert not np.allclose(planned["objective"], labels[True]["objective"], rtol=1e-3), "the plan moves the nominal"


def test_the_controller_ignores_exactly_those_fields(tmp_path):
    path = copy_fixture(tmp_path)
    # pytest turns any warning into an error: these construct silently.
    for kw in ({}, {"paper": True}, {"offset_free": {"enabled": True, "time_constant": 2.0, "integral_gain": 0.0}},
               {"family": []}):  # fmt: skip
        lm = pushpy.LearnedMpc(path, "point", **kw)
        assert lm.model_mismatch == [] and lm.labelled_with == PAPER["point"]
    # Solver settings decide near-ties and failures: they are compared.
    for kw, field in (({"tol_feas": 1e-8}, "mpc.tol_feas"), ({"max_iter": 50}, "mpc.max_iter"),
                      ({"time_limit": 0.01}, "mpc.time_limit"), ({"mode_cost": [0.0] * 8}, "mpc.mode_cost[1]")):  # fmt: skip
        with pytest.raises(pushpy.ModelMismatchError, match=re.escape(field)):
            pushpy.LearnedMpc(path, "point", **kw)


# ---------------------------------------------------------------------------------------
# Refusal


def test_refusal_names_each_difference_and_both_values(tmp_path):
    path = copy_fixture(tmp_path)
    pusher = pushpy.PointPusher(pushpy.Slider(a=0.1), mu_p=0.25)
    with pytest.raises(pushpy.ModelMismatchError) as e:
        pushpy.LearnedMpc(path, pusher, TRACK, q=Q_TUNED)
    msg = str(e.value)
    for want in (Q_DIFF, "slider.a: model labelled with 0.09, controller has 0.1",
                 "pusher.mu_p: model labelled with 0.3, controller has 0.25"):  # fmt: skip
        assert want in msg, msg
    assert msg.startswith(str(path)) and "allow_model_mismatch=True" in msg and "--allow-model-mismatch" in msg
    assert "offset_free" not in msg  # ignored by the policy, so not reported as a difference
    assert isinstance(e.value, pushpy.WeightsError)


@pytest.mark.parametrize(
    ("pusher", "field"),
    [
        (lambda: pushpy.PointPusher(pushpy.Slider(b=0.1)), "slider.b: model labelled with 0.09, controller has 0.1"),
        (lambda: pushpy.PointPusher(pushpy.Slider(mass=1.0)), "slider.mass"),
        (lambda: pushpy.PointPusher(pushpy.Slider(pressure_scale=1.1)), "slider.pressure_scale"),
        (lambda: pushpy.PointPusher(mu_p=0.2), "pusher.mu_p: model labelled with 0.3, controller has 0.2"),
        (lambda: pushpy.PointPusher(line_width=0.02), "pusher.line_width"),
        (lambda: pushpy.LinePusher(line_width=0.02), "pusher.line_width: model labelled with 0.03, controller has 0.02"),
        (lambda: pushpy.LinePusher(mu_p=0.4), "pusher.mu_p"),
        (
            lambda: pushpy.make_pusher("point", "disk"),
            'slider.shape: model labelled with "rectangle", controller has "disk"',
        ),
    ],
)
def test_slider_and_pusher_mismatches_are_always_refused(tmp_path, pusher, field):
    p = pusher()
    path = copy_fixture(tmp_path, p.kind)
    for kw in ({}, {"paper": True}):
        with pytest.raises(pushpy.ModelMismatchError, match=re.escape(field)):
            pushpy.LearnedMpc(path, p, **kw)
    with pytest.raises(pushpy.ModelMismatchError, match=re.escape(field)):
        pushpy.Sim(controller="learned", pusher=p, model_path=path, duration=0.1)
    with pytest.raises(pushpy.ModelMismatchError, match=re.escape(field)):
        pushpy.Robot("learned", p, model_path=path)


def test_the_other_pusher_kind_is_a_weights_error(tmp_path):
    with pytest.raises(pushpy.WeightsError, match="pusher"):
        pushpy.LearnedMpc(copy_fixture(tmp_path), "line")


# ---------------------------------------------------------------------------------------
# Override


def test_the_override_accepts_warns_and_reports(tmp_path):
    path = copy_fixture(tmp_path)
    with pytest.warns(pushpy.ModelMismatchWarning, match=re.escape(Q_DIFF)):
        lm = pushpy.LearnedMpc(path, "point", allow_model_mismatch=True, q=Q_TUNED)
    assert lm.model_mismatch == [Q_DIFF]
    assert lm.settings["q"] == Q_TUNED and lm.labelled_with["mpc"]["q"] == PAPER["point"]["mpc"]["q"]
    xs, _ = TRACK.nominal(0.0, "point")
    assert lm.step(0.0, xs).status in ("solved", "almost_solved")
    with pytest.warns(pushpy.ModelMismatchWarning, match=re.escape(Q_DIFF)):
        sim = pushpy.Sim(controller="learned", model_path=path, duration=0.1, rate=50.0, mpc_settings={"q": Q_TUNED},
                         allow_model_mismatch=True)  # fmt: skip
    assert sim.model_mismatch == [Q_DIFF]
    sim.advance(0.1)
    with pytest.warns(pushpy.ModelMismatchWarning):
        robot = pushpy.Robot("learned", model_path=path, mpc_settings={"q": Q_TUNED}, allow_model_mismatch=True)
    assert robot.model_mismatch == [Q_DIFF]
    # A matching model under the override: nothing to warn about or report.
    assert pushpy.LearnedMpc(path, "point", allow_model_mismatch=True).model_mismatch == []
    assert pushpy.Sim(controller="fom", duration=0.1).model_mismatch == []


def test_laps_refuses_before_running_and_records_an_override(tmp_path):
    path = copy_fixture(tmp_path)
    out = tmp_path / "run"
    cfg = laps.LapsConfig(controller="learned", model=str(path), mpc={"q": Q_TUNED}, duration=0.2, rate=50.0,
                          out=str(out), progress=False, mcap=False)  # fmt: skip
    with pytest.raises(pushpy.ModelMismatchError, match=re.escape(Q_DIFF)):
        laps.run(cfg)
    assert not out.exists()
    with pytest.warns(pushpy.ModelMismatchWarning):
        _, m, _ = laps.run(dataclasses.replace(cfg, allow_model_mismatch=True))
    assert m["model_mismatch"] == [Q_DIFF]
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["metrics"]["model_mismatch"] == [Q_DIFF] and doc["config"]["allow_model_mismatch"] is True
    assert f"| model mismatch (allowed) | {Q_DIFF} |" in (out / "metrics.md").read_text()
    _, m, _ = laps.run(dataclasses.replace(cfg, mpc=None), write=False)
    assert m["model_mismatch"] == []


def test_cli_laps_needs_the_flag_and_reports_it(tmp_path, capsys):
    argv = ["laps", "--controller", "learned", "--model", str(copy_fixture(tmp_path)), "--mpc", json.dumps({"q": Q_TUNED}),
            "--duration", "0.2", "--rate", "50", "--quiet", "--no-mcap", "--out", str(tmp_path / "o"), "--json"]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pushpy laps: error:") and Q_DIFF in err and "--allow-model-mismatch" in err
    assert not (tmp_path / "o").exists()
    with pytest.warns(pushpy.ModelMismatchWarning):
        assert cli.main([*argv, "--allow-model-mismatch"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["metrics"]["model_mismatch"] == [Q_DIFF] and doc["config"]["allow_model_mismatch"] is True


def test_compare_passes_the_override_on(tmp_path):
    with pytest.raises(pushpy.ModelMismatchError):
        laps.compare("point", "nominal", laps=0.005, out=tmp_path / "c", model=str(FIXTURE["point"]), rate=50.0,
                     progress=False, mpc={"q": Q_TUNED})  # fmt: skip
    with pytest.warns(pushpy.ModelMismatchWarning):
        laps.compare("point", "nominal", laps=0.005, out=tmp_path / "c", model=str(FIXTURE["point"]), rate=50.0,
                     progress=False, mpc={"q": Q_TUNED}, allow_model_mismatch=True)  # fmt: skip
    run = json.loads((tmp_path / "c" / "learned" / "metrics.json").read_text())
    assert run["metrics"]["model_mismatch"] == [Q_DIFF]
    assert json.loads((tmp_path / "c" / "fom" / "metrics.json").read_text())["metrics"]["model_mismatch"] == []


# ---------------------------------------------------------------------------------------
# Files without settings, and retagging them


def test_a_file_without_settings_is_refused_unless_overridden(tmp_path):
    old = rewrite(copy_fixture(tmp_path), to_version_1)
    _, meta = ex.load_numpy(old)
    assert meta.format_version == 1 and meta.labelled_with is None
    with pytest.raises(pushpy.ModelMismatchError, match="records no label settings.*--retag"):
        pushpy.LearnedMpc(old, "point")
    with pytest.raises(pushpy.ModelMismatchError, match="records no label settings"):
        pushpy.Sim(controller="learned", model_path=old, duration=0.1)
    with pytest.warns(pushpy.ModelMismatchWarning, match="records no label settings"):
        lm = pushpy.LearnedMpc(old, "point", allow_model_mismatch=True)
    assert len(lm.model_mismatch) == 1 and "records no label settings" in lm.model_mismatch[0]
    assert lm.labelled_with is None
    # The exact search only takes a hint from a classifier: it loads version 1 files as before.
    pushpy.HybridMpc("point", model_path=old)


def test_retag_records_the_settings_and_keeps_every_tensor(tmp_path, capsys):
    path = rewrite(copy_fixture(tmp_path), to_version_1)
    before = path.read_bytes()
    assert ex.main(["--retag", str(path), "--settings", "paper"]) == 0
    after = path.read_bytes()
    assert ex._parse(after)[2] == ex._parse(before)[2]  # the data section, byte for byte
    meta = ex.load_numpy(path)[1]
    assert meta.format_version == 2 and meta.labelled_with == PAPER["point"]
    assert meta.train_report == {"fixture": True, "seed": 1, "retagged_with": "paper"}
    old_md, new_md = ex._parse(before)[1], ex._parse(after)[1]
    assert {k: v for k, v in new_md.items() if k in old_md and k not in ("format_version", "train_report")} == {
        k: v for k, v in old_md.items() if k not in ("format_version", "train_report")
    }
    assert pushpy.LearnedMpc(path, "point").model_mismatch == []
    assert ex.main(["--retag", str(path), "--settings", "paper"]) == 0
    assert path.read_bytes() == after and "unchanged" in capsys.readouterr().out
    # export and retag agree on one canonical form: retagging an exported file with the
    # settings it records (and no note) leaves its bytes.
    torch.manual_seed(0)
    fresh = tmp_path / "fresh.safetensors"
    ex.export(ModeNet("shared"), fresh, pusher="point", symmetry=True, dataset_digest="ab", labelled_with=PAPER["point"],
              report={"x": 1})  # fmt: skip
    assert ex.retag(fresh, PAPER["point"]) == fresh.read_bytes()
    ex.retag(path, preset("point", "default"), note="default")
    assert ex.load_numpy(path)[1].labelled_with["mpc"]["offset_free"]["enabled"] is True
    assert ex.main(["--retag", str(path), "--settings", "paper", "--slider", "disk"]) == 0
    assert ex.load_numpy(path)[1].labelled_with["slider"] == pushpy.make_slider("disk").params
    assert pushpy.LearnedMpc(path, pushpy.make_pusher("point", "disk")).model_mismatch == []
    with pytest.raises(pushpy.SettingsError):
        ex.retag(path, {**PAPER["point"], "mpc": {**PAPER["point"]["mpc"], "q": [1.0, 1.0, 1.0]}})
    with pytest.raises(ValueError, match="mpc, slider, pusher"):
        ex.retag(path, {"mpc": PAPER["point"]["mpc"]})
    with pytest.raises(ValueError, match="neither a preset"):
        ex.main(["--retag", str(path), "--settings", "papr"])


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_the_shipped_models_record_the_paper_settings(tmp_path, pusher):
    shipped = SHIPPED.model_path(pusher)
    meta = ex.load_numpy(shipped, expect_pusher=pusher)[1]
    assert meta.format_version == 2 and meta.train_report["retagged_with"] == "paper"
    # As Rust reads them (a field added to a settings type since takes its default).
    assert pushpy.LearnedMpc(shipped, pusher, paper=True).labelled_with == PAPER[pusher]
    # The default controller: the paper's settings with the observer on, which is ignored.
    assert pushpy.LearnedMpc(shipped, pusher).model_mismatch == []
    # Retagging changes nothing but the metadata.
    copy = tmp_path / "m.safetensors"
    shutil.copy(shipped, copy)
    assert ex._parse(ex.retag(copy, PAPER[pusher], note="paper"))[2] == ex._parse(shipped.read_bytes())[2]


# ---------------------------------------------------------------------------------------
# Corrupt metadata: Python and Rust agree, with clear errors


def _rust_load(path: Path) -> None:
    pushpy.LearnedMpc(path, "point", allow_model_mismatch=True)


def _drop(key):
    return lambda md: md.pop(key)


def _set(key, value):
    return lambda md: md.__setitem__(key, value)


def _v1_with(key):
    def edit(md):
        v = md[key]
        to_version_1(md)
        md[key] = v

    return edit


CORRUPT = [
    *[(f"without {k}", _drop(k), k) for k in sorted(ex.KNOWN_METADATA - {"train_report"})],
    ("unknown key", _set("mpc", "{}"), "mpc"),
    ("settings not JSON", _set("mpc_settings", "{not json"), "mpc_settings"),
    ("settings not an object", _set("slider_params", "[0.09]"), "slider_params"),
    ("settings for the other pusher", _set("mpc_settings", '{"pusher": "line"}'), "mpc_settings"),
    ("pusher params of the other kind", _set("pusher_params", '{"kind": "line"}'), "pusher_params"),
    ("other segments", _set("mpc_settings", '{"horizon": 36, "segments": [2, 5, 5, 5, 5, 5, 5, 4]}'), "mpc_settings"),
    *[(f"version 1 with {k}", _v1_with(k), "format_version") for k in ex.LABEL_METADATA.values()],
    ("version 3", _set("format_version", "3"), "3"),
]


def test_python_and_rust_define_the_same_keys_and_versions():
    # Wherever in the crate the constants live (the weights reader or the error types).
    src = "\n".join(f.read_text() for f in sorted((ROOT / "crates" / "pushcore" / "src").rglob("*.rs")))

    def strings(const: str) -> list[str]:
        m = re.search(rf"pub const {const}: (?:\[&str; \d+\]|&str) = \[?(.*?)\]?;", src, re.S)
        assert m, const
        return re.findall(r'"(\w+)"', m.group(1))

    assert set(strings("KNOWN_METADATA")) == ex.KNOWN_METADATA
    assert strings("LABEL_METADATA") == list(ex.LABEL_METADATA.values())
    assert strings("FORMAT_VERSION") == [ex.FORMAT_VERSION]
    assert strings("LEGACY_FORMAT_VERSION") == [ex.LEGACY_FORMAT_VERSION]


@pytest.mark.parametrize(("case", "edit", "named"), CORRUPT, ids=[c[0] for c in CORRUPT])
def test_python_and_rust_refuse_the_same_metadata(tmp_path, case, edit, named):
    bad = rewrite(FIXTURE["point"], edit, tmp_path / "bad.safetensors")
    with pytest.raises(ex.WeightsError, match=re.escape(named)):
        ex.load_numpy(bad)
    with pytest.raises(pushpy.WeightsError, match=re.escape(named)) as e:
        _rust_load(bad)
    assert not isinstance(e.value, pushpy.ModelMismatchError)


def test_both_readers_accept_what_the_format_allows(tmp_path):
    # train_report is optional; the settings may be partial documents (the types' defaults).
    for edit in (_drop("train_report"), _set("slider_params", "{}"), _set("mpc_settings", '{"pusher": "point"}')):
        ok = rewrite(FIXTURE["point"], edit, tmp_path / "ok.safetensors")
        ex.load_numpy(ok)
        _rust_load(ok)


def test_only_rust_reads_values_and_the_writers_check_them(tmp_path):
    # The numpy-only reader checks structure; values are the Rust types' to validate, and
    # every writer of this package validates them through the bindings before writing.
    bad = rewrite(FIXTURE["point"], _set("mpc_settings", '{"q": [1, 1, 1]}'), tmp_path / "bad.safetensors")
    ex.load_numpy(bad)
    with pytest.raises(pushpy.WeightsError, match="mpc_settings.*invalid length 3"):
        _rust_load(bad)
    with pytest.raises(pushpy.SettingsError):
        ex.label_metadata({**PAPER["point"], "slider": {"a": -1.0}}, "point")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(sorted(ex.LABEL_METADATA.values())), text=st.text(max_size=60) | st.from_regex(r"\{.*\}"))
def test_any_settings_text_gives_an_error_or_a_model(tmp_path, key, text):
    path = rewrite(FIXTURE["point"], _set(key, text), tmp_path / "fuzz.safetensors")
    try:
        ex.load_numpy(path)
    except ex.WeightsError:
        pass
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", pushpy.ModelMismatchWarning)  # valid settings of another kind
            _rust_load(path)
    except pushpy.WeightsError:
        pass


# ---------------------------------------------------------------------------------------
# Datasets: the manifest records the full label settings


def _dataset_cli(out: Path, *flags: str) -> list[str]:
    return ["dataset", "--pusher", "point", "--n-train", "8", "--n-val", "8", "--shard-size", "8", "--seed", "4",
            "--workers", "1", "--quiet", "--out", str(out), *flags]  # fmt: skip


MPC_FLAGS = ("--mpc", json.dumps({"q": [30, 30, 1, 3]}), "--pusher-params", '{"mu_p": 0.25}')


def test_the_manifest_records_the_full_label_settings(tmp_path, capsys):
    out = tmp_path / "data"
    assert cli.main(_dataset_cli(out, *MPC_FLAGS)) == 0
    capsys.readouterr()
    m = json.loads((out / "manifest.json").read_text())
    assert m["format_version"] == 2 and m["complete"]
    pusher = pushpy.PointPusher(mu_p=0.25)
    labeller = pushpy.HybridMpc(pusher, TRACK, q=[30, 30, 1, 3])
    assert m["settings"] == {"mpc": labeller.settings, "slider": pushpy.Slider().params, "pusher": pusher.params}
    assert m["settings"]["mpc"]["offset_free"]["enabled"] is True  # the observer block too
    assert m["config"]["mpc"] == {"q": [30, 30, 1, 3]} and m["config"]["pusher_params"] == {"mu_p": 0.25}
    # The labels were made with exactly these settings.
    cfg = ds.DatasetConfig(pusher="point", n_train=8, n_val=8, shard_size=8, seed=4, mpc={"q": [30, 30, 1, 3]},
                           pusher_params={"mu_p": 0.25})  # fmt: skip
    ts, xs = ds.sample_states(cfg, "train", 0)
    expected = ["".join(map(str, r)) for r in labeller.label_batch(ts, xs)["labels"]]
    assert list(ds.load(out, "train")["label"]) == expected
    default = ["".join(map(str, r)) for r in pushpy.HybridMpc("point", TRACK).label_batch(ts, xs)["labels"]]
    assert expected != default, "the overrides must change some labels for this test to mean anything"
    # Resuming with the same settings relabels nothing and keeps the manifest.
    seen: list = []
    assert ds.generate(cfg, out, workers=1, progress=False, on_shard=seen.append) == m and seen == []


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"mpc": {"q": [30, 30, 1, 4]}}, "config.mpc.q[3]: 3 in the manifest, 4 now"),
        ({"mpc": {"q": [30, 30, 1, 3], "max_iter": 50}}, "settings.mpc.max_iter: 100 in the manifest, 50 now"),
        ({"mpc": {"q": [30, 30, 1, 3], "paper": True}}, "settings.mpc.offset_free.enabled: true in the manifest, false now"),
        ({"slider_params": {"a": 0.1}}, "settings.slider.a: 0.09 in the manifest, 0.1 now"),
        ({"slider": "disk"}, 'settings.slider.shape: "rectangle" in the manifest, "disk" now'),
        ({"pusher_params": None}, "settings.pusher.mu_p: 0.25 in the manifest, 0.3 now"),
        ({"seed": 5}, "config.seed: 4 in the manifest, 5 now"),
    ],
)
def test_resuming_with_other_settings_names_the_key(tmp_path, change, key):
    cfg = ds.DatasetConfig(pusher="point", n_train=8, n_val=0, shard_size=8, seed=4, mpc={"q": [30, 30, 1, 3]},
                           pusher_params={"mu_p": 0.25})  # fmt: skip
    ds.generate(cfg, tmp_path, workers=1, progress=False)
    with pytest.raises(ValueError, match="other settings: .*" + re.escape(key)):
        ds.generate(dataclasses.replace(cfg, **change), tmp_path, workers=1, progress=False)


def test_a_format_1_manifest_is_not_resumed(tmp_path):
    cfg = ds.DatasetConfig(pusher="point", n_train=8, n_val=0, shard_size=8, seed=4)
    m = ds.generate(cfg, tmp_path, workers=1, progress=False)
    del m["settings"]
    m["format_version"] = m["config"]["format_version"] = 1
    for k in ("mpc", "slider_params", "pusher_params"):
        del m["config"][k]
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match=r"format 1 manifest.*settings: \(absent\) in the manifest, \{.* \.\.\. now"):
        ds.generate(cfg, tmp_path, workers=1, progress=False)


# ---------------------------------------------------------------------------------------
# Training copies them into the model


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("prov") / "data"
    cfg = ds.DatasetConfig(pusher="point", n_train=40, n_val=16, shard_size=20, seed=6, mpc={"q": [30, 30, 1, 3]})
    return out, ds.generate(cfg, out, workers=1, progress=False)


QUICK = TrainConfig(epochs=2, patience=5, regret_samples=4, seed=2)


def test_train_copies_the_manifest_settings_into_the_model(tmp_path, small_dataset):
    data, manifest = small_dataset
    report = train(data, tmp_path / "a", QUICK)
    path = tmp_path / "a" / "point.safetensors"
    meta = ex.load_numpy(path)[1]
    assert meta.labelled_with == manifest["settings"] == report["labelled_with"]
    assert report["dataset"]["settings_source"] == "manifest"
    with pytest.raises(pushpy.ModelMismatchError, match=re.escape("mpc.q[3]: model labelled with 3.0, controller has 0.0")):
        pushpy.LearnedMpc(path, "point")
    assert pushpy.LearnedMpc(path, "point", q=[30, 30, 1, 3]).model_mismatch == []
    # The same data and seed give the same file, byte for byte.
    train(data, tmp_path / "b", QUICK)
    assert (tmp_path / "b" / "point.safetensors").read_bytes() == path.read_bytes()


def test_train_on_a_manifest_without_settings_needs_an_assumption(tmp_path, small_dataset, capsys):
    data, manifest = small_dataset
    old = tmp_path / "old"
    shutil.copytree(data, old)
    legacy = {k: v for k, v in manifest.items() if k != "settings"}
    (old / "manifest.json").write_text(json.dumps({**legacy, "format_version": 1}))
    with pytest.raises(ValueError, match="records no label settings.*--assume-settings"):
        train(old, tmp_path / "m", QUICK)
    argv = ["train", "--data", str(old), "--out", str(tmp_path / "m"), "--epochs", "2", "--regret-samples", "4",
            "--assume-settings", "paper"]  # fmt: skip
    assert cli.main(argv) == 0
    capsys.readouterr()
    assert ex.load_numpy(tmp_path / "m" / "point.safetensors")[1].labelled_with == PAPER["point"]
    report = json.loads((tmp_path / "m" / "point.report.json").read_text())
    assert report["dataset"]["settings_source"] == "assumed: paper"


def test_export_needs_valid_settings_and_leaves_the_file(tmp_path):
    torch.manual_seed(0)
    net = ModeNet("shared")
    path = copy_fixture(tmp_path)
    before = path.read_bytes()
    bad = {**PAPER["point"], "pusher": {**PAPER["point"]["pusher"], "mu_p": 1.5}}
    with pytest.raises(pushpy.SettingsError, match="mu_p"):
        ex.export(net, path, pusher="point", symmetry=True, dataset_digest="ab", labelled_with=bad)
    with pytest.raises(ValueError, match="mpc.pusher"):
        ex.export(net, path, pusher="point", symmetry=True, dataset_digest="ab", labelled_with=PAPER["line"])
    assert path.read_bytes() == before
