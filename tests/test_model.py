"""Model and track: closed forms of model §1-4, Jacobians, bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pushpy
from pushpy import LinePusher, PointPusher, Slider, Track

C_SQUARE = 0.0344338


def test_limit_surface_closed_forms():
    s = Slider()
    f_max = 0.35 * 0.827 * 9.81
    m_max = f_max * 0.09 * (math.sqrt(2) + math.log(1 + math.sqrt(2))) / 6
    assert s.f_max == pytest.approx(f_max, rel=1e-14)
    assert s.m_max == pytest.approx(m_max, rel=1e-12)
    assert s.m_max == pytest.approx(0.0977750, abs=5e-8)
    assert s.c == pytest.approx(C_SQUARE, abs=5e-8)
    np.testing.assert_allclose(s.limit_surface, [2 / f_max**2, 2 / f_max**2, 2 / m_max**2], rtol=1e-12)


def test_rectangle_moment_against_numerical_integration():
    from scipy import integrate

    a, b = 0.05, 0.12
    s = Slider(a=a, b=b)
    val, _ = integrate.dblquad(lambda y, x: math.hypot(x, y), -a / 2, a / 2, -b / 2, b / 2, epsabs=1e-13)
    expected = 0.35 * 0.827 * 9.81 / (a * b) * val
    assert s.m_max == pytest.approx(expected, rel=1e-8)


def test_nominal_values_on_both_lobes():
    track = Track.eight()
    period = track.period
    assert period == pytest.approx(4 * math.pi * 0.15 / 0.05)
    x, u = track.nominal(1.0, PointPusher())
    assert x[3] == pytest.approx(-0.0079046, abs=5e-8)
    x, u = track.nominal(0.75 * period, "point")
    assert x[3] == pytest.approx(0.0079046, abs=5e-8)
    x, u = track.nominal(1.0, LinePusher())
    assert x[3] == 0.0
    np.testing.assert_allclose(u[:2], [0.153896, 0.047674], atol=5e-7)
    x, u = track.nominal(0.75 * period, "line")
    np.testing.assert_allclose(u[:2], [0.047674, 0.153896], atol=5e-7)


@pytest.mark.parametrize("pusher", [PointPusher(), LinePusher()], ids=["point", "line"])
def test_nominal_satisfies_dynamics(pusher):
    track = Track.eight()
    ts = np.random.default_rng(0).uniform(0, 2 * track.period, 97)
    half = track.period / 2
    ts = ts[np.abs(ts / half - np.round(ts / half)) * half > 1e-3]  # not across a lobe switch
    xs, us = track.nominal(ts, pusher)
    assert xs.shape == (len(ts), 4) and us.shape == (len(ts), pusher.nu)
    f = pusher.f(xs, us)
    h = 1e-5
    xp, _ = track.nominal(ts + h, pusher)
    xm, _ = track.nominal(ts - h, pusher)
    d = (xp - xm) / (2 * h)
    d[:, 2] = np.angle(np.exp(1j * (xp[:, 2] - xm[:, 2]))) / (2 * h)
    np.testing.assert_allclose(f, d, atol=1e-9)


def _fd(pusher, x, u, h=1e-6):
    a = np.zeros((4, 4))
    b = np.zeros((4, pusher.nu))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        a[:, j] = (pusher.f(x + e, u) - pusher.f(x - e, u)) / (2 * h)
    for j in range(pusher.nu):
        e = np.zeros(pusher.nu)
        e[j] = h
        b[:, j] = (pusher.f(x, u + e) - pusher.f(x, u - e)) / (2 * h)
    return a, b


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["point", "line"]),
    x=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    u=st.lists(st.floats(-1, 1), min_size=5, max_size=5),
)
def test_jacobians_match_finite_differences(kind, x, u):
    pusher = PointPusher() if kind == "point" else LinePusher()
    x = np.array(x) * [1, 1, 3, 0.04]
    u = np.array(u[: pusher.nu])
    a, b = pusher.jacobians(x, u)
    fa, fb = _fd(pusher, x, u)
    np.testing.assert_allclose(a, fa, atol=1e-6)
    np.testing.assert_allclose(b, fb, atol=1e-6)


def test_pusher_velocity_sticking_point():
    p = PointPusher()
    x = np.array([0.1, -0.2, 0.3, 0.01])
    u = np.array([0.2, 0.03, 0.0])
    t = p.twist(x, u)
    v = p.pusher_velocity(x, u)
    # Pusher point velocity = slider material point velocity at r = (-a/2, p) when sticking.
    r = np.array([-0.045, 0.01])
    vb = t[:2] + t[2] * np.array([-r[1], r[0]])
    c, s = math.cos(0.3), math.sin(0.3)
    np.testing.assert_allclose(v[:2], [c * vb[0] - s * vb[1], s * vb[0] + c * vb[1]], atol=1e-15)
    assert v[2] == pytest.approx(t[2])


def test_mode_violation():
    p = PointPusher()
    assert p.mode_violation([1.0, 0.1, 0.0], "stick") <= 0
    assert p.mode_violation([1.0, 0.3, 0.2], "slide_left") <= 1e-15
    assert p.mode_violation([1.0, -0.3, -0.2], 2) <= 1e-15
    assert p.mode_violation([1.0, 0.5, 0.0], None) > 0
    assert p.mode_violation([1.0, 0.1, 0.1], "stick") > 0
    with pytest.raises(pushpy.InputError, match="unknown mode"):
        p.mode_violation([1.0, 0.0, 0.0], "hover")


def test_paths_and_lines():
    track = Track.path([[0, 0], [0.1, 0.02], [0.2, 0.05], [0.3, 0.0]], speed=0.05, ramp=0.5)
    assert track.period is None
    assert track.duration > 0
    pose = track.pose(track.duration + 1)
    np.testing.assert_allclose(pose[:2], [0.3, 0.0], atol=1e-9)
    line = Track.line(speed=0.05, heading=0.5)
    np.testing.assert_allclose(line.pose(2.0), [0.1 * math.cos(0.5), 0.1 * math.sin(0.5), 0.5], atol=1e-15)
    again = Track.from_json(track.to_json())
    np.testing.assert_allclose(again.pose(1.3), track.pose(1.3))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Slider(a=0.0), "slider.a"),
        (lambda: Slider(b=-0.1), "slider.b"),
        (lambda: Slider(mu_g=1.5), "mu_g"),
        (lambda: Slider(mu_g=float("nan")), "mu_g"),
        (lambda: Slider(colour="red"), "unknown field"),
        (lambda: PointPusher(mu_p=-0.1), "mu_p"),
        (lambda: PointPusher(mu_p=1.2), "mu_p"),
        (lambda: PointPusher(Slider.disk(), mu_p=0.0), "frictionless pusher cannot turn a disk"),
        (lambda: LinePusher(line_width=0.2), "line_width"),
        (lambda: LinePusher(line_widht=0.02), "unknown field"),
        (lambda: Track.eight(radius=-1.0), "radius"),
        (lambda: Track.path([[0, 0]]), "waypoints"),
    ],
)
def test_bad_settings_raise_settings_error(make, match):
    with pytest.raises(pushpy.SettingsError, match=match) as info:
        make()
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, pushpy.PushError)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda p: p.f([0, 0, 0, float("nan")], [1, 0, 0]), "NaN"),
        (lambda p: p.f([0, 0, 0], [1, 0, 0]), "shape"),
        (lambda p: p.f([0, 0, 0, 0], [1, 0]), "shape"),
        (lambda p: p.f(np.zeros((3, 4)), np.zeros((2, 3))), "same number of rows"),
        (lambda p: p.jacobians([0, 0, 0, math.inf], [1, 0, 0]), "NaN"),
        (lambda p: p.pusher_velocity("abc", [1, 0, 0]), "array"),
        (lambda p: Track.eight().nominal(float("nan"), p), "NaN"),
    ],
)
def test_bad_input_raises_input_error(call, match):
    with pytest.raises(pushpy.InputError, match=match) as info:
        call(PointPusher())
    assert isinstance(info.value, pushpy.PushError)


def test_slider_passes_through_to_pusher():
    s = Slider(a=0.1, b=0.12, mass=1.0)
    p = LinePusher(s, mu_p=0.25)
    assert p.slider.params["b"] == 0.12
    assert p.mu_p == 0.25
    assert p.p_max == pytest.approx((0.12 - 0.03) / 2)
    with pytest.raises(pushpy.SettingsError, match="kind"):
        PointPusher(kind="line")


def test_a_frictionless_pusher_is_valid_and_plans_one_mode():
    """``mu_p = 0`` (model §14): the controller plans the one contact mode, the force along the
    normal, whatever schedule it is given."""
    pusher = PointPusher(mu_p=0.0)
    track = Track.eight()
    x = np.asarray(track.nominal(2.0, pusher)[0]) + np.array([0.002, -0.003, 0.04, 0.001])
    mpc = pushpy.Mpc(pusher, track)
    for source in ("family", "sticking", "10000000"):
        r = mpc.plan(2.0, x, source)
        assert r.schedule_used == "********" and r.status == "solved", source
        assert abs(r.u0[1]) < 1e-9
