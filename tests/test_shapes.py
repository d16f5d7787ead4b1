"""Polygon sliders (model §14) from Python: outlines, their limit surface against closed forms
and numerical integration, outline files, the errors of bad outlines, ``pushpy shape``, and
laps of the T on the built-in plant."""

import json
import math

import numpy as np
import pytest

import pushpy
from pushpy import LinePusher, PointPusher, SettingsError, Slider, shapes
from pushpy.cli import main

SQUARE = [[-0.045, 0.045], [-0.045, -0.045], [0.045, -0.045], [0.045, 0.045]]


def test_the_square_and_a_fine_polygon_disk_have_the_closed_form_c():
    sq = Slider.polygon(SQUARE)
    assert sq.c == pytest.approx(Slider().c, rel=1e-12)
    assert sq.f_max == pytest.approx(Slider().f_max, rel=1e-15)
    r, n = 0.045, 60
    disk = Slider.polygon([[r * math.cos(2 * math.pi * k / n), r * math.sin(2 * math.pi * k / n)] for k in range(n)])
    # A 60-gon inscribed in the disk: c within its area's shortfall of 2r/3.
    assert disk.c == pytest.approx(2 * r / 3, rel=3e-3)


def test_the_tee_against_numerical_integration():
    from scipy import integrate

    tee = Slider.tee()
    s = 0.03
    assert tee.area == pytest.approx(7 * s * s, rel=1e-12)
    # Body frame: the vertices' frame shifted by the centroid (0, 9.5 s / 7).
    cy = 9.5 * s / 7
    v = tee.vertices
    assert v[:, 1].min() == pytest.approx(-cy, abs=1e-15)
    bar, _ = integrate.dblquad(lambda y, x: math.hypot(x, y - cy), -2 * s, 2 * s, 0, s, epsabs=1e-12)
    stem, _ = integrate.dblquad(lambda y, x: math.hypot(x, y - cy), -s / 2, s / 2, s, 4 * s, epsabs=1e-12)
    assert tee.c == pytest.approx((bar + stem) / (7 * s * s), rel=1e-8)
    assert tee.m_max == pytest.approx(tee.c * tee.f_max, rel=1e-14)
    # An explicit c (e.g. Push-T's sqrt(I/m)) replaces the integral.
    assert Slider.tee(c=0.03).c == pytest.approx(0.03, rel=1e-15)


def test_faces_follow_the_outline_and_the_pushers_reach():
    tee = Slider.tee()
    faces = tee.faces(pusher_radius=0.005)
    assert len(faces) == 8
    f0 = faces[0]
    assert f0["length"] == pytest.approx(0.12) and f0["normal"] == pytest.approx([0, 1], abs=1e-15)
    # The stem's side next to the inner corner loses the tip's radius at that end.
    f3 = faces[3]
    assert (f3["p_min"], f3["p_max"]) == pytest.approx((-0.040, 0.045))
    assert PointPusher(Slider.tee(3), radius=0.005).p_max == pytest.approx(0.040)
    # The nominal's contact point on a straight push: where the normal line meets the centre.
    m = PointPusher(Slider.tee(3))
    p_star = pushpy.Track.line(speed=0.05, heading=0.0).nominal(1.0, m)[0][3]
    r = np.asarray(tee.with_face(3).frame(p_star)["r"])
    n = np.asarray(tee.with_face(3).frame(p_star)["n"])
    assert abs(r[0] * n[1] - r[1] * n[0]) <= 1e-12


