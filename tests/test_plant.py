"""Plant against model (model §8), through the Python API."""

import numpy as np
import pytest

import pushpy
from pushpy import LinePusher, Plant, PointPusher, Track, resolve_velocity

PUSHERS = [PointPusher(), LinePusher()]
IDS = ["point", "line"]


def _sticking_input(pusher, rng):
    fn = rng.uniform(0.05, 0.3, pusher.n_contacts)
    ft = fn * pusher.mu_p * rng.uniform(-0.8, 0.8, pusher.n_contacts)
    return np.concatenate([fn, ft, [0.0]])


@pytest.mark.parametrize("pusher", PUSHERS, ids=IDS)
def test_sticking_velocity_reproduces_model(pusher, rng):
    for _ in range(50):
        x = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-3, 3), rng.uniform(-0.6, 0.6) * pusher.p_max])
        u = _sticking_input(pusher, rng)
        r = resolve_velocity(pusher, x, pusher.pusher_velocity(x, u))
        assert r["solved"]
        # Lemke's pivoting on the line pusher's degenerate (indeterminate tangential split)
        # LCP loses a few digits: 1e-7 m/s is still 1e-6 of the nominal speed.
        np.testing.assert_allclose(r["twist"], pusher.twist(x, u), atol=1e-7)
        assert abs(r["pdot"]) < 1e-7
        assert set(r["modes"]) == {"stick"}


@pytest.mark.parametrize("pusher", PUSHERS, ids=IDS)
@pytest.mark.parametrize("side", [1, -1])
def test_sliding_velocity_reproduces_model(pusher, side, rng):
    for _ in range(30):
        x = np.array([0.0, 0.0, rng.uniform(-3, 3), rng.uniform(-0.5, 0.5) * pusher.p_max])
        fn = rng.uniform(0.05, 0.3, pusher.n_contacts)
        u = np.concatenate([fn, side * pusher.mu_p * fn, [side * rng.uniform(0.005, 0.05)]])
        assert pusher.mode_violation(u, 1 if side > 0 else 2) <= 1e-15
        r = resolve_velocity(pusher, x, pusher.pusher_velocity(x, u))
        np.testing.assert_allclose(r["twist"], pusher.twist(x, u), atol=1e-9)
        assert r["pdot"] == pytest.approx(u[-1], abs=1e-9)
        assert set(r["modes"]) == {"slide_left" if side > 0 else "slide_right"}


@pytest.mark.parametrize("pusher", PUSHERS, ids=IDS)
def test_plant_tracks_model_rollout(pusher):
    """Stepping the plant with the implied velocity follows the model's own rollout."""
    track = Track.eight()
    x0, u = track.nominal(0.3, pusher)
    plant = Plant(x0, pusher)
    x = x0.copy()
    dt = 0.001
    for _ in range(200):
        # Model rollout (RK4) under the same input; command the velocity at the midpoint.
        k1 = pusher.f(x, u)
        k2 = pusher.f(x + dt / 2 * k1, u)
        k3 = pusher.f(x + dt / 2 * k2, u)
        k4 = pusher.f(x + dt * k3, u)
        plant.step(pusher.pusher_velocity(x + dt / 2 * k2, u), dt)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # The plant's explicit-midpoint substep keeps a sticking contact from creeping along the
    # face: measured 7e-10 m of p and 1.2e-9 rad after 0.2 s (point), 6e-11 m (line). A
    # single start-of-substep solve drifted p by omega v dt / 2 (8 um/s) and fails this.
    np.testing.assert_allclose(plant.state, x, atol=1e-8)
    assert plant.contact["in_contact"]


@pytest.mark.parametrize("pusher", PUSHERS, ids=IDS)
def test_moving_away_opens_a_gap(pusher):
    x0 = np.array([0.1, 0.2, 0.7, 0.0])
    plant = Plant(x0, pusher)
    c, s = np.cos(0.7), np.sin(0.7)
    away = np.array([-c, -s, 0.0]) * 0.02  # along -n in the world
    info = plant.step(away, 0.25)
    np.testing.assert_allclose(plant.slider_pose, x0[:3], atol=1e-12)
    assert plant.gap == pytest.approx(0.005, abs=1e-9)
    assert not info["in_contact"]
    plant.step(-away, 0.5)
    assert plant.contact["in_contact"]
    assert np.linalg.norm(plant.slider_pose[:2] - x0[:2]) > 1e-3


