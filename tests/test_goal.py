"""The goal-pose planner (model §15): its push model, its transits, its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pushpy import SettingsError
from pushpy.goal import GoalPusher, PushGeometry, Settings, advance

# The Push-T block in its own frame (pixels): the bar and the stem as one outline, its centre
# of gravity and sqrt(I / m) as gym-pusht defines them.
TEE = [(-60, 0), (60, 0), (60, 30), (15, 30), (15, 120), (-15, 120), (-15, 30), (-60, 30)]
TEE_COG = (0.0, 45.0)
TEE_C = math.sqrt(3000.0)
BOX = (7.0, 7.0, 504.0, 504.0)


def tee() -> PushGeometry:
    return PushGeometry(TEE, TEE_COG, TEE_C, 15.0)


def test_a_push_moves_the_contact_point_by_the_finger_s_normal_travel() -> None:
    """The twist per unit normal travel: the contact point's velocity along the face's normal is
    the finger's (1), and the force line's torque balance holds (omega c^2 = (r x n) |v|)."""
    g = tee()
    for k, s in zip(g.c_face, g.c_s, strict=True):
        xi = g.twist(k, s)
        r = g.contact_point(k, s) - g.centre
        n = -g.normal_out[k]
        v_contact = xi[:2] + xi[2] * np.array([-r[1], r[0]])
        assert v_contact @ n == pytest.approx(1.0, abs=1e-12)
        assert xi[2] * g.c2 == pytest.approx((r[0] * n[1] - r[1] * n[0]) * np.linalg.norm(xi[:2]), abs=1e-9)


@pytest.mark.parametrize("mu", [0.0, 0.3, 5.0])
def test_a_push_with_friction_is_the_limit_surface_s(mu: float) -> None:
    """With friction at the finger: the contact point's normal velocity is the finger's, the
    force lies in the friction cone, the twist is the limit surface's for that force, and a
    sticking contact moves with the finger (no slip)."""
    g = PushGeometry(TEE, TEE_COG, TEE_C, 15.0, mu=mu)
    for k, s in zip(g.c_face, g.c_s, strict=True):
        xi = np.array(g.twist1(int(k), float(s)))
        assert np.allclose(xi, g.twist(k, s), atol=1e-15)
        r = g.contact_point(k, s) - g.centre
        n, t = -g.normal_out[k], g.tangent[k]
        v_contact = xi[:2] + xi[2] * np.array([-r[1], r[0]])
        assert v_contact @ n == pytest.approx(1.0, abs=1e-12)
        f = xi[:2]  # the force's direction (the limit surface: v parallel to f)
        torque = r[0] * f[1] - r[1] * f[0]
        assert xi[2] * g.c2 == pytest.approx(torque, abs=1e-9)
        fn, ft = f @ n, f @ t
        assert fn > 0 and abs(ft) <= mu * fn + 1e-12
        if abs(ft) < mu * fn - 1e-9:  # inside the cone: sticking
            assert abs(v_contact @ t) < 1e-12


def test_advance_is_the_exponential_of_a_constant_twist() -> None:
    """Closed-form arcs against many small (midpoint) steps."""
    q = np.array([10.0, -3.0, 0.7])
    xi = np.array([0.4, -0.2, 0.013])
    n = 20000
    p = q.copy()
    for _ in range(n):
        d = 150.0 / n
        c, s = math.cos(p[2] + 0.5 * d * xi[2]), math.sin(p[2] + 0.5 * d * xi[2])
        p = p + d * np.array([c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[2]])
    assert np.allclose(advance(q, xi, np.asarray(150.0)), p, atol=1e-6)


def test_contacts_keep_clear_of_the_inner_corners() -> None:
    """Where the stem meets the bar, the round finger cannot touch one face alone: the sampled
    contacts of those faces start a radius (and the clearance) away from the corner."""
    g = tee()
    for k, s in zip(g.c_face, g.c_s, strict=True):
        centre = g.finger_point(k, s)
        clear, _, _ = g.clearance_of(centre)
        assert clear == pytest.approx(0.0, abs=1e-9)  # touching its face, inside no other
        others = [j for j in range(g.n_faces) if j != k]
        for j in others:
            a, b = g.vertices[j], g.vertices[(j + 1) % g.n_faces]
            t = np.clip((centre - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            assert np.linalg.norm(centre - (a + t * (b - a))) >= g.radius - 1e-9


def test_a_transit_path_keeps_its_clearance() -> None:
    """From the far side of the T to a face's standoff point: every segment stays outside the
    outline grown by the finger's radius (sampled densely)."""
    g = tee()
    start = np.array([0.0, -60.0])  # below the bar
    for target in g.c_pre:
        path = g.transit_path(start, target)
        for a, b in zip(path[:-1], path[1:], strict=True):
            for t in np.linspace(0, 1, 50):
                clear, _, _ = g.clearance_of(a + t * (b - a))
                assert clear > 0.0, (target, a, b, t)


