"""The MuJoCo plant of a polygon slider (model §10, §14): the T's scene generated from its
outline (one mesh per convex piece), its inertia, the support spheres that reproduce its
limit surface, a straight push, and the square's and the disk's scenes left unchanged."""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import pytest

import pushpy
from pushpy import mujoco_plant as mp

TEE = pushpy.Slider.tee()
S = 0.03  # the tee's unit: a 4s x s bar on an s x 3s stem
# An L (no mirror axis: a product of inertia), from two rectangles.
L_PIECES = [[[0.0, 0.0], [0.08, 0.0], [0.08, 0.03], [0.0, 0.03]], [[0.0, 0.03], [0.03, 0.03], [0.03, 0.09], [0.0, 0.09]]]


def _plant(slider: pushpy.Slider = TEE, pusher: str = "point", **settings: object) -> mp.MujocoPlant:
    return mp.MujocoPlant(pusher, (0.0, 0.0, 0.0), (-0.5, 0.0, 0.0), slider=slider, settings=settings or None)


def _rectangles_inertia(rects: list[tuple[float, float, float, float]], mass: float, height: float) -> np.ndarray:
    """The inertia tensor about the centre of mass of a uniform prism over a union of
    axis-aligned rectangles ``(x0, y0, x1, y1)``, by the parallel-axis theorem (independent
    of the plant's shoelace sums)."""
    areas = np.array([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rects])
    centres = np.array([((x0 + x1) / 2, (y0 + y1) / 2) for x0, y0, x1, y1 in rects])
    com = (areas[:, None] * centres).sum(axis=0) / areas.sum()
    sxx = syy = sxy = 0.0
    for (x0, y0, x1, y1), a, (cx, cy) in zip(rects, areas, centres - com, strict=True):
        sxx += a * ((x1 - x0) ** 2 / 12 + cx * cx)
        syy += a * ((y1 - y0) ** 2 / 12 + cy * cy)
        sxy += a * cx * cy
    k, hz = mass / areas.sum(), mass * height**2 / 12
    return np.array([[k * syy + hz, -k * sxy, 0.0], [-k * sxy, k * sxx + hz, 0.0], [0.0, 0.0, k * (sxx + syy)]])


def _mujoco_inertia(plant: mp.MujocoPlant) -> tuple[float, np.ndarray]:
    """The slider body's mass and its inertia tensor in the body frame, from MuJoCo's
    principal moments and the rotation of its principal axes."""
    bid = plant.model.body("slider").id
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, plant.model.body_iquat[bid])
    r = rot.reshape(3, 3)
    assert np.allclose(plant.model.body_ipos[bid], 0.0, atol=1e-15), "the centre of mass is the body frame's origin"
    return float(plant.model.body_mass[bid]), r @ np.diag(plant.model.body_inertia[bid]) @ r.T


def _supports(plant: mp.MujocoPlant) -> np.ndarray:
    """The support spheres' centres (x, y) as MuJoCo holds them."""
    ids = [plant.model.geom(f"support{k}").id for k in range(len(plant.support_points))]
    return np.asarray(plant.model.geom_pos[ids][:, :2])


# ---------------------------------------------------------------------------------------
# The scene


def test_tee_scene_has_one_mesh_per_piece_and_pairs_with_every_tip() -> None:
    for pusher in ("point", "line"):
        plant = _plant(pusher=pusher)
        assert plant.slider_geoms == ["slider_piece0", "slider_piece1"]
        for name in plant.slider_geoms:
            assert plant.model.geom(name).type[0] == mujoco.mjtGeom.mjGEOM_MESH
        with pytest.raises(KeyError):
            plant.model.geom("slider_box")
        tips, pieces = plant.n_tips, len(TEE.pieces)
        assert plant.model.npair == tips * pieces + len(plant.support_points)
        # The meshes are the prisms of the pieces: their world-frame vertices span the outline.
        mujoco.mj_forward(plant.model, plant.data)
        verts = []
        for name in plant.slider_geoms:
            g = plant.model.geom(name)
            m = plant.model.mesh(plant.model.geom_dataid[g.id])
            v = plant.model.mesh_vert[m.vertadr[0] : m.vertadr[0] + m.vertnum[0]]
            verts.append(v @ plant.data.geom_xmat[g.id].reshape(3, 3).T + plant.data.geom_xpos[g.id])
        pts = np.vstack(verts)
        bx, by, _ = plant.slider_pose()
        assert np.allclose(pts[:, :2].min(axis=0) - (bx, by), np.asarray(TEE.vertices).min(axis=0), atol=1e-6)
        assert np.allclose(pts[:, :2].max(axis=0) - (bx, by), np.asarray(TEE.vertices).max(axis=0), atol=1e-6)
        assert np.ptp(pts[:, 2]) == pytest.approx(plant.settings.slider_height, abs=1e-6)


