"""Goal poses: a planner of pushes for a polygon slider and a round pusher without friction at
the finger (model §15).

Without friction the finger pushes along the face's normal only, and a push at a fixed point
of a face moves the slider on a circular arc (the ellipsoidal limit surface of model §2, with
``c`` its length): the slider's twist per unit of the finger's normal travel ``u`` is, in the
slider's frame about the centre of the limit surface,

    v = lam * n,   omega = lam * (r x n) / c^2,   lam = 1 / (1 + (r x n)^2 / c^2),

with ``n`` the face's inward normal and ``r`` the contact point. Every face is a "gear" of a
car whose steering is the contact point, so a goal pose is reached by a short sequence of
pushes: which face, where on it, how far. The planner searches sequences of two pushes
(every sampled contact and length, scored against the poses one arc away from the goal),
refines the best few continuously (Gauss-Newton on the contact points and lengths), and
plans the finger's transit around the slider between faces (shortest path on the visibility
graph of the outline grown by the finger's radius and a margin). It runs again at every
control step, warm from its last choice (a hysteresis keeps it), so a push that went wrong,
a slip or a disturbance is answered by the next plan.

:class:`GoalPusher` turns the plans into the finger's reference at the next sample (position
and velocity); an adapter turns those into its robot's command (``pushpy.pusht`` for the
Push-T benchmark, a velocity for the built-in plant).

Units are the caller's (metres or pixels); poses are ``(x, y, theta)`` of the outline's frame
(the origin of its vertices), as a camera or a simulator reports them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np

from pushpy._native import GoalPlanner, PlanError, SettingsError

#: A point, a pose or a list of numbers, as a sequence or an array.
Vec = Sequence[float] | np.ndarray
#: A list of points, as nested sequences or an array.
Points = Sequence[Sequence[float]] | np.ndarray

__all__ = [
    "BACKENDS",
    "GoalPusher",
    "Plan",
    "PlanError",
    "PushGeometry",
    "Reference",
    "RustGoalPusher",
    "Settings",
    "face_changes",
    "make_pusher",
]

#: The planner's implementations: this module's NumPy one, and pushcore's (``pushcore::goal``).
BACKENDS = ("python", "rust")
#: The planner every entry point runs unless told otherwise: the Rust core's (``pushcore::goal``,
#: the one behind ``Robot`` and ``Sim``), which plans as the NumPy one does at a fraction of its
#: compute (docs/goals.md).
DEFAULT_BACKEND = "rust"


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _rot(theta: np.ndarray | float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def advance(q: np.ndarray, xi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Poses ``q`` (..., 3) moved by the constant body twist ``xi`` (..., 3) for ``u`` (...)."""
    th = q[..., 2]
    w = xi[..., 2] * u
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    a = np.where(small, 1.0 - w * w / 6.0, np.sin(ws) / ws)  # sin(w) / w
    b = np.where(small, w / 2.0, (1.0 - np.cos(ws)) / ws)  # (1 - cos(w)) / w
    dx = (a * xi[..., 0] - b * xi[..., 1]) * u
    dy = (b * xi[..., 0] + a * xi[..., 1]) * u
    c, s = np.cos(th), np.sin(th)
    return np.stack([q[..., 0] + c * dx - s * dy, q[..., 1] + s * dx + c * dy, th + w], -1)