def test_an_unreachable_goal_is_refused() -> None:
    g = tee()
    with pytest.raises(SettingsError, match="outside the workspace"):
        GoalPusher(g, (600.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="outside the workspace"):  # the T through the left wall
        GoalPusher(g, (30.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="finite"):
        GoalPusher(g, (math.nan, 256.0, 0.0), 0.1)
    p = GoalPusher(g, (256.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="finite"):
        p.step((256.0, math.inf, 0.0), (100.0, 100.0))
    with pytest.raises(SettingsError):
        p.step((256.0, 256.0), (100.0, 100.0))


def test_bad_geometry_and_settings_are_refused() -> None:
    with pytest.raises(SettingsError, match="vertices"):
        PushGeometry([(0, 0), (1, 0)], (0.5, 0.1), 1.0, 0.1)
    with pytest.raises(SettingsError, match="outside the outline"):
        PushGeometry(TEE, (100.0, 45.0), TEE_C, 15.0)
    with pytest.raises(SettingsError, match="radius"):
        PushGeometry(TEE, TEE_COG, TEE_C, -1.0)
    with pytest.raises(SettingsError, match="c must be"):
        PushGeometry(TEE, TEE_COG, 0.0, 15.0)
    with pytest.raises(SettingsError, match="unknown key"):
        Settings.from_dict({"push_sped": 1.0})
    with pytest.raises(SettingsError, match="push_speed"):
        Settings.from_dict({"push_speed": -1.0})
    with pytest.raises(SettingsError, match="gap"):
        Settings.from_dict({"gap": 0.01, "margin": 0.05})


def test_the_plan_at_the_goal_is_done_and_the_finger_stays_off() -> None:
    g = tee()
    p = GoalPusher(g, (256.0, 256.0, 0.3), 0.1, workspace=BOX)
    ref = p.step((256.0, 256.0, 0.3), (100.0, 100.0))
    assert ref.phase == "done" and np.allclose(ref.position, (100.0, 100.0)) and np.all(ref.velocity == 0)
    assert p.error((256.0, 256.0, 0.3)) == 0.0


def test_one_push_reaches_a_goal_on_its_arc_exactly() -> None:
    """A goal one known arc away: the plan's residual is (nearly) zero and its first push is
    that arc's face."""
    g = tee()
    k = int(g.c_face[3])
    s = float(g.c_s[3])
    start = np.array([200.0, 250.0, 0.4])
    q_goal = advance(g.to_centre(start), g.twist(k, s), np.asarray(60.0))
    goal = g.from_centre(q_goal)
    p = GoalPusher(g, goal, 0.1, workspace=BOX)
    finger = g.world(g.to_centre(start), g.c_pre[3])
    plan = p.plan(start, finger)
    assert plan.error < p.tol
    assert plan.time < 60.0 / (p.geom.settings.push_speed * p.L) + 2.0
