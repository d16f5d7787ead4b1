"""MuJoCo as an independent plant (model §10): rigid bodies, soft contacts, a servoed pusher.

The built-in plant shares the controller's assumptions (ellipsoidal limit surface, perfect
velocity tracking, no inertia); this one does not. :class:`MujocoPlant` builds the scene
from the same slider and pusher parameters and implements the plant protocol of
:class:`pushpy.Sim` (``measure``, ``step``, ``push``, ``truth``), so the same closed-loop
runner, trace, metrics, plots and MCAP log serve both plants.

Scene (model §10):

* **Slider.** A free box of sides ``a x b x height`` (or, for the disk of model §11, a cylinder
  of radius ``r``) and mass ``m`` that touches the table
  only through ``n_support`` small spheres (radius ``support_radius``) on a ring of radius
  ``r_eq = ring_scale * c`` (``c = m_max / f_max`` of the uniform pressure), each carrying
  ``m g / n``: pure force breaks away at ``mu_g m g`` and pure torque at
  ``mu_g m g r_eq = m_max`` (``ring_scale = 1``). A pressure mismatch is another ring radius.
* **Polygon slider** (model §14, e.g. the T). One convex mesh geom per piece of the outline
  (``slider_piece{k}``, a prism of height ``height``) and the inertia of the uniform prism
  over the outline (:func:`polygon_inertia`). The support spheres carry equal loads
  ``m g / n`` (a rigid body on identical soft contacts settles without tilting when their
  centroid is the centre of mass) and their mean distance from the centre of mass is
  ``r_eq = ring_scale * c`` exactly (``c`` the slider's, from the outline or explicit), so
  pure force breaks away at ``f_max`` and pure torque at ``mu_g m g mean|r_i| = m_max``.
  Two layouts (``support_layout``):

  - ``"ring"`` (default): ``support_ring_n`` spheres on the circle of radius ``r_eq`` where it
    lies inside the outline (:func:`polygon_ring_supports`), spread along those arcs so that
    their centroid is the centre of mass; the square's ring, cut to the outline. On the T pure
    force breaks away at ``1.006 f_max`` and pure torque at ``1.006 m_max``; between them its
    limit surface lies inside the controller's ellipsoid, as the square's ring's does (a
    load of equal parts ``F / f_max`` and ``M / m_max`` slips at 0.81 of the ellipsoid's on
    the T, 0.89 on the square, 0.94 on the T's grid).
  - ``"grid"``: a square lattice of spacing ``support_grid`` (default ``sqrt(area / 60)``,
    40-80 points) inside the outline, which follows the uniform pressure
    (:func:`polygon_grid_supports`), shifted and scaled radially to the same centroid and
    mean radius. Its pure force breaks away at ``f_max`` (0.5 % on the T) but, rotating,
    MuJoCo's soft contacts shift load towards the faster-slipping outer spheres: pure torque
    slips at ``1.03 m_max`` and the T turns faster than 1 mm/s at ``c`` only from
    ``1.15 m_max`` (the ring's spheres all slip alike: ``1.006``, as the square's ring).
* **Friction.** Elliptic cones, ``impratio`` 10, ``noslip_iterations`` 2, Newton solver,
  ``implicitfast`` at 1 ms; friction is set per contact pair: pusher-slider ``mu_p``,
  support-table ``mu_g``.
* **Pusher.** A light body (``pusher_mass``) on slide joints x, y (the line pusher adds a
  hinge about z). Point pusher: a sphere tip of radius ``tip_radius`` (its centre is the
  reference point). Line pusher: two sphere tips ``line_width`` apart on a bar (the bar's
  centre is the reference point; the tool's inertia about the hinge is ``hinge_inertia``,
  that of a 0.1 kg tool at 5 cm, so the hinge servo is as stiff as a robot's wrist and not as
  soft as a bare 3 cm bar's). Each joint is a PD servo on the integral of the
  commanded velocity and on the velocity itself: MuJoCo's ``position`` actuator with
  ``kp = m omega_n^2``, ``kv = 2 zeta m omega_n`` and ``ctrl = q_ref + (kv/kp) v_ref``, so the
  force is ``kp (q_ref - q) + kv (v_ref - qdot)``. The reference is reset to the measured
  position when it would lead it by more than ``max_lead`` (no wind-up against an obstacle).
* **Measurement.** Slider pose from its free joint (yaw from the quaternion, Gaussian noise
  ``pose_noise_std``), pusher pose from its joints; ``p`` and the gap are computed by the
  controller (model §12). Commands take effect after ``latency`` seconds.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import tempfile
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pushpy import SettingsError, Slider
from pushpy._extras import MissingExtraError, ffmpeg_exe, require

# Offscreen rendering without a display (Mesa's EGL); a user's own choice wins.
os.environ.setdefault("MUJOCO_GL", "egl")

#: Stability bound on the servo: ``omega_n * timestep``.
SERVO_BOUND = 0.6

#: A polygon's support layouts (``MujocoSettings.support_layout``, module docs).
SUPPORT_LAYOUTS = ("ring", "grid")


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    """Settings of the MuJoCo scene (module docs); units in brackets."""

    ring_scale: float = 1.0  # support ring radius / c [-]
    ring_radius: float | None = None  # [m], overrides ring_scale
    n_support: int = 8  # spheres on the ring (rectangle, disk)
    support_radius: float = 0.002  # [m]
    support_layout: str = "ring"  # polygon: "ring" (on its arcs inside the outline) or "grid" (module docs)
    support_ring_n: int = 32  # polygon ring's spheres
    support_grid: float | None = None  # polygon grid's lattice spacing [m]; None: sqrt(area / 60)
    slider_height: float = 0.03  # [m]
    mu_p: float | None = None  # pusher-slider friction; default: the pusher's
    mu_g: float | None = None  # support-table friction; default: the slider's
    pusher_mass: float = 0.1  # [kg]
    hinge_inertia: float = 2.5e-4  # line pusher's tool about its hinge [kg m^2] (0.1 kg at 5 cm)
    servo_omega: float = 150.0  # omega_n [rad/s]
    servo_zeta: float = 1.0
    max_lead: float = 0.005  # [m] (and [rad] for the hinge)
    tip_radius: float = 0.005  # [m]
    tip_height: float = 0.008  # tip centre above the slider's bottom face [m]
    timestep: float = 0.001  # [s]
    impratio: float = 10.0
    noslip_iterations: int = 2
    pose_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m, m, rad]
    latency: float = 0.0  # [s]
    seed: int = 0

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any] | None) -> MujocoSettings:
        """Settings from a dict; unknown keys are a :class:`pushpy.SettingsError`."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise SettingsError(f"mujoco settings must be a mapping, got {type(d).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise SettingsError(f"unknown mujoco setting(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
        values = dict(d)
        if "pose_noise_std" in values:
            values["pose_noise_std"] = tuple(float(v) for v in values["pose_noise_std"])
        return cls(**values)

    def validate(self, c: float, a: float, b: float, *, radius: float | None = None, polygon: Slider | None = None) -> None:
        """Raises :class:`pushpy.SettingsError` for any out-of-range value (``radius``: a
        disk slider, whose support ring must lie inside it; ``polygon``: a polygon slider,
        whose support points, at the mean radius :meth:`ring` ``(c)``, must lie inside its
        outline (:func:`polygon_supports`); ``a`` and ``b`` are then not used)."""

        def need(name: str, v: Any, ok: bool, why: str) -> None:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok:
                raise SettingsError(f"invalid mujoco setting {name} = {v!r}: {why}")

        need("ring_scale", self.ring_scale, self.ring_scale > 0, "must be > 0")
        r = self.ring(c)
        need("ring_radius", r, r > 0, "must be > 0")
        inner = radius if radius is not None else 0.5 * min(a, b)
        if polygon is None and r + self.support_radius > inner:
            raise SettingsError(
                f"invalid mujoco setting ring_radius = {r:.4g} m: the support ring must lie inside the slider"
            )
        if not isinstance(self.n_support, int) or isinstance(self.n_support, bool) or not 3 <= self.n_support <= 64:
            raise SettingsError(f"invalid mujoco setting n_support = {self.n_support!r}: must be an integer in [3, 64]")
        need("support_radius", self.support_radius, 0 < self.support_radius <= 0.01, "must be in (0, 0.01] m")
        need("slider_height", self.slider_height, 0.005 <= self.slider_height <= 0.5, "must be in [0.005, 0.5] m")
        if self.mu_p is not None:  # 0: frictionless contact (model §14)
            need("mu_p", self.mu_p, 0 <= self.mu_p <= 1, "must be in [0, 1]")
        if self.mu_g is not None:
            need("mu_g", self.mu_g, 0 < self.mu_g <= 1, "must be in (0, 1]")
        need("pusher_mass", self.pusher_mass, 0.001 <= self.pusher_mass <= 10, "must be in [0.001, 10] kg")
        need("hinge_inertia", self.hinge_inertia, 1e-7 <= self.hinge_inertia <= 1.0, "must be in [1e-7, 1] kg m^2")
        need("timestep", self.timestep, 1e-5 <= self.timestep <= 0.005, "must be in [1e-5, 5e-3] s")
        need("servo_omega", self.servo_omega, self.servo_omega > 0, "must be > 0")
        need(
            "servo_omega",
            self.servo_omega,
            self.servo_omega * self.timestep <= SERVO_BOUND,
            f"omega_n * timestep = {self.servo_omega * self.timestep:.3g} violates the stability bound {SERVO_BOUND}",
        )
        need("servo_zeta", self.servo_zeta, 0.1 <= self.servo_zeta <= 3, "must be in [0.1, 3]")
        need("max_lead", self.max_lead, self.max_lead > 0, "must be > 0")
        need("tip_radius", self.tip_radius, 0.0005 <= self.tip_radius <= 0.02, "must be in [0.5, 20] mm")
        need("tip_height", self.tip_height, 0 < self.tip_height < self.slider_height, "must lie within the slider's height")
        need("impratio", self.impratio, self.impratio >= 1, "must be >= 1")
        if not isinstance(self.noslip_iterations, int) or not 0 <= self.noslip_iterations <= 100:
            raise SettingsError(f"invalid mujoco setting noslip_iterations = {self.noslip_iterations!r}")
        if len(self.pose_noise_std) != 3:
            raise SettingsError("invalid mujoco setting pose_noise_std: must be 3 numbers [m, m, rad]")
        for v in self.pose_noise_std:
            need("pose_noise_std", v, v >= 0, "must be >= 0")
        need("latency", self.latency, 0 <= self.latency <= 1, "must be in [0, 1] s")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"invalid mujoco setting seed = {self.seed!r}: must be a non-negative integer")
        if self.support_layout not in SUPPORT_LAYOUTS:
            raise SettingsError(
                f"invalid mujoco setting support_layout = {self.support_layout!r}: choose from {', '.join(SUPPORT_LAYOUTS)}"
            )
        if (
            not isinstance(self.support_ring_n, int)
            or isinstance(self.support_ring_n, bool)
            or not 3 <= self.support_ring_n <= SUPPORT_MAX
        ):
            raise SettingsError(
                f"invalid mujoco setting support_ring_n = {self.support_ring_n!r}: must be an integer in [3, {SUPPORT_MAX}]"
            )
        if self.support_grid is not None:
            need("support_grid", self.support_grid, 0.001 <= self.support_grid <= 0.1, "must be in [0.001, 0.1] m")
        if polygon is not None:
            polygon_supports(polygon, r, self)

    def ring(self, c: float) -> float:
        """The support ring radius [m]."""
        return float(self.ring_radius) if self.ring_radius is not None else self.ring_scale * c


def quat_yaw(q: Sequence[float]) -> float:
    """Yaw of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


#: The polygon's support lattice by default: spacing ``sqrt(area / SUPPORT_GRID_POINTS)``,
#: refined until at least ``SUPPORT_GRID_MIN`` points lie inside the outline.
SUPPORT_GRID_POINTS = 60
SUPPORT_GRID_MIN = 40
#: Most support spheres a polygon may have (each is a contact pair with the table).
SUPPORT_MAX = 256


def polygon_second_moments(vertices: np.ndarray) -> tuple[float, float, float, float]:
    """``(area, ∫x² dA, ∫y² dA, ∫xy dA)`` of a simple counter-clockwise polygon about its
    frame's origin (the shoelace sums over the boundary's edges, ``w_i = x_i y_{i+1} -
    x_{i+1} y_i``: ``∫x² = Σ w_i (x_i² + x_i x_{i+1} + x_{i+1}²) / 12``, the same in y, and
    ``∫xy = Σ w_i (x_i y_{i+1} + 2 x_i y_i + 2 x_{i+1} y_{i+1} + x_{i+1} y_i) / 24``)."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    w = x * yn - xn * y
    area = float(w.sum() / 2)
    sxx = float((w * (x * x + x * xn + xn * xn)).sum() / 12)
    syy = float((w * (y * y + y * yn + yn * yn)).sum() / 12)
    sxy = float((w * (x * yn + 2 * x * y + 2 * xn * yn + xn * y)).sum() / 24)
    return area, sxx, syy, sxy