def test_tee_mass_and_inertia_match_the_outline() -> None:
    h = mp.MujocoSettings().slider_height
    rects = [(-2 * S, 0.0, 2 * S, S), (-S / 2, S, S / 2, 4 * S)]
    want = _rectangles_inertia(rects, float(TEE.params["mass"]), h)
    assert want[0, 1] == 0.0, "the T's mirror axis: no product of inertia"
    plant = _plant()
    mass, got = _mujoco_inertia(plant)
    assert mass == pytest.approx(float(TEE.params["mass"]), rel=1e-12)
    scale = np.abs(want).max()
    assert np.abs(got - want).max() <= 1e-9 * scale, (got, want)
    assert np.abs(plant.inertia() - want).max() <= 1e-12 * scale
    assert 'diaginertia="' in plant.xml


def test_a_polygon_without_a_mirror_axis_gets_its_product_of_inertia() -> None:
    el = pushpy.Slider.polygon(pieces=L_PIECES, mass=0.5)
    rects = [(0.0, 0.0, 0.08, 0.03), (0.0, 0.03, 0.03, 0.09)]
    want = _rectangles_inertia(rects, 0.5, mp.MujocoSettings().slider_height)
    assert abs(want[0, 1]) > 0.05 * want[2, 2]
    plant = _plant(el)
    mass, got = _mujoco_inertia(plant)
    assert mass == pytest.approx(0.5, rel=1e-12)
    assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max(), (got, want)
    assert 'fullinertia="' in plant.xml


@pytest.mark.parametrize("layout", ["ring", "grid"])
def test_support_points_carry_the_limit_surface(layout: str) -> None:
    plant = _plant(support_layout=layout)
    pts = _supports(plant)
    r = np.hypot(pts[:, 0], pts[:, 1])
    assert r.mean() == pytest.approx(TEE.c, rel=1e-9)
    assert np.abs(pts.mean(axis=0)).max() < 1e-12, "equal loads need the centroid at the centre of mass"
    assert all(TEE.locate([float(x), float(y)])[1] < 0 for x, y in pts), "inside the outline"
    n = len(pts)
    assert n == 32 if layout == "ring" else 40 <= n <= 80
    if layout == "ring":
        assert np.ptp(r) < 1e-12 * TEE.c
    # Settled on its supports: each carries m g / n (no tilt).
    mj, d = plant._mj, plant.data
    for _ in range(200):
        mj.mj_step(plant.model, d)
    f6, loads = np.zeros(6), []
    for i in range(d.ncon):
        mj.mj_contactForce(plant.model, d, i, f6)
        loads.append(f6[0])
    assert len(loads) == n
    assert np.ptp(loads) < 1e-6 * np.mean(loads)
    assert np.sum(loads) == pytest.approx(TEE.params["mass"] * TEE.params["gravity"], rel=1e-4)


def test_the_support_radius_follows_ring_scale_and_an_explicit_c() -> None:
    assert np.hypot(*_supports(_plant(ring_scale=0.9)).T).mean() == pytest.approx(0.9 * TEE.c, rel=1e-9)
    assert np.hypot(*_supports(_plant(ring_radius=0.042)).T).mean() == pytest.approx(0.042, rel=1e-9)
    explicit = pushpy.Slider.tee(c=0.035)
    plant = _plant(explicit)
    assert plant.c == 0.035
    assert np.hypot(*_supports(plant).T).mean() == pytest.approx(0.035, rel=1e-9)
    # pressure_scale is the controller's mismatch; the plant ignores it (as the square's).
    scaled = _plant(pushpy.Slider.tee(pressure_scale=1.2))
    assert scaled.c == pytest.approx(TEE.c, rel=1e-15)
    assert np.array_equal(np.asarray(scaled.slider.vertices), np.asarray(TEE.vertices))


