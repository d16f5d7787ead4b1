"""The disk slider of model §11 through every layer: closed forms, an independent model, the
invariance, the robot layer on a measured angle, bad parameters, laps on both plants, and
the log.

The exact-search and QP comparisons with the cvxpy references are in
``test_mpc_reference.py`` / ``test_hybrid_reference.py`` (kind ``"disk"``); the plant's
pushes are in ``crates/pushcore/tests/plant.rs``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import pushpy
from pushpy import laps
from pushpy.shipped import MODELS_DIR as MODELS

# One worker computes the module's fixture once (`make test` runs `--dist loadgroup`).
pytestmark = pytest.mark.xdist_group("disk")

R = 0.045
MU_G, MASS, G = 0.35, 0.827, 9.81


@pytest.fixture(scope="module")
def disk() -> pushpy.PointPusher:
    return pushpy.make_pusher("point", "disk")


def independent_f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The disk of model §11 written out again: contact point, normal, tangent, wrench, limit surface."""
    f_max = MU_G * MASS * G
    m_max = (2 / 3) * MU_G * MASS * G * R
    a11, a33 = 2 / f_max**2, 2 / m_max**2
    _, _, th, phi = x
    fn, ft, phid = u
    n = np.array([math.cos(phi), -math.sin(phi)])
    d = np.array([math.sin(phi), math.cos(phi)])
    force = n * fn + d * ft
    w = np.array([force[0], force[1], -R * ft])
    t = np.array([a11 * w[0], a11 * w[1], a33 * w[2]])
    c, s = math.cos(th), math.sin(th)
    return np.array([c * t[0] - s * t[1], s * t[0] + c * t[1], t[2], phid])


def test_closed_forms(disk) -> None:
    sl = disk.slider
    assert sl.shape == "disk" and sl.s_max == 1.0 and disk.p_max == 1.0
    assert sl.c == pytest.approx(0.03, abs=1e-15)
    assert sl.m_max == pytest.approx((2 / 3) * MU_G * MASS * G * R, rel=1e-14)
    assert sl.contact_error_std == 0.55
    fr = sl.frame(0.0)
    assert fr["r"] == [-R, 0.0] and fr["n"] == [1.0, 0.0] and fr["d"] == [0.0, 1.0]
    track = pushpy.Track.eight()
    for t, sign in ((5.0, 1.0), (25.0, -1.0)):  # ccw lobe, cw lobe
        xs, us = track.nominal(t, disk)
        assert xs[3] == 0.0
        # f_t*/|F*| = c^2/(R_track r) = 0.1333 (model §11); tan(beta) = f_t*/f_n* = 0.1345.
        assert us[1] / math.hypot(us[0], us[1]) == pytest.approx(-sign * 0.03**2 / (0.15 * R), rel=1e-12)
        assert abs(us[1] / us[0]) < disk.mu_p
        beta = math.atan2(us[1], us[0])
        psi = track.pose(t)[2]
        assert xs[2] == pytest.approx(math.remainder(psi - beta, 2 * math.pi), abs=1e-12)
        # The nominal moves the slider along the path at 0.05 m/s, turning at -+v/R.
        f = np.asarray(disk.f(xs, us))
        assert np.hypot(f[0], f[1]) == pytest.approx(0.05, rel=1e-12)
        assert math.atan2(f[1], f[0]) == pytest.approx(psi, abs=1e-12)
        assert f[2] == pytest.approx(sign * 0.05 / 0.15, rel=1e-12)