def polygon_inertia(slider: Slider, height: float) -> np.ndarray:
    """The 3x3 inertia tensor [kg m²] about the centre of mass (the body frame's origin) of
    a uniform prism of height ``height`` over a polygon slider's outline and of its mass:
    ``I_xx = m/A ∫y² dA + m h²/12``, ``I_yy = m/A ∫x² dA + m h²/12``,
    ``I_zz = m/A ∫(x² + y²) dA``, ``I_xy = -m/A ∫xy dA`` (zero for an outline symmetric about
    an axis through the centre of mass, as the T's), ``I_xz = I_yz = 0``. A centre of mass
    given away from the area centroid is taken as is (the moments are about it)."""
    m = float(slider.params["mass"])
    area, sxx, syy, sxy = polygon_second_moments(np.asarray(slider.vertices))
    k = m / area
    hz = m * height**2 / 12
    return np.array([[k * syy + hz, -k * sxy, 0.0], [-k * sxy, k * sxx + hz, 0.0], [0.0, 0.0, k * (sxx + syy)]])


def _lattice_inside(slider: Slider, spacing: float, offset: np.ndarray, margin: float) -> np.ndarray:
    """The points of a square lattice (spacing ``spacing``, symmetric about the bounding box's
    centre, shifted by ``offset``) whose distance inside the outline exceeds ``margin``."""
    v = np.asarray(slider.vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2 + offset
    axes = []
    for i in range(2):
        n = max(1, math.ceil((hi[i] - lo[i]) / spacing) + 1)
        axes.append(centre[i] + (np.arange(n) - (n - 1) / 2) * spacing)
    pts = [(x, y) for y in axes[1] for x in axes[0] if slider.locate([float(x), float(y)])[1] < -margin]
    return np.array(pts, dtype=float).reshape(-1, 2)


def _scaled_inside(slider: Slider, pts: np.ndarray, mean_radius: float, what: str) -> np.ndarray:
    """``pts`` shifted so that their centroid is the origin (the centre of mass), scaled
    radially so that ``mean |r_i| = mean_radius``, and checked to lie inside the outline."""
    pts = pts - pts.mean(axis=0)
    pts = pts * (mean_radius / float(np.hypot(pts[:, 0], pts[:, 1]).mean()))
    for q in pts:
        if slider.locate([float(q[0]), float(q[1])])[1] >= 0.0:
            raise SettingsError(
                f"invalid mujoco setting ring_radius = {mean_radius:.4g} m: the polygon's support {what}, at this "
                f"mean radius, leaves the outline (at {q[0]:.4g}, {q[1]:.4g} m); the support points must lie "
                "inside the slider"
            )
    return pts


def _unit(a: np.ndarray) -> np.ndarray:
    return np.column_stack([np.cos(a), np.sin(a)])


def _balanced_angles(th: np.ndarray, n: int, cell: float) -> np.ndarray | None:
    """``n`` angles on the allowed samples ``th`` (a regular sampling of the circle, cells
    ``cell`` wide, where it lies inside the outline) whose unit vectors average to zero, or
    ``None`` (no balance found):

    1. the density ``exp(lambda . u)`` over the samples with zero mean direction (Newton on
       the convex log-partition; none when the arcs lie on one side of the centre);
    2. its ``n`` quantiles, counted from the direction of ``-lambda`` (an outline's mirror axis
       through the centre of mass, if it has one: the quantiles are then mirror-symmetric);
    3. the quantiles' remaining imbalance removed by moving them along the circle within their
       own arcs: Gauss-Newton on the two centroid equations, least squares in the angles,
       points that reach an arc's end held there (an active set)."""
    u = _unit(th)

    def log_partition(lam: np.ndarray) -> float:
        z = u @ lam
        return float(z.max() + math.log(float(np.exp(z - z.max()).sum())))

    lam = np.zeros(2)
    for _ in range(100):
        z = u @ lam
        w = np.exp(z - z.max())
        w /= w.sum()
        g = w @ u
        if math.hypot(*g) < 1e-12:
            break
        cov = (u * w[:, None]).T @ u - np.outer(g, g)
        step = np.linalg.lstsq(cov, g, rcond=None)[0]
        f0, t = log_partition(lam), 1.0
        while t > 1e-6 and log_partition(lam - t * step) > f0 - 0.25 * t * float(g @ step):
            t /= 2
        lam = lam - t * step
    else:
        return None  # the arcs lie on one side of the centre: no balanced density
    # Angles from the start direction, in [0, 2 pi); the arcs are the runs of adjacent samples.
    start = math.atan2(-lam[1], -lam[0]) if math.hypot(*lam) > 1e-9 else 0.0
    phi = (th - start) % (2 * np.pi)
    order = np.argsort(phi, kind="stable")
    phi, w = phi[order], w[order]
    breaks = np.nonzero(np.diff(phi) > 1.5 * cell)[0] + 1
    run = np.zeros(len(phi), dtype=int)
    run[breaks] = 1
    run = np.cumsum(run)
    lo = np.array([phi[run == k][0] for k in range(run[-1] + 1)])
    hi = np.array([phi[run == k][-1] for k in range(run[-1] + 1)])
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    idx = np.minimum(np.searchsorted(cdf, (np.arange(n) + 0.5) / n), len(phi) - 1)
    a, arc = phi[idx].copy(), run[idx]
    free = np.ones(n, dtype=bool)
    for _ in range(100):
        g = _unit(a + start).mean(axis=0)
        if math.hypot(*g) < 1e-15:
            break
        jac = np.vstack([-np.sin(a + start), np.cos(a + start)])[:, free] / n  # d mean / d a_i
        if jac.shape[1] < 2 or abs(np.linalg.det(jac @ jac.T)) < 1e-30:
            return None
        a[free] -= jac.T @ np.linalg.solve(jac @ jac.T, g)
        out = free & ((a < lo[arc]) | (a > hi[arc]))
        a = np.clip(a, lo[arc], hi[arc])
        free &= ~out
    return a + start if math.hypot(*_unit(a + start).mean(axis=0)) < 1e-12 else None


def polygon_ring_supports(
    slider: Slider, radius: float, n: int, *, support_radius: float = 0.002, samples: int = 2048
) -> np.ndarray:
    """``n`` support points (body frame, ``(n, 2)``) on the circle of ``radius`` about the
    centre of mass, where it lies more than ``support_radius`` inside the outline (its arcs
    inside the slider, sampled at ``samples`` angles), spread along those arcs so that their
    centroid is the centre of mass (:func:`_balanced_angles`; mirror-symmetric when the
    outline is, as the T). A last rounding-level shift and rescale (:func:`_scaled_inside`)
    makes the centroid and the mean radius exact and checks that every point lies inside.

    Raises :class:`pushpy.SettingsError` when the circle misses the outline, or when the
    spheres cannot be balanced inside it (its arcs inside lie on one side of the centre of
    mass, or too few spheres for them)."""
    th = 2 * np.pi * (np.arange(samples) + 0.5) / samples
    ok = [slider.locate([radius * math.cos(a), radius * math.sin(a)])[1] < -support_radius for a in th]
    th = th[np.asarray(ok, dtype=bool)]
    if len(th) < n:
        raise SettingsError(
            f"invalid mujoco setting ring_radius = {radius:.4g} m: the support ring must lie inside the slider "
            "(the circle of this radius about the centre of mass misses the polygon)"
        )
    a = _balanced_angles(th, n, 2 * np.pi / samples)
    if a is None:
        raise SettingsError(
            f"invalid mujoco setting ring_radius = {radius:.4g} m: {n} spheres on the polygon's support ring cannot "
            "carry equal loads about the centre of mass inside the slider (its arcs inside lie on one side of it, "
            "or too few spheres: support_ring_n); or try support_layout = 'grid'"
        )
    return _scaled_inside(slider, radius * _unit(a), radius, "ring")


def polygon_grid_supports(
    slider: Slider, mean_radius: float, *, spacing: float | None = None, support_radius: float = 0.002
) -> np.ndarray:
    """The support points (body frame, ``(n, 2)``) of a square lattice over a polygon slider:
    spacing ``spacing`` (``None``: ``sqrt(area / 60)``, refined by 10 % steps until at least 40
    points fit), the points more than ``support_radius`` inside the outline, the lattice
    re-selected around the shift of their centroid (a few times), then shifted so that their
    centroid is the centre of mass and scaled radially about it so that ``mean |r_i| =
    mean_radius`` (:func:`_scaled_inside`).

    Raises :class:`pushpy.SettingsError` when fewer than 3 or more than
    ``SUPPORT_MAX`` points fit, or when a shifted and scaled point leaves the outline (a
    ``ring_scale`` or ``ring_radius`` beyond what the outline can carry)."""
    if spacing is None:
        h = math.sqrt(float(slider.area) / SUPPORT_GRID_POINTS)
        for _ in range(20):
            if len(_lattice_inside(slider, h, np.zeros(2), support_radius)) >= SUPPORT_GRID_MIN:
                break
            h *= 0.9
    else:
        h = float(spacing)
    offset = np.zeros(2)
    pts = _lattice_inside(slider, h, offset, support_radius)
    for _ in range(4):
        if len(pts) < 3:
            break
        g = pts.mean(axis=0)
        if math.hypot(*g) <= 1e-3 * h:
            break
        offset = offset - g
        pts = _lattice_inside(slider, h, offset, support_radius)
    if not 3 <= len(pts) <= SUPPORT_MAX:
        raise SettingsError(
            f"invalid mujoco setting support_grid = {h:.4g} m: {len(pts)} support points fit inside the polygon "
            f"(need 3 to {SUPPORT_MAX})"
        )
    return _scaled_inside(slider, pts, mean_radius, "grid")


def polygon_supports(slider: Slider, mean_radius: float, settings: MujocoSettings) -> np.ndarray:
    """A polygon slider's support points (body frame, ``(n, 2)``, centroid at the centre of
    mass, ``mean |r_i| = mean_radius``) in the layout ``settings.support_layout``:
    :func:`polygon_ring_supports` (``support_ring_n`` points) or :func:`polygon_grid_supports`
    (spacing ``support_grid``). Raises :class:`pushpy.SettingsError` (see those)."""
    if not (math.isfinite(mean_radius) and mean_radius > 0):
        raise SettingsError(f"invalid mujoco setting ring_radius = {mean_radius!r}: must be > 0")
    if settings.support_layout == "grid":
        return polygon_grid_supports(
            slider, mean_radius, spacing=settings.support_grid, support_radius=settings.support_radius
        )
    return polygon_ring_supports(slider, mean_radius, settings.support_ring_n, support_radius=settings.support_radius)


class MujocoPlant:
    """The MuJoCo scene of model §10 behind the plant protocol of :class:`pushpy.Sim`.

    Args:
        pusher: ``"point"`` or ``"line"``.
        slider_pose: start pose ``(x, y, theta)`` of the slider.
        pusher_pose: start pose ``(x, y, theta)`` of the pusher's reference point.
        slider: the slider's parameters (:class:`pushpy.Slider`): the square (default), a
            rectangle, the disk or a polygon (``Slider.tee()``, ``Slider.polygon(...)``); its
            ``pressure_scale`` is ignored (a pressure mismatch is a ring radius, or a polygon's
            support points' mean radius, here); a polygon's explicit ``c`` is kept.
        mu_p: pusher-slider friction (``settings.mu_p`` overrides it).
        line_width: distance of the line pusher's two tips [m]; below ``b``, or a polygon's
            pushed face's length.
        settings: a :class:`MujocoSettings` or a dict of its fields.
        track_points: optional ``(k, 2)`` path drawn in the scene (video only).
    """

    name = "mujoco"

    @property
    def timestep(self) -> float:
        """MuJoCo advances by whole steps of this length [s]; the runner puts the instants it
        splits a control period at (camera frames, model §13) on this grid."""
        return self.settings.timestep

    def __init__(
        self, pusher: str, slider_pose: Sequence[float], pusher_pose: Sequence[float], *, slider: Slider | None = None,
        mu_p: float = 0.3, line_width: float = 0.03, settings: MujocoSettings | Mapping[str, Any] | None = None,
        track_points: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        mujoco = require("mujoco", "mujoco", "the MuJoCo plant")

        if pusher not in ("point", "line"):
            raise SettingsError(f"unknown pusher {pusher!r} (choose from point, line)")
        self.settings = settings if isinstance(settings, MujocoSettings) else MujocoSettings.from_mapping(settings)
        slider = slider or Slider()
        params = slider.params
        self.shape = str(params["shape"])
        if self.shape == "disk" and pusher != "point":
            raise SettingsError("the disk takes the point pusher only")
        self.a, self.b = float(params["a"]), float(params["b"])
        self.radius = float(params["radius"])
        self.mass, self.gravity = float(params["mass"]), float(params["gravity"])
        #: A polygon's convex pieces (body frame), one mesh geom each; empty otherwise.
        self.pieces: list[np.ndarray] = []
        if self.shape == "polygon":
            # The same outline, face and explicit c (if any), under uniform pressure; the
            # pieces are the given slider's (a union's pieces as given).
            uniform = Slider(**{**dict(params), "pressure_scale": 1.0})
            self.pieces = [np.asarray(pc, dtype=float) for pc in slider.pieces]
        else:
            uniform = Slider(
                shape=self.shape,
                a=self.a,
                b=self.b,
                radius=self.radius,
                mass=self.mass,
                gravity=self.gravity,
                mu_g=params["mu_g"],
            )
        self.slider = uniform
        self.c = float(uniform.c)
        self.f_max, self.m_max = float(uniform.f_max), float(uniform.m_max)
        polygon = uniform if self.shape == "polygon" else None
        self.settings.validate(self.c, self.a, self.b, radius=self.radius if self.shape == "disk" else None, polygon=polygon)
        if polygon is not None:
            face_length = float(polygon.faces()[int(polygon.face or 0)]["length"])
            if not 0 < line_width < face_length:
                raise SettingsError(
                    f"invalid line_width = {line_width!r}: must be in (0, {face_length:.4g}), the pushed face's length"
                )
        elif not 0 < line_width < self.b:
            raise SettingsError(f"invalid line_width = {line_width!r}: must be in (0, b)")
        #: The support spheres' centres (body frame, ``(n, 2)``): the ring, or a polygon's
        #: (:func:`polygon_supports`).
        self.support_points = self._support_points()
        self.pusher_kind = pusher
        self.line_width = float(line_width)
        self.mu_p = float(self.settings.mu_p if self.settings.mu_p is not None else mu_p)
        self.mu_g = float(self.settings.mu_g if self.settings.mu_g is not None else params["mu_g"])
        self.tip_radius = self.settings.tip_radius
        for what, pose in (("slider_pose", slider_pose), ("pusher_pose", pusher_pose)):
            if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
                raise SettingsError(f"{what} must be 3 finite numbers, got {pose!r}")
        self.xml = self._xml(track_points)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        self._rng = np.random.default_rng(self.settings.seed)
        self._queue: deque[tuple[float, np.ndarray]] = deque()
        self._active = np.zeros(3)
        self.time = 0.0
        self._recorder: _VideoRecorder | None = None
        self._joint = {n: self.model.joint(n) for n in self._joint_names()}
        self._slider_qadr = int(self.model.joint("slider").qposadr[0])
        self._slider_dadr = int(self.model.joint("slider").dofadr[0])
        self._pusher_q = [int(self._joint[n].qposadr[0]) for n in self._joint_names()]
        self._pusher_d = [int(self._joint[n].dofadr[0]) for n in self._joint_names()]
        kp, kv = self.gains()
        self._lead_gain = [kv[i] / kp[i] for i in range(len(kp))]
        self._tip_ids = [self.model.geom(f"tip{k}").id for k in range(self.n_tips)]
        self._slider_geom_ids = {self.model.geom(n).id for n in self.slider_geoms}
        self._box_id = self.model.geom(self.slider_geoms[0]).id
        self.place(slider_pose, pusher_pose)

    # ---- scene ----

    @property
    def n_tips(self) -> int:
        return 1 if self.pusher_kind == "point" else 2

    @property
    def slider_geoms(self) -> list[str]:
        """Names of the slider's geoms: ``slider_box`` (the box or the cylinder), or a
        polygon's ``slider_piece{k}``, one per convex piece."""
        if self.shape == "polygon":
            return [f"slider_piece{k}" for k in range(len(self.pieces))]
        return ["slider_box"]

    def _support_points(self) -> np.ndarray:
        s = self.settings
        r = s.ring(self.c)
        if self.shape == "polygon":
            return polygon_supports(self.slider, r, s)
        ang = 2 * np.pi * np.arange(s.n_support) / s.n_support
        return np.column_stack([r * np.cos(ang), r * np.sin(ang)])

    def inertia(self) -> np.ndarray:
        """The slider's 3x3 inertia tensor about its centre of mass, body frame [kg m²]."""
        h, m = self.settings.slider_height, self.mass
        if self.shape == "polygon":
            return polygon_inertia(self.slider, h)
        if self.shape == "disk":
            r = self.radius
            return np.diag([m * (3 * r**2 + h**2) / 12, m * (3 * r**2 + h**2) / 12, m * r**2 / 2])
        return np.diag([m * (self.b**2 + h**2) / 12, m * (self.a**2 + h**2) / 12, m * (self.a**2 + self.b**2) / 12])

    def _joint_names(self) -> list[str]:
        return ["pusher_x", "pusher_y"] + (["pusher_theta"] if self.pusher_kind == "line" else [])

    def _pusher_inertia(self) -> float:
        return self.settings.hinge_inertia

    def gains(self) -> tuple[list[float], list[float]]:
        """Servo gains ``(kp, kv)`` per pusher joint."""
        s = self.settings
        m = [s.pusher_mass, s.pusher_mass] + ([self._pusher_inertia()] if self.pusher_kind == "line" else [])
        return [mi * s.servo_omega**2 for mi in m], [2 * s.servo_zeta * mi * s.servo_omega for mi in m]

    def _xml(self, track_points: np.ndarray | None) -> str:
        s = self.settings
        h = s.slider_height
        r_ring = s.ring(self.c)
        z0 = h / 2 + s.support_radius  # slider body height: spheres' centres at its bottom face
        m = self.mass
        meshes = ""
        if self.shape == "polygon":
            # Full precision (the inertia and the grid's mean radius are checked to 1e-9).
            inertia = polygon_inertia(self.slider, h)
            ixx, iyy, izz, ixy = inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1]
            if abs(ixy) <= 1e-12 * izz:
                inertial = f'diaginertia="{ixx:.17g} {iyy:.17g} {izz:.17g}"'
            else:
                inertial = f'fullinertia="{ixx:.17g} {iyy:.17g} {izz:.17g} {ixy:.17g} 0 0"'
            # Each piece a prism: its vertices at the bottom and at the top face (MuJoCo takes
            # the convex hull, recentres the mesh and offsets the geom to keep it in place).
            meshes = "".join(
                f'\n    <mesh name="slider_piece{k}" vertex="'
                + "  ".join(f"{x:.17g} {y:.17g} {z:.17g}" for z in (-h / 2, h / 2) for x, y in piece)
                + '"/>'
                for k, piece in enumerate(self.pieces)
            )
            slider_geoms = "\n".join(
                f'      <geom name="{g}" type="mesh" mesh="{g}" mass="0" rgba="0.95 0.75 0.2 1"/>' for g in self.slider_geoms
            )
            supports = "\n".join(
                f'      <geom name="support{k}" type="sphere" size="{s.support_radius}" mass="0" rgba="0.2 0.2 0.2 1" '
                f'pos="{x:.17g} {y:.17g} {-h / 2:.9g}"/>'
                for k, (x, y) in enumerate(self.support_points)
            )
        else:
            if self.shape == "disk":
                r = self.radius
                ixx = iyy = m * (3 * r**2 + h**2) / 12
                izz = m * r**2 / 2
                body = f'type="cylinder" size="{r} {h / 2}"'
            else:
                ixx, iyy, izz = m * (self.b**2 + h**2) / 12, m * (self.a**2 + h**2) / 12, m * (self.a**2 + self.b**2) / 12
                body = f'type="box" size="{self.a / 2} {self.b / 2} {h / 2}"'
            inertial = f'diaginertia="{ixx:.9g} {iyy:.9g} {izz:.9g}"'
            slider_geoms = f'      <geom name="slider_box" {body} mass="0" rgba="0.95 0.75 0.2 1"/>'
            supports = "\n".join(
                f'      <geom name="support{k}" type="sphere" size="{s.support_radius}" mass="0" rgba="0.2 0.2 0.2 1" '
                f'pos="{r_ring * math.cos(2 * math.pi * k / s.n_support):.9g} '
                f'{r_ring * math.sin(2 * math.pi * k / s.n_support):.9g} {-h / 2:.9g}"/>'
                for k in range(s.n_support)
            )
        tip_z = s.support_radius + s.tip_height  # world height of the tips
        offsets = [0.0] if self.pusher_kind == "point" else [-self.line_width / 2, self.line_width / 2]
        tips = "\n".join(
            f'      <geom name="tip{k}" type="sphere" size="{s.tip_radius}" pos="0 {o:.9g} 0" mass="0" '
            'rgba="0.85 0.2 0.1 1"/>'
            for k, o in enumerate(offsets)
        )
        bar = ""
        if self.pusher_kind == "line":
            bar = (
                f'      <geom name="bar" type="box" size="{s.tip_radius * 0.6} {self.line_width / 2} {s.tip_radius * 0.6}" '
                f'pos="{-s.tip_radius:.9g} 0 0" mass="0" rgba="0.85 0.2 0.1 1" group="1"/>'
            )
        kp, kv = self.gains()
        names = self._joint_names()
        hinge = '      <joint name="pusher_theta" type="hinge" axis="0 0 1" damping="0"/>' if len(names) == 3 else ""
        actuators = "\n".join(
            f'    <position name="servo_{n}" joint="{n}" kp="{kp[i]:.9g}" kv="{kv[i]:.9g}" ctrllimited="false"/>'
            for i, n in enumerate(names)
        )
        mp = s.pusher_mass
        ip = self._pusher_inertia()
        fp = f"{self.mu_p} {self.mu_p} 0.005 0.0001 0.0001"
        pairs = "\n".join(
            f'    <pair geom1="tip{k}" geom2="{g}" condim="3" friction="{fp}"/>'
            for k in range(len(offsets))
            for g in self.slider_geoms
        )
        pairs += "\n" + "\n".join(
            f'    <pair geom1="support{k}" geom2="table" condim="3" friction="{self.mu_g} {self.mu_g} 0.005 0.0001 0.0001"/>'
            for k in range(len(self.support_points))
        )
        path = ""
        if track_points is not None and len(track_points) > 1:
            pts = np.asarray(track_points, dtype=float)
            segs = []
            for i in range(len(pts) - 1):
                (x0, y0), (x1, y1) = pts[i], pts[i + 1]
                segs.append(
                    f'    <geom type="capsule" fromto="{x0:.5f} {y0:.5f} 0.0005 {x1:.5f} {y1:.5f} 0.0005" size="0.0015" '
                    'rgba="0.1 0.4 0.9 0.6" contype="0" conaffinity="0" group="2"/>'
                )
            path = "\n".join(segs)
        return f"""<mujoco model="pushpy">
  <option timestep="{s.timestep}" integrator="implicitfast" cone="elliptic" impratio="{s.impratio}"
          noslip_iterations="{s.noslip_iterations}" solver="Newton" gravity="0 0 -{self.gravity}"/>
  <visual><global offwidth="1280" offheight="960"/></visual>
  <default><geom contype="0" conaffinity="0"/></default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.85 0.85 0.85" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>{meshes}
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="2 2 0.01" material="grid"/>
{path}
    <body name="slider" pos="0 0 {z0:.9g}">
      <freejoint name="slider"/>
      <inertial pos="0 0 0" mass="{m}" {inertial}/>
{slider_geoms}
{supports}
    </body>
    <body name="pusher" pos="0 0 {tip_z:.9g}">
      <joint name="pusher_x" type="slide" axis="1 0 0"/>
      <joint name="pusher_y" type="slide" axis="0 1 0"/>
{hinge}
      <inertial pos="0 0 0" mass="{mp}" diaginertia="{ip:.9g} {ip:.9g} {ip:.9g}"/>
{tips}
{bar}
    </body>
  </worldbody>
  <contact>
{pairs}
  </contact>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""

    # ---- state ----

    def place(self, slider_pose: Sequence[float], pusher_pose: Sequence[float]) -> None:
        """Puts the slider and pusher at the given poses at rest and resets the servo."""
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        x, y, th = (float(v) for v in slider_pose)
        qa = self._slider_qadr
        d.qpos[qa : qa + 3] = (x, y, self.settings.slider_height / 2 + self.settings.support_radius)
        d.qpos[qa + 3 : qa + 7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        for i, qi in enumerate(self._pusher_q):
            d.qpos[qi] = float(pusher_pose[i])
        self._ref = np.array([float(pusher_pose[i]) for i in range(len(self._pusher_q))])
        self._set_ctrl(np.zeros(3))
        mj.mj_forward(self.model, d)
        # Let the slider settle on its supports (the pusher holds still).
        for _ in range(50):
            mj.mj_step(self.model, d)
        d.time = 0.0
        self.time = 0.0
        self._queue.clear()
        self._active = np.zeros(3)

    def slider_pose(self) -> np.ndarray:
        qa = self._slider_qadr
        q = self.data.qpos
        return np.array([q[qa], q[qa + 1], quat_yaw(q[qa + 3 : qa + 7])])

    def pusher_pose(self) -> np.ndarray:
        q = self.data.qpos
        th = _wrap(q[self._pusher_q[2]]) if self.pusher_kind == "line" else 0.0
        return np.array([q[self._pusher_q[0]], q[self._pusher_q[1]], th])

    def tips(self) -> list[np.ndarray]:
        """World positions (x, y) of the tips' centres."""
        px, py, th = self.pusher_pose()
        offs = [0.0] if self.pusher_kind == "point" else [-self.line_width / 2, self.line_width / 2]
        return [np.array([px - math.sin(th) * o, py + math.cos(th) * o]) for o in offs]

    def _body(self, e: Sequence[float] | np.ndarray) -> tuple[float, float]:
        sx, sy, th = self.slider_pose()
        c, s = math.cos(th), math.sin(th)
        return c * (e[0] - sx) + s * (e[1] - sy), -s * (e[0] - sx) + c * (e[1] - sy)

    def gaps(self) -> list[float]:
        """Each tip's gap (negative: penetrating): to the face's line, ``-a/2 - r_tip - q.x``,
        to the disk, ``|q| - r - r_tip``, or to a polygon's whole outline grown by the tip's
        radius (``Slider.locate(q, r_tip)``)."""
        out = []
        for e in self.tips():
            qx, qy = self._body(e)
            if self.shape == "disk":
                out.append(math.hypot(qx, qy) - self.radius - self.tip_radius)
            elif self.shape == "polygon":
                out.append(float(self.slider.locate([qx, qy], self.tip_radius)[1]))
            else:
                out.append(-self.a / 2 - self.tip_radius - qx)
        return out

    def geometry(self) -> tuple[float, float]:
        """``(p, gap)`` from the true poses: the reference point's contact coordinate (body y,
        the disk's angle ``atan2(q.y, -q.x)``, or a polygon's ``s`` on its pushed face from
        ``Slider.locate``) and the smallest tip gap (as the built-in plant's ``gap`` and the
        controller's contact test, model §12)."""
        qx, qy = self._body(self.pusher_pose()[:2])
        if self.shape == "disk":
            p = math.atan2(qy, -qx)
        elif self.shape == "polygon":
            p = float(self.slider.locate([qx, qy], self.tip_radius)[0])
        else:
            p = qy
        return p, min(self.gaps())

    def truth(self) -> tuple[np.ndarray, np.ndarray, float]:
        """True slider pose, pusher pose and gap."""
        return self.slider_pose(), self.pusher_pose(), self.geometry()[1]

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Slider pose with the configured noise, and the pusher pose."""
        pose = self.slider_pose()
        sd = self.settings.pose_noise_std
        if any(v > 0 for v in sd):
            pose = pose + self._rng.normal(0.0, 1.0, 3) * np.asarray(sd)
            pose[2] = _wrap(pose[2])
        return pose, self.pusher_pose()

    def slider_velocity(self) -> np.ndarray:
        """Slider twist ``(vx, vy, omega)`` in the world."""
        da = self._slider_dadr
        v = self.data.qvel
        return np.array([v[da], v[da + 1], v[da + 5]])

    def contact_force(self) -> float:
        """Total normal force between pusher tips and slider (all its geoms) [N]."""
        mj, d = self._mj, self.data
        total = 0.0
        f6 = np.zeros(6)
        tips = set(self._tip_ids)
        for i in range(d.ncon):
            con = d.contact[i]
            if {con.geom1, con.geom2} & self._slider_geom_ids and ({con.geom1, con.geom2} & tips):
                mj.mj_contactForce(self.model, d, i, f6)
                total += float(f6[0])
        return total

    # ---- stepping ----

    def _set_ctrl(self, v: np.ndarray) -> None:
        n = len(self._pusher_q)
        for i in range(n):
            self.data.ctrl[i] = self._ref[i] + self._lead_gain[i] * v[i]

    def step(self, command: Sequence[float], duration: float) -> int:
        """Holds ``command = (vx, vy, omega)`` (world) for ``duration`` after the latency;
        returns the contact code after it (-1 separated, 0 stick, 1 slide left, 2 slide right)."""
        cmd = np.asarray(command, dtype=float)
        if cmd.shape != (3,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"command must be 3 finite numbers, got {command!r}")
        if not (math.isfinite(duration) and 0 <= duration <= 60):
            raise ValueError(f"duration must lie in [0, 60] s, got {duration!r}")
        self._queue.append((self.time + self.settings.latency, cmd))
        p0 = self.geometry()[0]
        dt = self.settings.timestep
        n = max(1, round(duration / dt))
        mj, d = self._mj, self.data
        lead = self.settings.max_lead
        nq = len(self._pusher_q)
        for _ in range(n):
            while self._queue and self._queue[0][0] <= self.time + 1e-12:
                self._active = self._queue.popleft()[1]
            v = self._active
            for i in range(nq):
                self._ref[i] += v[i] * dt
                q = d.qpos[self._pusher_q[i]]
                if abs(self._ref[i] - q) > lead:
                    self._ref[i] = q + math.copysign(lead, self._ref[i] - q)
            self._set_ctrl(v)
            mj.mj_step(self.model, d)
            self.time += dt
            if self._recorder is not None:
                self._recorder.maybe_capture(self)
        p1, gap = self.geometry()
        if gap > 5e-4 or self.contact_force() <= 1e-6:
            return -1
        pdot = (p1 - p0) / max(n * dt, 1e-12)
        if abs(pdot) < 5e-4:
            return 0
        return 1 if pdot > 0 else 2

    def push(self, dx: float, dy: float, dtheta: float) -> None:
        """An impulsive disturbance: the slider's pose jumps by ``(dx, dy, dtheta)`` (world)
        at rest, the pusher stays put; a resulting penetration is removed by moving the
        slider along its body x, away from the pusher."""
        for v in (dx, dy, dtheta):
            if not math.isfinite(v):
                raise ValueError("push offsets must be finite")
        x, y, th = self.slider_pose()
        th += dtheta
        x += dx
        y += dy
        qa, da = self._slider_qadr, self._slider_dadr
        d = self.data
        d.qpos[qa : qa + 2] = (x, y)
        d.qpos[qa + 3 : qa + 7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        d.qvel[da : da + 6] = 0.0
        p, gap = self.geometry()
        if gap < 0:
            # Along the contact's inward normal (body x on the square's face, a polygon's
            # pushed face's normal).
            if self.shape == "disk":
                n = (math.cos(p), -math.sin(p))
            elif self.shape == "polygon":
                fn = self.slider.frame(p)["n"]
                n = (float(fn[0]), float(fn[1]))
            else:
                n = (1.0, 0.0)
            c, s = math.cos(th), math.sin(th)
            d.qpos[qa] += (c * n[0] - s * n[1]) * -gap
            d.qpos[qa + 1] += (s * n[0] + c * n[1]) * -gap
        self._mj.mj_forward(self.model, d)

    # ---- video ----

    def record(
        self, path: str | os.PathLike[str], *, fps: int = 30, speedup: float = 4.0, size: tuple[int, int] = (640, 480)
    ) -> None:
        """Starts recording an MP4 of the run (offscreen rendering; ``MUJOCO_GL=egl`` works
        without a display): a frame every ``speedup / fps`` simulated seconds."""
        self._recorder = _VideoRecorder(self, Path(path), fps=fps, speedup=speedup, size=size)

    def close(self) -> Path | None:
        """Finishes the video, if any; returns its path."""
        rec, self._recorder = self._recorder, None
        return rec.finish() if rec is not None else None

    def abort_video(self) -> None:
        """Stops recording and removes the unfinished video, if any."""
        rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.abort()


class _VideoRecorder:
    """Renders frames offscreen and pipes them to ffmpeg; the file appears atomically."""

    def __init__(self, plant: MujocoPlant, path: Path, *, fps: int, speedup: float, size: tuple[int, int]) -> None:
        mujoco = require("mujoco", "mujoco", "the MuJoCo video")

        exe = ffmpeg_exe()
        if exe is None:
            raise MissingExtraError(
                "--video needs ffmpeg: the 'mujoco' extra brings one (pip install 'pushpy[mujoco]'), "
                "or apt-get install ffmpeg"
            )
        if not (fps > 0 and speedup > 0):
            raise ValueError("fps and speedup must be > 0")
        self.path = path
        self.interval = speedup / fps
        self.next_t = 0.0
        self.w, self.h = size
        self.renderer = mujoco.Renderer(plant.model, self.h, self.w)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 0.55
        self.camera.elevation = -60.0
        self.camera.azimuth = 90.0
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mp4", dir=path.parent)
        os.close(fd)
        self.tmp = Path(tmp)
        self.proc = subprocess.Popen(
            [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.w}x{self.h}", "-r",
             str(fps), "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart",
             str(self.tmp)],
            stdin=subprocess.PIPE,
        )  # fmt: skip
        self.frames = 0

    def maybe_capture(self, plant: MujocoPlant) -> None:
        if plant.time + 1e-9 < self.next_t:
            return
        self.next_t += self.interval
        sx, sy, _ = plant.slider_pose()
        self.camera.lookat[:] = (sx, sy, 0.0)
        self.renderer.update_scene(plant.data, self.camera)
        frame = self.renderer.render()
        assert self.proc.stdin is not None
        self.proc.stdin.write(np.ascontiguousarray(frame).tobytes())
        self.frames += 1

    def abort(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.renderer.close()
        self.tmp.unlink(missing_ok=True)

    def finish(self) -> Path:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        code = self.proc.wait()
        self.renderer.close()
        if code != 0 or self.frames == 0:
            self.tmp.unlink(missing_ok=True)
            raise RuntimeError(f"ffmpeg failed (exit {code}, {self.frames} frames)")
        os.chmod(self.tmp, 0o644)
        os.replace(self.tmp, self.path)
        return self.path


def start_poses(
    pusher: str,
    x0: Sequence[float],
    *,
    a: float = 0.09,
    gap: float = 0.02,
    tip_radius: float = 0.005,
    slider: Slider | None = None,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Slider pose ``x0[:3]`` and the pusher's reference point ``gap`` outside the boundary
    point at contact coordinate ``x0[3]`` (bar flush): behind the face at ``p`` (a square of
    side ``a``), along the disk's normal at ``phi`` (``slider`` a disk), or along a polygon's
    pushed face's normal at ``s`` (``slider`` a polygon; the pusher's heading is then the
    slider's plus ``slider.face_angle``, so that a bar, the pusher frame's ``y``, lies along the
    face's tangent ``d`` as the robot layer expects)."""
    x, y, th, p = (float(v) for v in x0)
    th_p = th
    if slider is not None and slider.shape in ("disk", "polygon"):
        fr = slider.frame(p)
        off = tip_radius + gap
        bx, by = fr["r"][0] - fr["n"][0] * off, fr["r"][1] - fr["n"][1] * off
        if slider.shape == "polygon":
            th_p = th + slider.face_angle
    else:
        bx, by = -a / 2 - tip_radius - gap, p
    c, s = math.cos(th), math.sin(th)
    return (x, y, th), (x + c * bx - s * by, y + s * bx + c * by, th_p)


# ---------------------------------------------------------------------------------------
# Calibration: measurements of the scene (tests/test_mujoco.py compares them with model §1)


def _free_slider(settings: MujocoSettings | Mapping[str, Any] | None = None, slider: Slider | None = None) -> MujocoPlant:
    """A plant whose pusher is parked far from the slider (default: the square)."""
    return MujocoPlant("point", (0.0, 0.0, 0.0), (-0.5, 0.0, 0.0), slider=slider, settings=settings)


def breakaway(
    kind: str, *, direction: float = 0.0, settings: MujocoSettings | Mapping[str, Any] | None = None,
    ramp: float = 0.05, speed: float = 1e-3, slider: Slider | None = None,
) -> float:  # fmt: skip
    """The load at which the slider (default: the square) starts to slip, over ``f_max``
    (``kind="force"``, a horizontal force at the centre of mass at angle ``direction``) or over
    ``m_max`` (``"moment"``, a pure torque): a ramp from 0.8 of the nominal value rising by
    ``ramp`` of it per second, until the slider moves at ``speed`` [m/s] (the moment's speed
    at radius ``c``)."""
    pl = _free_slider(settings, slider)
    mj, d = pl._mj, pl.data
    bid = pl.model.body("slider").id
    full = pl.f_max if kind == "force" else pl.m_max
    t = 0.0
    while t < 10.0:
        val = (0.8 + ramp * t) * full
        d.xfrc_applied[bid][:] = 0.0
        if kind == "force":
            d.xfrc_applied[bid][0] = val * math.cos(direction)
            d.xfrc_applied[bid][1] = val * math.sin(direction)
        elif kind == "moment":
            d.xfrc_applied[bid][5] = val
        else:
            raise ValueError(f"unknown kind {kind!r} (force or moment)")
        mj.mj_step(pl.model, d)
        t += pl.settings.timestep
        v = pl.slider_velocity()
        moving = math.hypot(v[0], v[1]) if kind == "force" else abs(v[2]) * pl.c
        if moving > speed:
            return val / full
    return math.inf


def creep(
    fraction: float = 0.5, *, settings: MujocoSettings | Mapping[str, Any] | None = None, seconds: float = 1.0,
    slider: Slider | None = None,
) -> float:  # fmt: skip
    """Slider speed [m/s] under a constant force of ``fraction * f_max`` along x (after 0.5 s to
    settle); ``slider`` as for :func:`breakaway`."""
    pl = _free_slider(settings, slider)
    mj, d = pl._mj, pl.data
    bid = pl.model.body("slider").id
    d.xfrc_applied[bid][0] = fraction * pl.f_max
    for _ in range(int(0.5 / pl.settings.timestep)):
        mj.mj_step(pl.model, d)
    x0 = pl.slider_pose()[:2].copy()
    n = int(seconds / pl.settings.timestep)
    for _ in range(n):
        mj.mj_step(pl.model, d)
    return float(np.hypot(*(pl.slider_pose()[:2] - x0)) / (n * pl.settings.timestep))


def servo_lag(
    pusher: str = "point", *, speed: float = 0.05, seconds: float = 1.0, push: bool = True,
    settings: MujocoSettings | Mapping[str, Any] | None = None,
) -> dict[str, float]:  # fmt: skip
    """A straight push at ``speed`` along the slider's body x (``push=False``: in free space):
    the pusher's steady position lag behind the integral of its command [m], its velocity
    error [m/s], the mean pusher-slider normal force [N] and the tip penetration [m], over
    the second half of the run."""
    gap = 0.0 if push else 0.3
    ms = settings if isinstance(settings, MujocoSettings) else MujocoSettings.from_mapping(settings)
    s_pose, p_pose = start_poses(pusher, (0.0, 0.0, 0.0, 0.0), gap=gap, tip_radius=ms.tip_radius)
    pl = MujocoPlant(pusher, s_pose, p_pose, settings=ms)
    period = 0.004
    ref = np.array(p_pose[:2], dtype=float)
    lags, verr, forces, pens = [], [], [], []
    n = int(seconds / period)
    for k in range(n):
        pl.step((speed, 0.0, 0.0), period)
        ref[0] += speed * period
        if k >= n // 2:
            pos = pl.pusher_pose()[:2]
            lags.append(ref[0] - pos[0])
            vel = pl.data.qvel[pl._pusher_d[0]]
            verr.append(abs(vel - speed))
            forces.append(pl.contact_force())
            pens.append(max(0.0, -pl.geometry()[1]))
    return {
        "lag_m": float(np.mean(lags)),
        "velocity_error_mps": float(np.mean(verr)),
        "normal_force_n": float(np.mean(forces)),
        "penetration_m": float(np.max(pens)),
    }