# ---------------------------------------------------------------------------------------
# Calibration: measured on the scene, compared with the slider's limit surface


@pytest.mark.parametrize("direction", [0.0, math.pi / 2, 2.0])
def test_tee_breakaway_force_is_f_max(direction: float) -> None:
    ratio = mp.breakaway("force", direction=direction, slider=TEE)
    assert abs(ratio - 1.0) <= 0.03, f"breakaway force {ratio:.4f} f_max at {direction} rad"


def test_tee_breakaway_moment_is_m_max_and_follows_the_ring() -> None:
    assert abs(mp.breakaway("moment", slider=TEE) - 1.0) <= 0.03
    assert abs(mp.breakaway("moment", slider=TEE, settings={"ring_scale": 0.9}) - 0.9) <= 0.03


def test_tee_grid_breakaway_force_is_f_max() -> None:
    # The grid's moment is not checked: rotating, MuJoCo shifts load to its outer spheres
    # (module docs).
    assert abs(mp.breakaway("force", slider=TEE, settings={"support_layout": "grid"}) - 1.0) <= 0.03


def test_tee_does_not_creep_under_half_f_max() -> None:
    assert mp.creep(0.5, slider=TEE) < 1e-6
    assert mp.creep(1.1, slider=TEE, seconds=0.3) > 1e-3


@pytest.mark.parametrize("theta", [0.0, 0.7])
def test_pushing_face_0_through_the_centre_of_mass_goes_straight(theta: float) -> None:
    """Face 0 (the bar's long edge) has its normal through the centre of mass: a point pusher
    at its midpoint, driven along the normal, moves the T forward without turning it."""
    s_pose, p_pose = mp.start_poses("point", (0.1, -0.2, theta, 0.0), gap=0.001, tip_radius=0.005, slider=TEE)
    plant = mp.MujocoPlant("point", s_pose, p_pose, slider=TEE)
    p, gap = plant.geometry()
    assert abs(p) < 1e-6 and gap == pytest.approx(0.001, abs=1e-5)
    n = TEE.frame(0.0)["n"]
    c, s = math.cos(theta), math.sin(theta)
    normal = np.array([c * n[0] - s * n[1], s * n[0] + c * n[1]])
    speed = 0.05
    x0 = plant.slider_pose()
    forces = []
    for _ in range(230):
        plant.step((speed * normal[0], speed * normal[1], 0.0), 0.01)
        forces.append(plant.contact_force())
    d = plant.slider_pose() - x0
    assert float(d[:2] @ normal) > 0.1, "moved forward"
    assert abs(_wrap(d[2])) < 0.05, f"turned by {d[2]:.4f} rad"
    assert abs(float(d[:2] @ np.array([-normal[1], normal[0]]))) < 0.005, "no sideways drift"
    # Every tip-piece pair is counted: the pushing force holds about f_max.
    assert np.mean(forces[100:]) == pytest.approx(TEE.f_max, rel=0.15)
    assert abs(plant.geometry()[0]) < 0.005


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("face", [0, 3])
def test_p_and_gap_of_a_polygon_from_the_mujoco_state(face: int) -> None:
    slider = pushpy.Slider.tee(face=face)
    for p, gap, theta in [(0.01, 0.0, 0.3), (-0.02, 0.004, -1.0), (0.0, 0.02, 2.5)]:
        s_pose, p_pose = mp.start_poses("point", (0.1, -0.2, theta, p), gap=gap, tip_radius=0.005, slider=slider)
        plant = mp.MujocoPlant("point", s_pose, p_pose, slider=slider)
        p_true, gap_true = plant.geometry()
        assert p_true == pytest.approx(p, abs=2e-4)
        assert gap_true == pytest.approx(gap, abs=2e-4)
    # The gap is to the whole outline: a tip beside the stem, far along face 0's line.
    plant = _plant(pushpy.Slider.tee(face=0))
    qx, qy = 0.015 + 0.005 + 0.003, 0.05  # 3 mm right of the stem's side
    plant.place((0.0, 0.0, 0.0), (qx, qy, 0.0))
    assert plant.gaps()[0] == pytest.approx(0.003, abs=2e-4)