@pytest.mark.parametrize("pusher", PUSHERS, ids=IDS)
def test_step_info_has_one_type_in_and_out_of_contact(pusher):
    # info["mode"] is a name whatever the contact (as each entry of "contacts"), and
    # "mode_code" the trace's code: never None out of contact and an int in it.
    x0 = np.array([0.1, 0.2, 0.7, 0.0])
    plant = Plant(x0, pusher)
    c, s = np.cos(0.7), np.sin(0.7)
    out_of_contact = plant.step(np.array([-c, -s, 0.0]) * 0.02, 0.25)
    in_contact = plant.step(np.array([c, s, 0.0]) * 0.05, 0.5)
    assert not out_of_contact["in_contact"] and in_contact["in_contact"]
    assert (out_of_contact["mode"], out_of_contact["mode_code"]) == ("separated", -1)
    assert in_contact["mode"] in ("stick", "slide_left", "slide_right")
    assert in_contact["mode_code"] == ("stick", "slide_left", "slide_right").index(in_contact["mode"])
    for info in (out_of_contact, in_contact):
        assert type(info["mode"]) is str and type(info["mode_code"]) is int


def test_mismatched_friction_slides():
    ctrl = PointPusher()
    x = np.array([0.0, 0.0, 0.0, 0.0])
    u = np.array([0.2, 0.05, 0.0])  # ft/fn = 0.25: sticks for mu 0.3
    v = ctrl.pusher_velocity(x, u)
    assert resolve_velocity(ctrl, x, v)["modes"] == ["stick"]
    assert resolve_velocity(PointPusher(mu_p=0.2), x, v)["modes"] == ["slide_left"]


def test_push_moves_contact_point():
    plant = Plant([0.0, 0.0, 0.0, 0.0], "point")
    plant.push(0.0, 0.01, 0.0)
    assert plant.state[3] == pytest.approx(-0.01)
    plant.push(-0.01, 0.0, 0.0)  # into the pusher: face is shifted back to touch
    assert plant.gap == pytest.approx(0.0, abs=1e-12)


def test_noise_and_latency_settings():
    plant = Plant([0, 0, 0, 0], "point", pose_noise_std=[1e-3, 1e-3, 0.0], seed=3)
    m = np.array([plant.measure() for _ in range(2000)])
    assert m[:, 0].std() == pytest.approx(1e-3, rel=0.1)
    slow = Plant([0, 0, 0, 0], "point", latency=0.1)
    slow.step([0.05, 0.0, 0.0], 0.08)
    np.testing.assert_allclose(slow.slider_pose, 0.0, atol=1e-15)


@pytest.mark.parametrize(
    "make, exc, match",
    [
        (lambda: Plant([0, 0, 0, float("nan")]), pushpy.InputError, "NaN"),
        (lambda: Plant([0, 0, 0]), pushpy.InputError, "shape"),
        (lambda: Plant([0, 0, 0, 0.06], "point"), pushpy.InputError, "off the face"),
        (lambda: Plant([0, 0, 0, 0], dt=0.0), pushpy.SettingsError, "dt"),
        (lambda: Plant([0, 0, 0, 0], dt=0.002), pushpy.SettingsError, "dt"),
        (lambda: Plant([0, 0, 0, 0], pose_noise_std=[-1, 0, 0]), pushpy.SettingsError, "noise"),
        (lambda: Plant([0, 0, 0, 0], latncy=0.1), pushpy.SettingsError, "unknown field"),
        (lambda: Plant([0, 0, 0, 0], slider={"a": 1}), pushpy.SettingsError, "slider"),
        (lambda: Plant([0, 0, 0, 0]).step([float("inf"), 0, 0], 0.01), pushpy.InputError, "NaN"),
        (lambda: Plant([0, 0, 0, 0]).step([0, 0, 0], -1.0), pushpy.InputError, "duration"),
        (lambda: Plant([0, 0, 0, 0]).push(float("nan"), 0, 0), pushpy.InputError, "NaN"),
    ],
)
def test_bad_plant_input(make, exc, match):
    with pytest.raises(exc, match=match):
        make()
