"""A polygon slider's support spheres and inertia (model §10, §14): where the spheres that
carry the slider sit inside its outline, and the uniform prism's inertia tensor."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from pushpy._native import SettingsError, Slider

#: A polygon's support layouts (``MujocoSettings.support_layout``, package docs).
SUPPORT_LAYOUTS = ("ring", "grid")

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


class SupportLayout(Protocol):
    """The fields of :class:`~pushpy.mujoco_plant.MujocoSettings` that place the supports."""

    @property
    def support_layout(self) -> str: ...
    @property
    def support_ring_n(self) -> int: ...
    @property
    def support_grid(self) -> float | None: ...
    @property
    def support_radius(self) -> float: ...


def polygon_supports(slider: Slider, mean_radius: float, settings: SupportLayout) -> np.ndarray:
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