def test_a_push_out_of_penetration_follows_the_face_normal() -> None:
    s_pose, p_pose = mp.start_poses("point", (0.0, 0.0, 0.4, 0.0), gap=0.0005, tip_radius=0.005, slider=TEE)
    plant = mp.MujocoPlant("point", s_pose, p_pose, slider=TEE)
    # The slider jumps towards the pusher (against face 0's normal) by 3 mm.
    n = TEE.frame(0.0)["n"]
    c, s = math.cos(0.4), math.sin(0.4)
    plant.push(-0.003 * (c * n[0] - s * n[1]), -0.003 * (s * n[0] + c * n[1]), 0.0)
    assert plant.geometry()[1] >= -1e-9


# ---------------------------------------------------------------------------------------
# Settings


def test_bad_polygon_settings_are_refused() -> None:
    with pytest.raises(pushpy.SettingsError, match="inside the slider"):
        _plant(ring_scale=2.5)
    with pytest.raises(pushpy.SettingsError, match="inside the slider"):
        _plant(ring_scale=1.3, support_layout="grid")  # scaled out of the bar's corners
    with pytest.raises(pushpy.SettingsError, match="support_grid"):
        _plant(support_layout="grid", support_grid=0.1)  # no 3 points fit
    with pytest.raises(pushpy.SettingsError, match="support_layout"):
        _plant(support_layout="spiral")
    with pytest.raises(pushpy.SettingsError, match="support_ring_n"):
        _plant(support_ring_n=2)
    with pytest.raises(pushpy.SettingsError, match="unknown mujoco setting"):
        _plant(support_gird=0.01)
    with pytest.raises(pushpy.SettingsError, match="line_width"):
        mp.MujocoPlant("line", (0, 0, 0), (-0.5, 0, 0), slider=TEE, line_width=0.12)  # face 0 is 0.12 m
    mp.MujocoPlant("line", (0, 0, 0), (-0.5, 0, 0), slider=TEE, line_width=0.1)
    # The square's checks do not apply: a and b are not the polygon's (its ring is checked
    # against the outline).
    mp.MujocoSettings().validate(TEE.c, 0.01, 0.01, polygon=TEE)
    with pytest.raises(pushpy.SettingsError, match="inside the slider"):
        mp.MujocoSettings(ring_scale=2.5).validate(TEE.c, 1.0, 1.0, polygon=TEE)


# ---------------------------------------------------------------------------------------
# The square and the disk: their scenes are what they were before polygons


# sha256 of MujocoPlant(...).xml, recorded from the plant before polygon sliders existed.
XML_DIGESTS = {
    "square-point": "0ec220c17035781f1660747ba50cdb2292606f77054acade2b350ea47af7e8f1",
    "square-line": "a27f274aea87ef9f90dcfffb86f08581cb82edeeb02b1078aafeb40a3ec54e18",
    "disk-point": "e29ce94b40a477403679cae4f53873b0250dcece6ea93d2afdd89196359c730f",
    "square-ring": "7b9feeeda1113bcf57f8168a2a80ae2fb55d894fe243318e0728e9754ee84042",
}


@pytest.mark.parametrize("name", sorted(XML_DIGESTS))
def test_square_and_disk_scenes_are_unchanged(name: str) -> None:
    shape, pusher = name.split("-")
    slider = pushpy.Slider.disk() if shape == "disk" else pushpy.Slider()
    settings = {"ring_scale": 0.9, "n_support": 12} if pusher == "ring" else None
    plant = mp.MujocoPlant("line" if pusher == "line" else "point", (0, 0, 0), (-0.1, 0, 0), slider=slider,
                           settings=settings)  # fmt: skip
    assert hashlib.sha256(plant.xml.encode()).hexdigest() == XML_DIGESTS[name]
    assert plant.slider_geoms == ["slider_box"]
    kind = mujoco.mjtGeom.mjGEOM_CYLINDER if shape == "disk" else mujoco.mjtGeom.mjGEOM_BOX
    assert plant.model.geom("slider_box").type[0] == kind
    n = 12 if pusher == "ring" else 8
    r = np.hypot(*_supports(plant).T)
    assert len(r) == n and np.allclose(r, (0.9 if pusher == "ring" else 1.0) * slider.c, rtol=1e-8)