def test_model_matches_an_independent_formulation(disk) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = rng.uniform(-1, 1, 4)
        u = rng.uniform(-1, 1, 3)
        np.testing.assert_allclose(disk.f(x, u), independent_f(x, u), rtol=1e-12, atol=1e-14)
        ja, jb = disk.jacobians(x, u)
        h = 1e-6
        fa = np.column_stack([(independent_f(x + h * e, u) - independent_f(x - h * e, u)) / (2 * h) for e in np.eye(4)])
        fb = np.column_stack([(independent_f(x, u + h * e) - independent_f(x, u - h * e)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(ja, fa, atol=1e-6 * (1 + np.abs(fa).max()))
        np.testing.assert_allclose(jb, fb, atol=1e-6 * (1 + np.abs(fb).max()))


def test_theta_phi_invariance(disk) -> None:
    """(theta + delta, phi + delta) is the same physical configuration (model §11)."""
    rng = np.random.default_rng(8)
    for _ in range(50):
        x = rng.uniform(-1, 1, 4)
        u = rng.uniform(-1, 1, 3)
        delta = rng.uniform(-1, 1)
        xd = x + np.array([0, 0, delta, delta])
        np.testing.assert_allclose(np.asarray(disk.f(xd, u))[:3], np.asarray(disk.f(x, u))[:3], atol=1e-14)
        np.testing.assert_allclose(disk.pusher_velocity(xd, u), disk.pusher_velocity(x, u), atol=1e-14)


def test_bad_disk_parameters_are_refused() -> None:
    for kw, word in (({"radius": 0.0}, "radius"), ({"radius": -1.0}, "radius"), ({"radius": math.nan}, "radius"),
                     ({"pressure_scale": 1.6}, "outside the disk")):  # fmt: skip
        with pytest.raises(pushpy.SettingsError, match=word):
            pushpy.Slider.disk(**kw)
    with pytest.raises(pushpy.SettingsError, match="flat face"):
        pushpy.LinePusher(slider=pushpy.Slider.disk())
    with pytest.raises(ValueError, match="point pusher"):
        laps.resolve(laps.LapsConfig(pusher="line", slider="disk", controller="fom"))
    with pytest.raises(ValueError, match="slider"):
        laps.resolve(laps.LapsConfig(slider="triangle", controller="fom"))
    # A square plant under a disk controller would read phi as p.
    with pytest.raises(pushpy.SettingsError, match="shape"):
        pushpy.Sim("fom", pusher=pushpy.make_pusher("point", "disk"), plant=pushpy.PointPusher(), duration=0.1)


def test_mujoco_ring_outside_the_disk_is_refused() -> None:
    from pushpy.mujoco_plant import MujocoPlant

    with pytest.raises(pushpy.SettingsError, match="inside the slider"):
        MujocoPlant("point", (0, 0, 0), (-0.2, 0, 0), slider=pushpy.Slider.disk(), settings={"ring_scale": 1.5})
    with pytest.raises(pushpy.SettingsError, match="point pusher"):
        MujocoPlant("line", (0, 0, 0), (-0.2, 0, 0), slider=pushpy.Slider.disk())


def test_robot_handles_phi_beyond_its_bound(disk) -> None:
    """The robot layer (model §12) as for the square's p: a measured phi past 1 rad (+ the face tolerance as an
    angle) is no contact: the robot approaches the nominal contact point; NaN holds."""
    track = pushpy.Track.eight()
    robot = pushpy.Robot("fom", disk, track)
    tip = robot.settings["tip_radius"]

    def pusher_at(phi: float, gap: float = 0.0) -> np.ndarray:
        rho = R + tip + gap
        return np.array([-rho * math.cos(phi), rho * math.sin(phi), 0.0])

    out = robot.step(0.0, np.zeros(3), pusher_at(0.3))
    assert out["phase"] == "contact" and out["state"][3] == pytest.approx(0.3, abs=1e-12)
    for phi in (1.2, -1.3, 2.5):
        robot.reset()
        out = robot.step(0.0, np.zeros(3), pusher_at(phi))
        assert out["phase"] == "approach", phi
        assert np.all(np.isfinite(out["command"])) and np.linalg.norm(out["command"][:2]) <= 0.2 + 1e-12
    out = robot.step(0.004, np.full(3, np.nan), pusher_at(0.3))
    assert out["phase"] == "bad_measurement"


def test_robot_approaches_the_disk_from_anywhere(disk) -> None:
    """Separated starts all around the disk reach contact near phi* = 0 without touching the
    disk elsewhere (the disk is held still: a pure kinematic check of the approach)."""
    track = pushpy.Track.eight()
    for start_phi in (0.0, 1.5, -2.5, math.pi):
        robot = pushpy.Robot("fom", disk, track)
        tip = robot.settings["tip_radius"]
        rho = R + tip + 0.03
        p = np.array([-rho * math.cos(start_phi), rho * math.sin(start_phi), 0.0])
        dt = 0.004
        made = False
        for k in range(3000):
            out = robot.step(k * dt, np.zeros(3), p)
            if out["phase"] == "contact":
                made = True
                break
            assert math.hypot(p[0], p[1]) >= R + tip - 1.1e-3, f"start {start_phi}: hit the disk at step {k}"
            p[:2] += np.asarray(out["command"][:2]) * dt
        assert made, f"start {start_phi}: no contact after {k} steps, at {p}"
        assert abs(out["state"][3]) < 0.05


def test_disk_laps_track_on_the_builtin_plant(tmp_path) -> None:
    cfg = laps.LapsConfig(pusher="point", slider="disk", controller="fom", duration=12.0, out=str(tmp_path / "d"),
                          progress=False)  # fmt: skip
    trace, m, paths = laps.run(cfg)
    assert m["fallback_safe_stop"] == 0
    assert m["position_error_mean_m"] < 2e-3, m["position_error_mean_m"]
    assert (tmp_path / "d" / "track.png").exists() and (tmp_path / "d" / "run.mcap").exists()
    from mcap.reader import make_reader

    with open(paths["run.mcap"], "rb") as f:
        meta = {r.name: r.metadata for r in make_reader(f).iter_metadata()}
    assert meta["pushpy"]["shape"] == "disk" and float(meta["pushpy"]["radius"]) == R


def test_disk_laps_track_on_mujoco(tmp_path) -> None:
    cfg = laps.LapsConfig(pusher="point", slider="disk", controller="fom", duration=10.0, plant="mujoco",
                          out=str(tmp_path / "m"), progress=False, mcap=False)  # fmt: skip
    trace, m, _ = laps.run(cfg)
    phase = np.asarray(trace["phase"])
    assert (phase == 0).mean() > 0.8, "mostly in contact"  # 0 = contact
    err = np.hypot(*(np.asarray(trace["x"])[:, :2] - np.asarray(trace["x_star"])[:, :2]).T)
    t = np.asarray(trace["t"])
    assert err[t > 7.0].mean() < 5e-3, err[t > 7.0].mean()
    assert m["fallback_safe_stop"] == 0


def test_a_model_for_one_slider_is_refused_for_the_other(disk) -> None:
    track = pushpy.Track.eight()
    lm = pushpy.LearnedMpc(MODELS / "point-disk.safetensors", disk, track)
    assert lm.predict(1.0, track.nominal(1.0, disk)[0]) is not None
    with pytest.raises(pushpy.PushError, match="slider.shape"):
        pushpy.LearnedMpc(MODELS / "point.safetensors", disk, track)
    with pytest.raises(pushpy.PushError, match="slider.shape"):
        pushpy.LearnedMpc(MODELS / "point-disk.safetensors", pushpy.PointPusher(), track)