def _advance1(q: tuple[float, float, float], xi: tuple[float, float, float], u: float) -> tuple[float, float, float]:
    """:func:`advance` of one pose, in plain floats."""
    w = xi[2] * u
    if abs(w) < 1e-9:
        a, b = 1.0 - w * w / 6.0, w / 2.0
    else:
        a, b = math.sin(w) / w, (1.0 - math.cos(w)) / w
    dx = (a * xi[0] - b * xi[1]) * u
    dy = (b * xi[0] + a * xi[1]) * u
    c, s = math.cos(q[2]), math.sin(q[2])
    return (q[0] + c * dx - s * dy, q[1] + s * dx + c * dy, q[2] + w)


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``p`` (..., 2) to the segment ``a b``."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _inside(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points ``p`` (..., 2) against the polygon ``poly`` (N, 2)."""
    x, y = p[..., 0:1], p[..., 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    cond = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return np.sum(cond & (x < xc), axis=-1) % 2 == 1


def _segments_cross(p: np.ndarray, q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether segments ``p q`` (M, 2 each) enter the polygon: a proper crossing of an edge,
    or a midpoint inside."""
    a, b = poly, np.roll(poly, -1, axis=0)
    d = (q - p)[:, None, :]
    e = (b - a)[None, :, :]
    ap = a[None, :, :] - p[:, None, :]
    den = _cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross(ap, e) / den
        s = _cross(ap, d) / den
    hit = (np.abs(den) > 1e-12) & (t > 1e-9) & (t < 1 - 1e-9) & (s > 1e-9) & (s < 1 - 1e-9)
    return hit.any(axis=1) | _inside(0.5 * (p + q), poly)


def _offset(poly: np.ndarray, d: float) -> np.ndarray:
    """The counter-clockwise polygon grown by ``d``: inner corners mitred, outer corners cut by
    two chords that stay at least ``d`` from the corner."""
    nxt = np.roll(poly, -1, axis=0)
    t = nxt - poly
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n = np.stack([t[:, 1], -t[:, 0]], 1)  # outward normals of the edges
    out = []
    for i in range(len(poly)):
        n0, n1 = n[i - 1], n[i]
        convex = _cross(t[i - 1], t[i]) > 0
        if not convex:
            out.append(poly[i] + d * (n0 + n1) / (1.0 + float(n0 @ n1)))
            continue
        phi = math.acos(float(np.clip(n0 @ n1, -1.0, 1.0)))  # the exterior angle
        dd = d / math.cos(phi / 4.0)
        m = (n0 + n1) / max(1e-12, float(np.linalg.norm(n0 + n1)))
        out += [poly[i] + dd * n0, poly[i] + dd * m, poly[i] + dd * n1]
    return np.asarray(out)


@dataclass(frozen=True)
class Settings:
    """The planner's settings, in the caller's units (``length`` per second for speeds).

    Every length is given as a fraction of the slider's size ``L`` (the largest distance of a
    vertex from the centre of the limit surface) unless it says otherwise, so one set serves a
    T in pixels and a square in metres.
    """

    push_speed: float = 1.0  # [L/s] the finger's normal speed while pushing
    approach_speed: float = 0.25  # [L/s] the normal speed of the last push's final length
    transit_speed: float = 3.0  # [L/s] the finger's speed around the slider
    slide_speed: float = 1.0  # [L/s] the finger's speed along a face it touches
    margin: float = 0.06  # [L] the transit's clearance from the slider, beyond the finger's radius
    gap: float = 0.09  # [L] the standoff of a transit's end from the face it will push
    clearance: float = 0.05  # [L] a contact's distance from the other faces (inner corners)
    end_margin: float = 0.03  # [L] a contact's distance from its face's ends
    switch_time: float = 0.4  # [s] the time a face change costs beyond the transit's length
    error_weight: float = 0.5  # [s per L/100] the plan's cost of a residual pose error
    hysteresis: float = 0.15  # [s] a new plan must save this much to replace the last one
    miss_penalty: float = 10.0  # [s] the cost of a plan that ends outside the tolerance
    tolerance: float = 0.004  # [L] the pose error (area RMS distance) that ends the task
    samples: int = 9  # contacts sampled per face
    search_every: int = 3  # control steps per full search (the others refine the last plan)
    candidates: int = 2  # the best plans of a search refined continuously
    lengths: int = 12  # push lengths sampled per contact

    def validate(self) -> None:
        for name in ("push_speed", "approach_speed", "transit_speed", "slide_speed", "margin", "gap", "tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SettingsError(f"goal settings: {name} must be a positive number, got {v!r}")
        for name in ("clearance", "end_margin", "switch_time", "error_weight", "hysteresis", "miss_penalty"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise SettingsError(f"goal settings: {name} must be a number >= 0, got {v!r}")
        if self.gap <= self.margin:
            raise SettingsError("goal settings: gap must exceed margin (a transit ends outside its clearance)")
        if not (isinstance(self.candidates, int) and 1 <= self.candidates <= 32):
            raise SettingsError(f"goal settings: candidates must be an integer in [1, 32], got {self.candidates!r}")
        if not (isinstance(self.search_every, int) and 1 <= self.search_every <= 100):
            raise SettingsError(f"goal settings: search_every must be an integer in [1, 100], got {self.search_every!r}")
        for name in ("samples", "lengths"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 2 <= v <= 64):
                raise SettingsError(f"goal settings: {name} must be an integer in [2, 64], got {v!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> Settings:
        d = dict(d or {})
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise SettingsError(f"goal settings: unknown key(s) {unknown}; known: {sorted(cls.__dataclass_fields__)}")
        s = cls(**d)
        s.validate()
        return s


class PushGeometry:
    """The slider's outline, its limit surface and the round finger, in the outline's frame.

    ``vertices``: the outline (a simple polygon; either orientation); ``centre``: the centre of
    the limit surface (the centre of mass or gravity) in the same frame; ``c``: the limit
    surface's length (``sqrt(I / m)`` for a body whose friction is its mass matrix, as in
    Push-T); ``radius``: the finger's; ``mu``: the friction between finger and slider (0: the
    finger pushes along the normal only, as in Push-T).
    """

    def __init__(self, vertices: Points, centre: Vec, c: float, radius: float,
                 settings: Settings | None = None, *, mu: float = 0.0) -> None:  # fmt: skip
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise SettingsError(f"goal: vertices must be an (N >= 3, 2) array of finite numbers, got shape {v.shape}")
        centre_a = np.asarray(centre, dtype=float)
        if centre_a.shape != (2,) or not np.all(np.isfinite(centre_a)):
            raise SettingsError("goal: centre must be 2 finite numbers")
        if not (math.isfinite(c) and c > 0 and math.isfinite(radius) and radius >= 0):
            raise SettingsError(f"goal: c must be > 0 and radius >= 0, got c={c}, radius={radius}")
        if not (math.isfinite(mu) and mu >= 0):
            raise SettingsError(f"goal: the finger's friction mu must be >= 0, got {mu}")
        self.mu = float(mu)
        area2 = float(np.sum(_cross(v, np.roll(v, -1, axis=0))))
        if abs(area2) < 1e-12:
            raise SettingsError("goal: the outline has no area")
        if area2 < 0:
            v = v[::-1].copy()
        v = _merge_collinear(v)
        if not _inside(centre_a[None], v)[0]:
            raise SettingsError("goal: the centre lies outside the outline")
        self.settings = settings or Settings()
        self.settings.validate()
        self.vertices, self.centre, self.c2, self.radius = v, centre_a, float(c) ** 2, float(radius)
        self.size = float(np.max(np.linalg.norm(v - centre_a, axis=1)))
        a, b = v, np.roll(v, -1, axis=0)
        cr = _cross(a, b)
        area = 0.5 * float(np.sum(cr))
        self.area = area
        self.centroid = np.sum((a + b) * cr[:, None], axis=0) / (6.0 * area)
        # Polar second moment of the area about its centroid over the area: the pose error
        # metric is the mean squared displacement of the slider's points.
        j0 = np.sum(cr * (a[:, 0] ** 2 + a[:, 0] * b[:, 0] + b[:, 0] ** 2 + a[:, 1] ** 2 + a[:, 1] * b[:, 1]
                          + b[:, 1] ** 2)) / 12.0  # fmt: skip
        self.gyration2 = float(j0 / area - self.centroid @ self.centroid)
        t = b - a
        self.face_length = np.linalg.norm(t, axis=1)
        self.tangent = t / self.face_length[:, None]
        self.normal_out = np.stack([self.tangent[:, 1], -self.tangent[:, 0]], 1)
        self.convex = _cross(np.roll(t, 1, axis=0), t) > 0  # at vertex k (between faces k-1 and k)
        self._sample_contacts()
        self._build_graph()

    @property
    def n_faces(self) -> int:
        return len(self.vertices)

    def _feasible(self, k: int, s: np.ndarray) -> np.ndarray:
        """Whether the finger can touch face ``k`` at arc lengths ``s`` alone (the circle clears
        the other faces; at an inner corner by the clearance)."""
        st = self.settings
        L = self.size
        centres = self.vertices[k] + s[:, None] * self.tangent[k] + self.radius * self.normal_out[k]
        ok = np.ones(len(s), dtype=bool)
        n = self.n_faces
        for j in range(n):
            if j == k:
                continue
            d = _seg_dist(centres, self.vertices[j], self.vertices[(j + 1) % n])
            shared_convex = (j == (k - 1) % n and self.convex[k]) or (j == (k + 1) % n and self.convex[(k + 1) % n])
            need = self.radius - 1e-9 if shared_convex else self.radius + st.clearance * L
            ok &= d >= need
        return ok

    def _sample_contacts(self) -> None:
        st = self.settings
        L = self.size
        faces, ss = [], []
        self.face_interval: list[tuple[float, float] | None] = []
        for k in range(self.n_faces):
            length = self.face_length[k]
            lo, hi = st.end_margin * L, length - st.end_margin * L
            if hi <= lo:
                self.face_interval.append(None)
                continue
            grid = np.linspace(lo, hi, max(3, int(math.ceil((hi - lo) / (0.005 * L))) + 1))
            ok = self._feasible(k, grid)
            if not ok.any():
                self.face_interval.append(None)
                continue
            # The longest run of feasible samples.
            best, run_start, best_span = None, None, -1.0
            for i, good in enumerate(np.append(ok, False)):
                if good and run_start is None:
                    run_start = i
                elif not good and run_start is not None:
                    span = grid[i - 1] - grid[run_start]
                    if span > best_span:
                        best, best_span = (grid[run_start], grid[i - 1]), span
                    run_start = None
            assert best is not None
            self.face_interval.append(best)
            lo, hi = best
            n_s = 1 if hi - lo < 1e-9 else max(2, min(st.samples, int(math.ceil((hi - lo) / (0.06 * L))) + 1))
            s_k = list(np.linspace(lo, hi, n_s)) if n_s > 1 else [lo]
            s0 = self._zero_moment(k)
            if s0 is not None and lo <= s0 <= hi and min(abs(s0 - x) for x in s_k) > 0.01 * L:
                s_k.append(s0)
            faces += [k] * len(s_k)
            ss += s_k
        if not faces:
            raise SettingsError("goal: the finger touches no face of this outline alone (too large a radius)")
        self.c_face = np.asarray(faces, dtype=int)
        self.c_s = np.asarray(ss, dtype=float)
        self.c_twist = self.twist(self.c_face, self.c_s)
        self.c_finger = self.finger_point(self.c_face, self.c_s)
        self.c_pre = self.c_finger + self.settings.gap * L * self.normal_out[self.c_face]

    def _zero_moment(self, k: int) -> float | None:
        """The arc length on face ``k`` whose normal passes through the centre, if any."""
        n = -self.normal_out[k]
        a, t = self.vertices[k] - self.centre, self.tangent[k]
        den = float(_cross(t, n))
        if abs(den) < 1e-12:
            return None
        return float(-_cross(a, n) / den)

    def contact_point(self, face: np.ndarray | int, s: np.ndarray | float) -> np.ndarray:
        """Points on the outline (outline frame) at arc length ``s`` of ``face``."""
        face = np.asarray(face)
        return self.vertices[face] + np.asarray(s)[..., None] * self.tangent[face]

    def finger_point(self, face: np.ndarray | int, s: np.ndarray | float) -> np.ndarray:
        """The finger's centre when it touches ``face`` at ``s`` (outline frame)."""
        return self.contact_point(face, s) + self.radius * self.normal_out[np.asarray(face)]

    def twist(self, face: np.ndarray | int, s: np.ndarray | float) -> np.ndarray:
        """The slider's body twist about the centre per unit normal travel of the finger, the
        finger following the contact point (see :meth:`twist1`)."""
        face = np.asarray(face)
        r = self.contact_point(face, s) - self.centre
        n = -self.normal_out[face]
        t = self.tangent[face]
        J = np.stack([-r[..., 1], r[..., 0]], -1)  # the contact point's velocity per unit spin
        jn = np.sum(J * n, -1)
        f = n - J * (jn / (self.c2 + np.sum(J * J, -1)))[..., None]  # sticking: A^-1 n
        fn, ft = np.sum(f * n, -1), np.sum(f * t, -1)
        slide = np.abs(ft) > self.mu * fn
        edge = n + (np.sign(ft) * self.mu)[..., None] * t
        f = np.where(slide[..., None], edge, f)
        jf = np.sum(J * f, -1)
        k = 1.0 / (np.sum(f * n, -1) + jf * jn / self.c2)
        return np.stack([k * f[..., 0], k * f[..., 1], k * jf / self.c2], -1)

    def twist1(self, face: int, s: float) -> tuple[float, float, float]:
        """The twist of one contact, in plain floats (the refinement's inner loop).

        The force of the ellipsoidal limit surface that makes the contact point move with the
        finger along the face's normal ``n`` (sticking) is ``f = A^-1 n`` with
        ``A = I + J J^T / c^2`` and ``J = z x r``; inside the friction cone (``|f_t| <= mu
        f_n``) it is the contact force, else the cone's edge on that side is (sliding). The
        twist is ``k (f, J.f / c^2)``, ``k`` such that the contact point's normal velocity is
        the finger's. Without friction ``f = n`` and the twist is ``(n, r x n / c^2) / (1 +
        (r x n)^2 / c^2)``.
        """
        ax, ay = self.vertices[face]
        tx, ty = self.tangent[face]
        nx, ny = -self.normal_out[face]
        rx, ry = ax + s * tx - self.centre[0], ay + s * ty - self.centre[1]
        jx, jy = -ry, rx
        jn = jx * nx + jy * ny
        a = jn / (self.c2 + jx * jx + jy * jy)
        fx, fy = nx - a * jx, ny - a * jy
        fn, ft = fx * nx + fy * ny, fx * tx + fy * ty
        if abs(ft) > self.mu * fn:
            sg = self.mu if ft > 0 else -self.mu
            fx, fy = nx + sg * tx, ny + sg * ty
        jf = jx * fx + jy * fy
        k = 1.0 / (fx * nx + fy * ny + jf * jn / self.c2)
        return (k * fx, k * fy, k * jf / self.c2)

    # -- poses: the outline frame's (x, y, theta) and the centre's

    def to_centre(self, pose: np.ndarray) -> np.ndarray:
        pose = np.asarray(pose, dtype=float)
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        cx, cy = self.centre
        return np.stack([pose[..., 0] + c * cx - s * cy, pose[..., 1] + s * cx + c * cy, pose[..., 2]], -1)

    def from_centre(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
        cx, cy = self.centre
        return np.stack([q[..., 0] - c * cx + s * cy, q[..., 1] - s * cx - c * cy, q[..., 2]], -1)

    def world(self, q: np.ndarray, p_body: np.ndarray) -> np.ndarray:
        """Outline-frame points ``p_body`` (..., 2) in the world, the slider at centre pose ``q``."""
        d = np.asarray(p_body) - self.centre
        c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
        return np.stack([q[..., 0] + c * d[..., 0] - s * d[..., 1], q[..., 1] + s * d[..., 0] + c * d[..., 1]], -1)

    def body(self, q: np.ndarray, p_world: np.ndarray) -> np.ndarray:
        """World points in the outline frame, the slider at centre pose ``q``."""
        d = np.asarray(p_world) - q[..., :2]
        c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1) + self.centre

    def error2(self, q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
        """The mean squared displacement of the slider's points between centre poses."""
        pa = self.world(q, self.centroid)
        pb = self.world(q_goal, self.centroid)
        dth = q[..., 2] - q_goal[..., 2]
        return np.sum((pa - pb) ** 2, axis=-1) + 2.0 * self.gyration2 * (1.0 - np.cos(dth))

    # -- the finger's transit around the slider

    def _build_graph(self) -> None:
        d = self.radius + self.settings.margin * self.size
        self.grown = _offset(self.vertices, d)
        # Visibility is checked against a smaller grown outline (the finger lags its reference
        # a little at corners), and the finger escapes only from inside a smaller one still.
        self.grown_check = _offset(self.vertices, d - 0.4 * self.settings.margin * self.size)
        self.grown_escape = _offset(self.vertices, d - 0.7 * self.settings.margin * self.size)
        self.nodes = self.grown
        n = len(self.nodes)
        i, j = np.triu_indices(n, 1)
        blocked = _segments_cross(self.nodes[i], self.nodes[j], self.grown_check)
        D = np.full((n, n), np.inf)
        np.fill_diagonal(D, 0.0)
        w = np.linalg.norm(self.nodes[i] - self.nodes[j], axis=1)
        D[i[~blocked], j[~blocked]] = w[~blocked]
        D[j[~blocked], i[~blocked]] = w[~blocked]
        self.node_dist = D
        pre_vis = ~_segments_cross(np.repeat(self.c_pre, n, axis=0), np.tile(self.nodes, (len(self.c_pre), 1)),
                                   self.grown_check).reshape(len(self.c_pre), n)  # fmt: skip
        self.pre_visible = pre_vis
        self.pre_node_len = np.where(pre_vis, np.linalg.norm(self.c_pre[:, None] - self.nodes[None], axis=2), np.inf)
        # The contact-to-contact transit lengths (pre-contact point to pre-contact point),
        # for the cost of a plan's second face (slides on the same face are priced apart).
        full = _all_pairs(D)
        m = len(self.c_pre)
        direct = ~_segments_cross(np.repeat(self.c_pre, m, axis=0), np.tile(self.c_pre, (m, 1)),
                                  self.grown_check).reshape(m, m)  # fmt: skip
        to_node = np.min(self.pre_node_len[:, :, None] + full[None], axis=1)  # (contact, node)
        via = np.min(to_node[:, None, :] + self.pre_node_len[None, :, :], axis=2)
        dd = np.linalg.norm(self.c_pre[:, None] - self.c_pre[None], axis=2)
        self.contact_transit = np.where(direct, dd, via)
        self.node_all = full

    def transit(self, start: np.ndarray, targets: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
        """Transit lengths from ``start`` to each of ``targets`` (outline frame; targets among
        the sampled pre-contact points, by index)."""
        n = len(self.nodes)
        D = self.node_dist if allowed is None else np.where(allowed[:, None] & allowed[None, :], self.node_dist, np.inf)
        full = self.node_all if allowed is None else _all_pairs(D)
        # The start may lie between the escape and the visibility outlines (the finger lagging
        # at a corner): its own segments are checked against the escape outline.
        s_vis = ~_segments_cross(np.repeat(start[None], n, axis=0), self.nodes, self.grown_escape)
        if allowed is not None:
            s_vis &= allowed
        s_len = np.where(s_vis, np.linalg.norm(self.nodes - start, axis=1), np.inf)
        pre = self.c_pre[targets]
        direct = ~_segments_cross(np.repeat(start[None], len(pre), axis=0), pre, self.grown_escape)
        tail = self.pre_node_len[targets]
        if allowed is not None:
            tail = np.where(allowed[None], tail, np.inf)
        tot = s_len[:, None, None] + full[:, :, None] + tail.T[None, :, :]  # (i, j, target)
        flat = tot.reshape(n * n, -1)
        best = np.argmin(flat, axis=0)
        length_via = flat[best, np.arange(flat.shape[1])]
        return np.where(direct, np.linalg.norm(pre - start, axis=1), length_via)

    def transit_path(self, start: np.ndarray, target: np.ndarray, allowed: np.ndarray | None = None) -> list[np.ndarray]:
        """The finger's way (outline frame) from ``start`` to ``target`` around the slider."""
        n = len(self.nodes)
        pts = np.vstack([self.nodes, start[None], target[None]])
        ok = np.ones(n + 2, dtype=bool)
        if allowed is not None:
            ok[:n] = allowed
        i, j = np.triu_indices(n + 2, 1)
        blocked = _segments_cross(pts[i], pts[j], self.grown_check)
        from_start = (i == n) | (j == n)
        blocked[from_start] = _segments_cross(pts[i[from_start]], pts[j[from_start]], self.grown_escape)
        W = np.full((n + 2, n + 2), np.inf)
        w = np.linalg.norm(pts[i] - pts[j], axis=1)
        good = ~blocked & ok[i] & ok[j]
        W[i[good], j[good]] = w[good]
        W[j[good], i[good]] = w[good]
        # Dijkstra from start (index n) to target (n + 1) on at most a few dozen nodes.
        dist = np.full(n + 2, np.inf)
        prev = np.full(n + 2, -1)
        dist[n] = 0.0
        done = np.zeros(n + 2, dtype=bool)
        for _ in range(n + 2):
            u = int(np.argmin(np.where(done, np.inf, dist)))
            if not math.isfinite(dist[u]):
                break
            done[u] = True
            if u == n + 1:
                break
            nd = dist[u] + W[u]
            better = nd < dist
            dist[better] = nd[better]
            prev[better] = u
        if not math.isfinite(dist[n + 1]):
            return [start, target]  # no way around (walls): straight, the caller checks
        path, k = [], n + 1
        while k != -1:
            path.append(pts[k])
            k = prev[k]
        return path[::-1]

    def escape(self, p_body: np.ndarray) -> np.ndarray | None:
        """Where the finger at ``p_body`` leaves the transit's clearance (away from the nearest
        point of the outline), or None if it is outside it already."""
        if not _inside(p_body[None], self.grown_escape)[0]:
            return None
        clear, k, s = self.clearance_of(p_body)
        near = self.contact_point(k, s)
        d = p_body - near
        dist = float(np.linalg.norm(d))
        away = d / dist if dist > 1e-9 and clear > -self.radius else self.normal_out[k]
        reach = (self.radius + self.settings.margin * self.size) / math.cos(math.pi / 8) + 0.01 * self.size
        return near + reach * away

    def clearance_of(self, p_body: np.ndarray) -> tuple[float, int, float]:
        """The finger centre's distance beyond its radius from the outline, the nearest face
        and the arc length on it (negative distance: overlapping)."""
        n = self.n_faces
        best = (math.inf, 0, 0.0)
        for k in range(n):
            a, t, length = self.vertices[k], self.tangent[k], self.face_length[k]
            s = float(np.clip((p_body - a) @ t, 0.0, length))
            d = float(np.linalg.norm(p_body - (a + s * t)))
            if d < best[0]:
                best = (d, k, s)
        d, k, s = best
        if _inside(p_body[None], self.vertices)[0]:
            d = -d
        return d - self.radius, k, s


def _merge_collinear(v: np.ndarray) -> np.ndarray:
    keep = []
    n = len(v)
    for i in range(n):
        a, b, c = v[i - 1], v[i], v[(i + 1) % n]
        if abs(float(_cross(b - a, c - b))) > 1e-9 * max(1.0, float(np.linalg.norm(b - a) * np.linalg.norm(c - b))):
            keep.append(i)
    return v[keep]


def _all_pairs(D: np.ndarray) -> np.ndarray:
    F = D.copy()
    for k in range(len(F)):
        F = np.minimum(F, F[:, k : k + 1] + F[k : k + 1, :])
    return F


@dataclass
class Plan:
    """Two pushes: ``face``/``s`` (arc length on it)/``u`` (the finger's normal travel) each,
    and what the plan costs (``time`` [s], ``error`` the residual RMS point distance)."""

    face: tuple[int, int]
    s: tuple[float, float]
    u: tuple[float, float]
    time: float
    error: float

    def first(self) -> tuple[int, float, float]:
        return self.face[0], self.s[0], self.u[0]


@dataclass
class Reference:
    """The finger's reference at the next sample: ``position``, ``velocity`` (world frame) and
    what it is doing (``phase``: transit, push, hold or done)."""

    position: np.ndarray
    velocity: np.ndarray
    phase: str
    plan: Plan | None = None
    path: list[np.ndarray] = field(default_factory=list)


class GoalPusher:
    """Pushes a slider to a goal pose: plans (:class:`Plan`) at every call and gives the
    finger's reference at the next sample (:class:`Reference`).

    ``goal``: the outline frame's pose ``(x, y, theta)``; ``dt``: the control period [s];
    ``workspace``: ``(x_min, y_min, x_max, y_max)`` the slider must stay within (walls), or
    None; ``finger_box``: the same for the finger's centre (what the robot can reach), or None.
    """

    def __init__(self, geometry: PushGeometry, goal: Vec, dt: float, *,
                 workspace: Vec | None = None, finger_box: Vec | None = None,
                 tolerance: float | None = None) -> None:  # fmt: skip
        g = _goal_pose(goal)
        if not (math.isfinite(dt) and dt > 0):
            raise SettingsError(f"goal: dt must be > 0, got {dt}")
        self.geom, self.dt = geometry, float(dt)
        st = geometry.settings
        L = geometry.size
        self.L = L
        self.tol = st.tolerance * L if tolerance is None else float(tolerance)
        self.workspace = None if workspace is None else np.asarray(workspace, dtype=float)
        self.finger_box = None if finger_box is None else np.asarray(finger_box, dtype=float)
        self.q_goal = geometry.to_centre(g)
        self._allowance = 0.0
        if self.workspace is not None and not self._slider_fits(self.q_goal[None])[0]:
            raise SettingsError(f"goal: the goal pose {tuple(g)} puts the slider outside the workspace {workspace!r}")
        self.u_grid = np.concatenate([[0.0], np.geomspace(0.002 * L, 4.0 * L, st.lengths - 1)])
        # Poses one push away from the goal (its backward arcs), with that push's index.
        nc = len(geometry.c_face)
        nu = len(self.u_grid) - 1
        xi = np.repeat(geometry.c_twist, nu, axis=0)
        uu = np.tile(self.u_grid[1:], nc)
        self.pre_goal = advance(np.broadcast_to(self.q_goal, (len(uu), 3)), -xi, uu)
        self.pre_c = np.repeat(np.arange(nc), nu)
        self.pre_u = uu
        ok = self._slider_fits(self.pre_goal) & self._finger_fits(self.pre_goal, self.pre_c)
        self.pre_time = np.where(ok, uu / (st.push_speed * L), np.inf).astype(np.float32)
        # Between a first push on contact a and a second on contact b: a slide on one face, a
        # transit (and its switch time) between two.
        same = geometry.c_face[:, None] == geometry.c_face[None, :]
        slide = np.abs(geometry.c_s[:, None] - geometry.c_s[None, :]) / (st.slide_speed * L)
        hop = geometry.contact_transit / (st.transit_speed * L) + st.switch_time
        self.between = np.where(same, slide, hop).astype(np.float32)
        self.plan_: Plan | None = None
        self._since_search = 0
        self.done = False

    # -- feasibility in the workspace

    def _violation(self, q: np.ndarray) -> np.ndarray:
        """How far the slider at centre poses ``q`` reaches beyond the workspace (0 inside)."""
        if self.workspace is None:
            return np.zeros(q.shape[:-1])
        pts = self.geom.world(q[..., None, :], self.geom.vertices)
        x0, y0, x1, y1 = self.workspace
        out = np.maximum.reduce(
            [x0 - pts[..., 0], y0 - pts[..., 1], pts[..., 0] - x1, pts[..., 1] - y1, np.zeros(pts.shape[:-1])]
        )
        return np.max(out, axis=-1)

    def _slider_fits(self, q: np.ndarray) -> np.ndarray:
        """Inside the workspace, or (a slider that starts against a wall) no deeper out than now."""
        return self._violation(q) <= self._allowance

    def _finger_fits(self, q: np.ndarray, c: np.ndarray) -> np.ndarray:
        if self.finger_box is None:
            return np.ones(q.shape[:-1], dtype=bool)
        p = self.geom.world(q, self.geom.c_pre[c])
        x0, y0, x1, y1 = self.finger_box
        return (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)

    def _nodes_allowed(self, q: np.ndarray) -> np.ndarray | None:
        if self.finger_box is None:
            return None
        p = self.geom.world(q, self.geom.nodes)
        x0, y0, x1, y1 = self.finger_box
        return (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)

    # -- planning

    def error(self, pose: Vec) -> float:
        """The RMS distance of the slider's points from their goal positions."""
        q = self.geom.to_centre(np.asarray(pose, dtype=float))
        return float(math.sqrt(max(0.0, float(self.geom.error2(q, self.q_goal)))))

    def plan(self, pose: Vec, finger: Vec) -> Plan:
        """The best two pushes from ``pose`` with the finger at ``finger`` (world frame)."""
        g, st = self.geom, self.geom.settings
        q = g.to_centre(np.asarray(pose, dtype=float))
        f_body = g.body(q, np.asarray(finger, dtype=float))
        clear, f_face, f_s = g.clearance_of(f_body)
        touching = clear < 0.02 * self.L
        nc = len(g.c_face)
        self._allowance = float(self._violation(q[None])[0]) + 0.01 * self.L
        # Getting to each first contact: a slide on the face the finger touches, else a transit.
        allowed = self._nodes_allowed(q)
        esc = g.escape(f_body)
        start = f_body if esc is None else esc  # inside the clearance: leave it first
        self._start, self._escaping = start, esc is not None
        # Anytime: between full searches (every `search_every` calls), the last plan refined
        # from here, as long as it still reaches the goal as well as it promised.
        last = self.plan_
        if last is not None and self._since_search < st.search_every - 1:
            warm = self._refine_from(q, last, touching, f_face, f_s, allowed)
            if warm is not None and math.isfinite(warm.time) and warm.error <= max(2.0 * last.error, 0.5 * self.tol) \
                    and warm.u[0] >= 1e-3 * self.L:  # fmt: skip
                self._since_search += 1
                self.plan_ = warm
                return warm
        self._since_search = 0
        length = g.transit(start, np.arange(nc), allowed)
        t_reach = length / (st.transit_speed * self.L) + st.switch_time
        if touching:
            same = g.c_face == f_face
            t_reach = np.where(same, np.abs(g.c_s - f_s) / (st.slide_speed * self.L), t_reach)
        t_reach = np.where(self._finger_fits(q[None], np.arange(nc)), t_reach, np.inf)
        # First pushes: every contact and length.
        nu = len(self.u_grid) - 1
        u1 = np.tile(self.u_grid[1:], nc)
        c1 = np.repeat(np.arange(nc), nu)
        q1 = advance(np.broadcast_to(q, (len(u1), 3)), g.c_twist[c1], u1)
        mid = advance(np.broadcast_to(q, (len(u1), 3)), g.c_twist[c1], 0.5 * u1)
        ok1 = self._slider_fits(q1) & self._slider_fits(mid) & np.isfinite(t_reach[c1])
        time1 = t_reach[c1] + u1 / (st.push_speed * self.L)
        w = st.error_weight / (0.01 * self.L)
        time1 = np.where(ok1, time1, np.inf).astype(np.float32)
        # Second pushes from the poses one arc from the goal: the mismatch matrix by one product,
        # in single precision (a plan's choice, refined in double below), for the first pushes
        # that keep the slider in the workspace.
        live = np.flatnonzero(ok1)
        if len(live) == 0:
            raise PlanError("goal: no push keeps the slider in the workspace from this pose")
        score = _pose_mismatch(g, q1[live], self.pre_goal)
        np.sqrt(score, out=score)
        # A plan that ends outside the tolerance pays `miss_penalty` (the grid's own
        # resolution allowed for; the refined plans are judged exactly below).
        loose = np.float32(2.0 * self.tol)
        missed = score > loose
        score *= np.float32(w)
        np.add(score, np.float32(st.miss_penalty), out=score, where=missed)
        del missed
        score += time1[live, None]
        score += self.pre_time[None, :]
        score.reshape(len(live), nc, nu)[...] += self.between[c1[live]][:, :, None]
        # One push alone: the goal itself as the second push's start.
        e_alone = np.sqrt(_pose_mismatch(g, q1[live], self.q_goal[None])[:, 0])
        alone = time1[live] + np.float32(w) * e_alone + np.float32(st.miss_penalty) * (e_alone > loose)
        # The best second push of each first push; then the best first pushes.
        col_l = np.argmin(score, axis=1)
        best_l = score[np.arange(len(live)), col_l]
        single = alone < best_l
        row_best = np.full(len(u1), np.inf, dtype=np.float32)
        col = np.zeros(len(u1), dtype=int)
        row_best[live] = np.where(single, alone, best_l)
        col[live] = np.where(single, len(self.pre_c), col_l)
        k = min(st.candidates, len(live))
        rows = np.argpartition(row_best, k - 1)[:k]
        rows = rows[np.argsort(row_best[rows])]
        c2 = np.append(self.pre_c, -1)
        u2 = np.append(self.pre_u, 0.0)
        best: Plan | None = None
        for i in rows:
            i, j = int(i), int(col[i])
            if not math.isfinite(row_best[i]):
                continue
            k2 = int(c2[j]) if c2[j] >= 0 else int(c1[i])
            cand = self._refine(q, int(c1[i]), float(u1[i]), k2, float(u2[j]), float(t_reach[c1[i]]),
                                touching, f_face, f_s)  # fmt: skip
            if best is None or self._cost(cand) < self._cost(best):
                best = cand
        if best is None or not math.isfinite(best.time):
            # The refined plans stop where they are (a local minimum short of the tolerance):
            # leave it by the grid's best plan whose first push is not short, re-planned from
            # where that push ends.
            far = np.where(u1 >= 0.05 * self.L, row_best, np.inf)
            i = int(np.argmin(far))
            if not math.isfinite(far[i]):
                raise PlanError("goal: no push keeps the slider in the workspace from this pose")
            j = int(col[i])
            k2 = int(c2[j]) if c2[j] >= 0 else int(c1[i])
            best = Plan((int(g.c_face[c1[i]]), int(g.c_face[k2])), (float(g.c_s[c1[i]]), float(g.c_s[k2])),
                        (float(u1[i]), float(u2[j])), float(row_best[i]), math.inf)  # fmt: skip
            self.plan_ = best
            return best
        # Hysteresis: keep the last plan's first contact unless the new one saves enough.
        last = self.plan_
        if last is not None and (last.face[0], round(last.s[0], 6)) != (best.face[0], round(best.s[0], 6)):
            kept = self._refine_from(q, last, touching, f_face, f_s, allowed)
            if kept is not None and self._cost(kept) <= self._cost(best) + st.hysteresis:
                best = kept
        if best.u[0] < 1e-3 * self.L and best.u[1] > 0.0:
            # The first push is done: the second is the one to go for.
            best = Plan((best.face[1], best.face[1]), (best.s[1], best.s[1]), (best.u[1], 0.0), best.time, best.error)
        self.plan_ = best
        return best

    def _cost(self, plan: Plan) -> float:
        """A plan's time, its residual error's weight and the penalty of missing the tolerance."""
        st = self.geom.settings
        return (
            plan.time + st.error_weight / (0.01 * self.L) * plan.error + (st.miss_penalty if plan.error > self.tol else 0.0)
        )

    def _reach_time(self, q: np.ndarray, face: int, s: float, touching: bool, f_face: int, f_s: float,
                    start: np.ndarray, allowed: np.ndarray | None) -> float:  # fmt: skip
        g, st = self.geom, self.geom.settings
        if touching and face == f_face:
            return abs(s - f_s) / (st.slide_speed * self.L)
        pre = g.finger_point(face, s) + st.gap * self.L * g.normal_out[face]
        path = g.transit_path(start, pre, allowed)
        return (
            float(sum(np.linalg.norm(b - a) for a, b in zip(path[:-1], path[1:], strict=True))) / (st.transit_speed * self.L)
            + st.switch_time
        )

    def _refine_from(self, q: np.ndarray, last: Plan, touching: bool, f_face: int, f_s: float,
                     allowed: np.ndarray | None) -> Plan | None:  # fmt: skip
        g = self.geom
        t = self._reach_time(q, last.face[0], last.s[0], touching, f_face, f_s, self._start, allowed)
        c1 = int(np.argmin(np.abs(g.c_face - last.face[0]) * 1e9 + np.abs(g.c_s - last.s[0])))
        c2 = int(np.argmin(np.abs(g.c_face - last.face[1]) * 1e9 + np.abs(g.c_s - last.s[1])))
        return self._refine(q, c1, max(last.u[0], 1e-3 * self.L), c2, last.u[1], t, touching, f_face, f_s,
                            s_init=(last.s[0], last.s[1]))  # fmt: skip

    def _refine(self, q: np.ndarray, c1: int, u1: float, c2: int, u2: float, t_reach: float, touching: bool,
                f_face: int, f_s: float, s_init: tuple[float, float] | None = None) -> Plan:  # fmt: skip
        """Gauss-Newton on (s1, u1, s2, u2) for the two faces chosen."""
        g, st = self.geom, self.geom.settings
        k1, k2 = int(g.c_face[c1]), int(g.c_face[c2])
        lo1, hi1 = g.face_interval[k1]  # type: ignore[misc]
        lo2, hi2 = g.face_interval[k2]  # type: ignore[misc]
        s1, s2 = (float(g.c_s[c1]), float(g.c_s[c2])) if s_init is None else s_init
        one = u2 == 0.0
        x = np.array([s1, u1, s2, u2])
        lo = np.array([lo1, 0.0, lo2, 0.0])
        hi = np.array([hi1, 8.0 * self.L, hi2, 8.0 * self.L])
        scale = np.array([self.L, self.L, self.L, self.L])
        rg = math.sqrt(g.gyration2)

        pb = g.world(self.q_goal, g.centroid)
        gx, gy, gth = float(pb[0]), float(pb[1]), float(self.q_goal[2])
        dcx, dcy = (g.centroid - g.centre).tolist()
        q0 = (float(q[0]), float(q[1]), float(q[2]))

        def residual(x: np.ndarray) -> np.ndarray:
            qa = _advance1(q0, g.twist1(k1, x[0]), x[1])
            qb = qa if one else _advance1(qa, g.twist1(k2, x[2]), x[3])
            c, sn = math.cos(qb[2]), math.sin(qb[2])
            dth = math.atan2(math.sin(qb[2] - gth), math.cos(qb[2] - gth))
            return np.array([qb[0] + c * dcx - sn * dcy - gx, qb[1] + sn * dcx + c * dcy - gy, rg * dth])

        r = residual(x)
        free = [0, 1] if one else [0, 1, 2, 3]
        for _ in range(8):
            if r @ r < (1e-3 * self.tol) ** 2:
                break
            J = np.zeros((3, len(free)))
            for col, k in enumerate(free):
                h = 1e-5 * scale[k]
                xp = x.copy()
                xp[k] = xp[k] + h if xp[k] + h <= hi[k] else xp[k] - h
                J[:, col] = (residual(xp) - r) / (xp[k] - x[k])
            # Levenberg-Marquardt step in scaled variables, clipped to the bounds.
            Js = J * scale[free]
            A = Js.T @ Js + 1e-6 * np.eye(len(free))
            dx = -np.linalg.solve(A, Js.T @ r) * scale[free]
            for lam in (1.0, 0.5, 0.25, 0.1):
                xn = x.copy()
                xn[free] = np.clip(x[free] + lam * dx, lo[free], hi[free])
                rn = residual(xn)
                if rn @ rn < r @ r:
                    x, r = xn, rn
                    break
            else:
                break
        qa = advance(q, g.twist(k1, x[0]), np.asarray(x[1]))
        fits = bool(self._slider_fits(qa[None])[0])
        if not one:
            qb = advance(qa, g.twist(k2, x[2]), np.asarray(x[3]))
            fits &= bool(self._slider_fits(qb[None])[0])
        err = float(np.linalg.norm(r))
        if touching and k1 == f_face:
            t1 = abs(x[0] - f_s) / (st.slide_speed * self.L)
        else:
            t1 = t_reach
        if one or x[3] <= 0:
            t2 = 0.0
        elif k2 == k1:
            t2 = abs(x[2] - x[0]) / (st.slide_speed * self.L) + x[3] / (st.push_speed * self.L)
        else:
            t2 = (
                float(g.contact_transit[c1, c2]) / (st.transit_speed * self.L)
                + st.switch_time
                + x[3] / (st.push_speed * self.L)
            )
        time = t1 + x[1] / (st.push_speed * self.L) + t2
        if not fits or x[1] + (0.0 if one else x[3]) < 1e-3 * self.L:
            time = math.inf  # outside the workspace, or no push at all (the goal is not reached)
        return Plan((k1, k2), (float(x[0]), float(x[2])), (float(x[1]), float(x[3])), float(time), err)

    # -- the finger's reference

    def step(self, pose: Vec, finger: Vec) -> Reference:
        """Plans from the measured ``pose`` and finger position and returns the finger's
        reference at the next sample."""
        pose_a = np.asarray(pose, dtype=float)
        finger_a = np.asarray(finger, dtype=float)
        if (
            pose_a.shape != (3,)
            or finger_a.shape != (2,)
            or not (np.all(np.isfinite(pose_a)) and np.all(np.isfinite(finger_a)))
        ):
            raise SettingsError("goal: pose must be 3 finite numbers and finger 2")
        g, st = self.geom, self.geom.settings
        q = g.to_centre(pose_a)
        f_body = g.body(q, finger_a)
        clear, f_face, f_s = g.clearance_of(f_body)
        err = math.sqrt(max(0.0, float(g.error2(q, self.q_goal))))
        if err <= self.tol or self.done:
            self.done = err <= 2.0 * self.tol  # leave the goal only if pushed well away
            away = (
                finger_a
                if clear > st.margin * self.L
                else g.world(q, f_body + (st.gap * self.L - clear) * g.normal_out[f_face])
            )
            return Reference(np.asarray(away), np.zeros(2), "done")
        plan = self.plan(pose_a, finger_a)
        k1, s1, u1 = plan.first()
        dt = self.dt
        # The finger against the first push's face: its arc length there and its gap.
        rel = f_body - g.vertices[k1]
        s_k = float(rel @ g.tangent[k1])
        h_k = float(rel @ g.normal_out[k1]) - g.radius
        on_face = 0.0 <= s_k <= g.face_length[k1] and -max(0.5 * g.radius, 0.02 * self.L) < h_k < 1.5 * st.gap * self.L
        if on_face and (h_k < 0.02 * self.L or abs(s_k - s1) < 0.05 * self.L):
            f_face, f_s, clear = k1, s_k, h_k
            # Push: slide towards s1 while pressing along the normal; slow for the plan's last
            # length (a one-push plan).
            v_n = st.push_speed * self.L
            if plan.u[1] == 0.0:
                v_n = min(v_n, max(st.approach_speed * self.L, u1 / (3 * dt)))
            du = min(u1, v_n * dt)
            ds = float(np.clip(s1 - f_s, -st.slide_speed * self.L * dt, st.slide_speed * self.L * dt))
            s_next = f_s + ds
            gap = max(0.0, clear)
            if abs(s1 - f_s) > 0.03 * self.L:
                du = 0.0  # slide first, without pushing, to where the push starts
            q_next = advance(q, g.twist(f_face, s_next), np.asarray(max(0.0, du - gap)))
            # A finger that presses into a soft contact keeps its depth (the plant's compliance
            # is not the slider's motion).
            depth = min(0.0, clear)
            target_b = g.finger_point(f_face, s_next) + (max(0.0, gap - du) + depth) * g.normal_out[f_face]
            p = g.world(q_next, target_b)
            # At rest at the push's end, so that the next transit does not start into the face.
            v = (p - finger_a) / dt if 0 < du < u1 - 1e-9 * self.L else np.zeros(2)
            return Reference(p, v, "push", plan)
        # Transit to the first push's pre-contact point, around the slider.
        pre = g.finger_point(k1, s1) + st.gap * self.L * g.normal_out[k1]
        allowed = self._nodes_allowed(q)
        path = g.transit_path(self._start, pre, allowed)
        if self._escaping:
            # Leave the face first, along its normal, and stop there: the finger may still be
            # moving into the face from a push.
            world = [g.world(q, p) for p in [f_body, *path]]
            return Reference(world[1], np.zeros(2), "transit", plan, world)
        world = [g.world(q, p) for p in path]
        p, v = _along(world, finger_a, st.transit_speed * self.L, dt)
        return Reference(p, v, "transit", plan, world)


def face_changes(phases: Sequence[str]) -> int:
    """Transits begun in a sequence of :attr:`Reference.phase` (each is a change of face)."""
    return sum(1 for a, b in zip(["push", *phases[:-1]], phases, strict=True) if b == "transit" and a != "transit")


def _pose_mismatch(g: PushGeometry, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``error2`` between every pose of ``qa`` (M, 3) and every pose of ``qb`` (K, 3), by one
    matrix product: |pa - pb|^2 + 2 rg^2 (1 - cos(tha - thb))."""
    pa = g.world(qa, g.centroid)
    pb = g.world(qb, g.centroid)
    ca, sa = np.cos(qa[:, 2]), np.sin(qa[:, 2])
    cb, sb = np.cos(qb[:, 2]), np.sin(qb[:, 2])
    rg2 = g.gyration2
    # Centred on the first set's mean so that single precision keeps the small differences.
    o = pa.mean(axis=0)
    pa, pb = pa - o, pb - o
    A = np.column_stack([pa, rg2 * ca, rg2 * sa]).astype(np.float32)
    B = np.column_stack([pb, cb, sb]).astype(np.float32)
    na = (np.sum(pa**2, axis=1) + rg2).astype(np.float32)
    nb = (np.sum(pb**2, axis=1) + rg2).astype(np.float32)
    out = A @ B.T
    out *= np.float32(-2.0)
    out += na[:, None]
    out += nb[None, :]
    return np.maximum(out, np.float32(0.0), out=out)


def _along(path: list[np.ndarray], here: np.ndarray, speed: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The point one step further along the polyline from its start (the finger is near it),
    and the velocity there (slowing to stop at its end)."""
    pts = [np.asarray(here)] + [np.asarray(p) for p in path[1:]]
    seg = [np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    total = float(sum(seg))
    step = min(speed * dt, total)
    # Decelerate over the last stretch (a critically damped finger stops in about 2 steps).
    step = min(step, max(0.4 * total, 0.0))
    left = step
    for a, b, L in zip(pts[:-1], pts[1:], seg, strict=True):
        if left <= L or b is pts[-1]:
            d = (b - a) / L if L > 0 else np.zeros(2)
            p = a + min(left, float(L)) * d
            remaining = total - step
            v = d * min(speed, remaining / (2 * dt)) if remaining > 0 else np.zeros(2)
            return p, v
        left -= L
    return pts[-1], np.zeros(2)


def _pose_args(pose: Vec, finger: Vec) -> tuple[np.ndarray, np.ndarray]:
    pose_a = np.asarray(pose, dtype=float)
    finger_a = np.asarray(finger, dtype=float)
    if pose_a.shape != (3,) or finger_a.shape != (2,) or not (np.all(np.isfinite(pose_a)) and np.all(np.isfinite(finger_a))):
        raise SettingsError("goal: pose must be 3 finite numbers and finger 2")
    return pose_a, finger_a


def _plan_of(d: dict[str, Any]) -> Plan:
    return Plan(tuple(d["face"]), tuple(d["s"]), tuple(d["u"]), float(d["time"]), float(d["error"]))  # type: ignore[arg-type]


def _goal_pose(goal: Vec) -> np.ndarray:
    g = np.asarray(goal, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise SettingsError(f"goal: the goal pose must be 3 finite numbers, got {goal!r}")
    return g


class RustGoalPusher:
    """:class:`GoalPusher`'s contract (``step``, ``plan``, ``error``) on the Rust planner
    (``pushcore::goal``, through :class:`pushpy._native.GoalPlanner`): the same settings, push
    model, search and reference, in f64 throughout and without the GIL."""

    def __init__(self, geometry: PushGeometry, goal: Vec, dt: float, *,
                 workspace: Vec | None = None, finger_box: Vec | None = None,
                 tolerance: float | None = None) -> None:  # fmt: skip
        g = _goal_pose(goal)
        self.geom, self.dt = geometry, float(dt)
        self._native = GoalPlanner(geometry.vertices, geometry.centre, math.sqrt(geometry.c2), geometry.radius, g, dt,
                                   mu=geometry.mu, settings=asdict(geometry.settings), workspace=workspace,
                                   finger_box=finger_box, tolerance=tolerance)  # fmt: skip
        self.L = self._native.size
        self.tol = self._native.tolerance
        self.q_goal = geometry.to_centre(g)
        self.plan_: Plan | None = None

    def error(self, pose: Vec) -> float:
        """The RMS distance of the slider's points from their goal positions."""
        return self._native.error(np.asarray(pose, dtype=float))

    def plan(self, pose: Vec, finger: Vec) -> Plan:
        """The best two pushes from ``pose`` with the finger at ``finger`` (world frame)."""
        self.plan_ = _plan_of(self._native.plan(*_pose_args(pose, finger)))
        return self.plan_

    def step(self, pose: Vec, finger: Vec) -> Reference:
        """Plans from the measured ``pose`` and finger position and returns the finger's
        reference at the next sample."""
        position, velocity, phase, plan, path = self._native.step(*_pose_args(pose, finger))
        p = None if plan is None else _plan_of(plan)
        if p is not None:
            self.plan_ = p
        return Reference(position, velocity, phase, p, list(path))


def make_pusher(geometry: PushGeometry, goal: Vec, dt: float, *, backend: Literal["python", "rust"] | str = DEFAULT_BACKEND,
                workspace: Vec | None = None, finger_box: Vec | None = None,
                tolerance: float | None = None) -> GoalPusher | RustGoalPusher:  # fmt: skip
    """The planner on ``backend`` (:data:`BACKENDS`): :class:`GoalPusher` or :class:`RustGoalPusher`."""
    if backend not in BACKENDS:
        raise SettingsError(f"goal: unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    cls = GoalPusher if backend == "python" else RustGoalPusher
    return cls(geometry, goal, dt, workspace=workspace, finger_box=finger_box, tolerance=tolerance)