@pytest.mark.parametrize(
    ("kwargs", "what"),
    [
        ({"vertices": [[0, 0], [0.1, 0.1], [0.1, 0], [0, 0.1]]}, "self-intersecting"),
        ({"vertices": [[0, 0], [0, 0.1], [0.1, 0.1], [0.1, 0]]}, "clockwise"),
        ({"vertices": [[0, 0], [1e-7, 0], [0, 1e-7]]}, "zero area"),
        ({"vertices": [[0, 0], [math.nan, 0], [0, 0.1]]}, "NaN"),
        ({"vertices": SQUARE, "centre_of_mass": [0.2, 0.0]}, "outside"),
        ({"vertices": SQUARE, "face": 4}, "face"),
        ({"vertices": SQUARE, "mass": -1.0}, "mass"),
        ({"vertices": SQUARE, "c": 0.5}, "outside the outline"),
        ({"pieces": [[[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], [[0.05, 0.05], [0.2, 0.05], [0.2, 0.2]]]}, "overlap"),
    ],
)
def test_bad_outlines_name_what_is_wrong(kwargs, what):
    with pytest.raises(SettingsError, match=what):
        Slider.polygon(**kwargs)


def test_a_line_pusher_needs_a_face_as_long_as_its_bar():
    with pytest.raises(SettingsError, match="line_width"):
        LinePusher(Slider.tee(1), line_width=0.03)
    assert LinePusher(Slider.tee(0), line_width=0.03).p_max == pytest.approx(0.045)


def test_outline_files_json_and_toml(tmp_path):
    doc = {"vertices": SQUARE, "mass": 0.5, "face": 2}
    (tmp_path / "sq.json").write_text(json.dumps(doc))
    sl = shapes.load(tmp_path / "sq.json")
    assert (sl.face, sl.params["mass"]) == (2, 0.5)
    assert shapes.load(tmp_path / "sq.json", face=1).face == 1
    (tmp_path / "tee.toml").write_text(
        "mass = 0.3\nface = 0\npieces = [[[-0.06, 0.0], [0.06, 0.0], [0.06, 0.03], [-0.06, 0.03]],"
        " [[-0.015, 0.03], [0.015, 0.03], [0.015, 0.12], [-0.015, 0.12]]]\n"
    )
    tee = shapes.load(tmp_path / "tee.toml")
    assert tee.c == pytest.approx(Slider.tee().c, rel=1e-12) and len(tee.pieces) == 2
    (tmp_path / "bad.json").write_text(json.dumps({"vertices": SQUARE, "colour": "red"}))
    with pytest.raises(SettingsError, match="unknown keys"):
        shapes.load(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(SettingsError, match="invalid JSON"):
        shapes.load(tmp_path / "broken.json")


def test_pushpy_shape_reports_faces_and_refuses_bad_outlines(tmp_path, capsys):
    assert main(["shape", "tee", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["c_m"] == pytest.approx(Slider.tee().c) and len(d["faces"]) == 8
    assert d["faces"][0]["point"]["ok"] and not d["faces"][1]["line"]["ok"]
    assert "miqp" in d["runs_now"]
    (tmp_path / "cw.json").write_text(json.dumps({"vertices": SQUARE[::-1]}))
    assert main(["shape", str(tmp_path / "cw.json")]) == 2
    assert "clockwise" in capsys.readouterr().err


def test_the_tee_runs_laps_on_the_builtin_plant(tmp_path):
    from pushpy import laps

    cfg = laps.LapsConfig(slider="tee", face=0, controller="fom", duration=6.0, out=str(tmp_path / "tee"),
                          mcap=False, progress=False)  # fmt: skip
    r = laps.resolve(cfg)
    assert r.face == 0
    assert laps.resolve(laps.LapsConfig(slider="tee", controller="fom")).out.name == "point-tee-face0-fom-nominal"
    _, m, paths = laps.run(r)
    assert m["position_error_mean_m"] < 1.5e-3, m
    assert (tmp_path / "tee" / "track.png").is_file()
    with pytest.raises(ValueError, match="face"):
        laps.resolve(laps.LapsConfig(slider="square", face=1, controller="fom"))


def test_the_shipped_tee_model_serves_its_face_and_is_refused_on_another():
    track = pushpy.Track.eight()
    learned = pushpy.LearnedMpc(None, PointPusher(Slider.tee(0)), track)  # the shipped model
    x = track.nominal(1.0, PointPusher(Slider.tee(0)))[0]
    assert np.isfinite(learned.plan(1.0, x).command).all()
    # The shipped model mirrors its inputs; a stem's side is not its own mirror image.
    with pytest.raises(SettingsError, match="mirror"):
        pushpy.LearnedMpc(pushpy.shipped.model_path("point", "tee-face0"), PointPusher(Slider.tee(3)), track)


def test_the_shipped_stem_side_model_sticks_where_the_exact_search_does():
    # Face 3's model, trained on errors down to 0.3 % of the dataset's standard deviations
    # (trainer.dataset.ASYMMETRIC_ERROR_SCALE). One trained on the full-width Gaussian alone
    # slid on the nominal itself ("20000000" on both lobes) and agreed with the exact search on
    # 43 % of these near-nominal first segments; this one on 90 %.
    pusher, track = PointPusher(Slider.tee(3)), pushpy.Track.eight()
    assert pushpy.shipped.model_path("point", "tee-face3").is_file()
    learned = pushpy.LearnedMpc(None, pusher, track)  # the shipped model of face 3
    period = track.period
    ts = np.array([0.15, 0.3, 0.35, 0.65, 0.8, 0.85]) * period  # both lobes
    xs, _ = track.nominal(ts, pusher)
    assert [learned.predict(float(t), x) for t, x in zip(ts, xs, strict=True)] == ["00000000"] * len(ts)
    rng = np.random.default_rng(0)
    ts = rng.uniform(0.0, period, 40)
    xs = track.nominal(ts, pusher)[0] + rng.normal(0.0, [3e-4, 3e-4, 4e-3, 5e-4], (40, 4))  # the closed loop's errors
    xs[:, 3] = np.clip(xs[:, 3], -pusher.p_max, pusher.p_max)
    labels = pushpy.HybridMpc(pusher, track).label_batch(ts, xs)["labels"][:, 0]
    first = np.array([int(learned.predict(float(t), x)[0]) for t, x in zip(ts, xs, strict=True)])
    assert (first == labels).mean() >= 0.8, (first, labels)
    # The model serves face 3 only: face 5 is its mirror image, but the classifier's mirror
    # (model §7) acts on counter-clockwise stretches of a self-symmetric face, and the label
    # settings name the face.
    with pytest.raises(pushpy.ModelMismatchError, match="slider.face"):
        pushpy.LearnedMpc(pushpy.shipped.model_path("point", "tee-face3"), PointPusher(Slider.tee(5)), track)
    from pushpy import laps

    assert laps.resolve(laps.LapsConfig(slider="tee", face=3)).model.endswith("point-tee-face3.safetensors")


def test_a_frictionless_learned_controller_runs_without_a_model():
    pusher = PointPusher(Slider.tee(0), mu_p=0.0)
    sim = pushpy.Sim("learned", pusher, pushpy.Track.eight(), duration=2.0)
    sim.advance(float("inf"))
    x, xs = np.asarray(sim.trace()["x"]), np.asarray(sim.trace()["x_star"])
    assert np.isfinite(x).all() and np.hypot(*(x - xs)[-1, :2]) < 0.03


def test_the_node_serves_the_tee_with_its_model():
    from pushpy.node import serve

    cfg = serve.node_config(pusher="point", slider="tee", controller="learned")
    assert cfg["controller"]["model_path"].endswith("point-tee-face0.safetensors")
    assert cfg["controller"]["slider"]["shape"] == "polygon"
