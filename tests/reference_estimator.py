"""An independent numpy reference of the offset-free estimator (crates/pushcore/src/estimator.rs).

Written from that module's docs, not from its code: augmented state
z = [x, y, theta, p, d_x, d_y, d_omega, d_p], process g(z, v) from the quasi-static
resolution of the commanded pusher velocity, explicit midpoint substeps with the exact
derivative of the midpoint map for the covariance, a five-row measurement (slider pose and
pusher reference point), Joseph-form update, chi-square gate, resets.

The resolution of a commanded velocity is written here in closed form for the point pusher
on the rectangle (the motion cone of the ellipsoidal limit surface, model §1-3); for other
pushers a resolution function can be passed in (e.g. ``pushpy.resolve_velocity``), which
then checks only the filter, not the mechanics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

TIME_EPS = 1e-9
FD_STEP = 1e-6
OMEGA_TAU = 1.75


def wrap(a: float) -> float:
    """Wraps to (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass
class Square:
    """The paper's square slider with the point pusher (model §1-2)."""

    a: float = 0.09
    b: float = 0.09
    mass: float = 0.827
    g: float = 9.81
    mu_g: float = 0.35
    mu_p: float = 0.3

    @property
    def p_max(self) -> float:
        return 0.5 * self.b

    def limit_surface(self) -> tuple[float, float]:
        f_max = self.mu_g * self.mass * self.g
        m_max = self.mu_g * self.mass * self.g * self.a * (math.sqrt(2.0) + math.log(1.0 + math.sqrt(2.0))) / 6.0
        return 2.0 / f_max**2, 2.0 / m_max**2

    def frame(self, s: float):
        """Boundary point r, inward normal n, dr/ds, dn/ds at contact coordinate s."""
        return np.array([-0.5 * self.a, s]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.zeros(2)

    def locate_s(self, q, tip_radius: float) -> float:
        return float(q[1])

    def resolve(self, x, v) -> tuple[np.ndarray, float]:
        """Body twist and p-dot of a flush point pusher moving at world velocity v (motion cone)."""
        a11, a33 = self.limit_surface()
        th, p = x[2], x[3]
        c, s = math.cos(th), math.sin(th)
        vb = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])
        jac = np.array([[1.0, 0.0, -p], [0.0, 1.0, -0.5 * self.a]])
        amat = np.diag([a11, a11, a33])
        m = jac @ amat @ jac.T
        if vb[0] <= 0.0:
            f = np.zeros(2)
        else:
            f = np.linalg.solve(m, vb)
            if not (f[0] >= 0.0 and abs(f[1]) <= self.mu_p * f[0]):
                sg = 1.0 if f[1] > 0.0 else -1.0
                fn = vb[0] / (m[0, 0] + sg * self.mu_p * m[0, 1])
                f = np.array([fn, sg * self.mu_p * fn])
        t = amat @ jac.T @ f
        # Material point velocity at r = (-a/2, p): t_xy + omega x r = (t_x - omega r_y, t_y + omega r_x).
        vm = np.array([t[0] - t[2] * p, t[1] - t[2] * 0.5 * self.a])
        pdot = vb[1] - vm[1]
        return t, float(pdot)


@dataclass
class Settings:
    """The estimator's settings (defaults of EstimatorSettings for the point pusher)."""

    sigma_slider_pos: float = 5e-4
    sigma_slider_angle: float = 0.01
    sigma_pusher_pos: float = 2e-4
    rate: float = 250.0
    time_constant: float = 1.0
    position_noise: float = 1e-2
    contact_noise: float = 1e-4
    angle_noise: float = 2e-3
    initial_disturbance_std: tuple = (2e-3, 2e-3, 2e-2, 2e-3)
    max_velocity: float = 0.02
    max_rate: float = 0.2
    reset_jump: float = 0.01
    gate: float = 100.0
    max_rejections: int = 5
    latency_compensation: bool = True
    max_substep: float = 4e-3
    tip_radius: float = 0.0


@dataclass
class ReferenceEstimator:
    """The filter; ``resolve(x, v) -> (twist, pdot)`` defaults to the slider's own."""

    slider: Square = field(default_factory=Square)
    s: Settings = field(default_factory=Settings)
    resolve: Callable | None = None

    def __post_init__(self) -> None:
        s = self.s
        _, _, dr, dn = self.slider.frame(0.0)
        dq = float(np.hypot(*(dr - s.tip_radius * dn)))
        sigma_c = math.hypot(s.sigma_slider_pos, s.sigma_pusher_pos) / dq
        w2 = (OMEGA_TAU / s.time_constant) ** 2
        qd = [
            sig * w2 / math.sqrt(s.rate) for sig in (s.sigma_slider_pos, s.sigma_slider_pos, s.sigma_slider_angle, sigma_c)
        ]
        base = [s.position_noise**2, s.position_noise**2, s.angle_noise**2, s.contact_noise**2]
        self.q_contact = np.array(base + [q * q for q in qd])
        self.q_free = np.array(base + [0.0] * 4)
        sd = s.initial_disturbance_std
        self.p0 = np.diag(np.array([s.sigma_slider_pos, s.sigma_slider_pos, s.sigma_slider_angle, sigma_c, *sd]) ** 2)
        self.r = np.diag([s.sigma_slider_pos**2] * 2 + [s.sigma_slider_angle**2] + [s.sigma_pusher_pos**2] * 2)
        self.commands: list[tuple[float, np.ndarray, bool]] = []
        self.t = math.nan
        self.z: np.ndarray | None = None
        self.p: np.ndarray | None = None
        self.rejections = 0
        self.pending_reset = False
        if self.resolve is None:
            self.resolve = self.slider.resolve

    # -- commands -----------------------------------------------------------------------
    def record_command(self, t: float, v, in_contact: bool = True) -> None:
        v = np.asarray(v, dtype=float)
        if self.commands and abs(t - self.commands[-1][0]) <= TIME_EPS:
            self.commands[-1] = (self.commands[-1][0], v, in_contact)
        elif not self.commands or t > self.commands[-1][0]:
            self.commands.append((t, v, in_contact))

    def _at(self, tau: float):
        cur = (-math.inf, np.zeros(3), True)
        for c in self.commands:
            if c[0] <= tau + TIME_EPS:
                cur = c
            else:
                return cur, c[0]
        return cur, math.inf

    # -- model --------------------------------------------------------------------------
    def g(self, z, v) -> np.ndarray:
        pm = self.slider.p_max
        x = np.array([z[0], z[1], z[2], min(max(z[3], -pm), pm)])
        t, pdot = self.resolve(x, v)
        c, s = math.cos(z[2]), math.sin(z[2])
        bx, by = t[0] + z[4], t[1] + z[5]
        return np.array([c * bx - s * by, s * bx + c * by, t[2] + z[6], pdot + z[7], 0, 0, 0, 0], dtype=float)

    def big_g(self, z, v) -> np.ndarray:
        gm = np.zeros((8, 8))
        for j in (2, 3):
            zp, zm = z.copy(), z.copy()
            zp[j] += FD_STEP
            zm[j] -= FD_STEP
            gm[:, j] = (self.g(zp, v) - self.g(zm, v)) / (2.0 * FD_STEP)
        c, s = math.cos(z[2]), math.sin(z[2])
        gm[0, 4], gm[0, 5], gm[1, 4], gm[1, 5] = c, -s, s, c
        gm[2, 6] = gm[3, 7] = 1.0
        return gm

    def predict(self, z, p, t0: float, t1: float):
        z = z.copy()
        p = None if p is None else p.copy()
        tau = t0
        eye = np.eye(8)
        while tau < t1 - TIME_EPS:
            (_, v, contact), t_next = self._at(tau)
            end = min(t_next, t1)
            n = max(1, math.ceil((end - tau) / self.s.max_substep - 1e-9))
            h = (end - tau) / n
            for _ in range(n):
                if not contact:
                    if p is not None:
                        p = p + np.diag(self.q_free * h)
                    continue
                g0 = self.g(z, v)
                zm = z + 0.5 * h * g0
                g1 = self.g(zm, v)
                if p is not None:
                    f = eye + h * self.big_g(zm, v) @ (eye + 0.5 * h * self.big_g(z, v))
                    pn = f @ p @ f.T + np.diag(self.q_contact * h)
                    p = 0.5 * (pn + pn.T)
                z = z + h * g1
            tau = end
        return z, p

    def h(self, z):
        rt = self.s.tip_radius
        r, n, dr, dn = self.slider.frame(z[3])
        q, dq = r - rt * n, dr - rt * dn
        c, s = math.cos(z[2]), math.sin(z[2])
        rot = np.array([[c, -s], [s, c]])
        drot = np.array([[-s, -c], [c, -s]])
        y = np.concatenate([z[:3], z[:2] + rot @ q])
        hm = np.zeros((5, 8))
        hm[0, 0] = hm[1, 1] = hm[2, 2] = hm[3, 0] = hm[4, 1] = 1.0
        hm[3:5, 2] = drot @ q
        hm[3:5, 3] = rot @ dq
        return y, hm

    # -- frames -------------------------------------------------------------------------
    def measured_state(self, slider, pusher) -> np.ndarray:
        c, s = math.cos(slider[2]), math.sin(slider[2])
        d = np.asarray(pusher[:2]) - np.asarray(slider[:2])
        q = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        pm = self.slider.p_max
        p = min(max(self.slider.locate_s(q, self.s.tip_radius), -pm), pm)
        return np.array([slider[0], slider[1], slider[2], p])

    def _reinit(self, t, slider, pusher, status):
        self.z = np.concatenate([self.measured_state(slider, pusher), np.zeros(4)])
        self.p = self.p0.copy()
        self.t = t
        self.rejections = 0
        self.pending_reset = False
        self._prune()
        return status

    def _prune(self):
        while len(self.commands) >= 2 and self.commands[1][0] <= self.t + TIME_EPS:
            self.commands.pop(0)

    def reset(self) -> None:
        if self.z is not None:
            self.pending_reset = True
        self.z = None

    def update(self, t, slider, pusher, in_contact: bool = True) -> str:
        vals = [t, *slider, *pusher]
        if not all(math.isfinite(x) for x in vals):
            return "non_finite"
        if math.isfinite(self.t):
            if abs(t - self.t) <= TIME_EPS:
                return "duplicate"
            if t < self.t:
                return "out_of_order"
        if self.z is None:
            return self._reinit(t, slider, pusher, "reset_requested" if self.pending_reset else "initialized")
        if not in_contact:
            return self._reinit(t, slider, pusher, "reset_no_contact")
        self.z, self.p = self.predict(self.z, self.p, self.t, t)
        self.t = t
        self._prune()
        y = np.array([slider[0], slider[1], slider[2], pusher[0], pusher[1]], dtype=float)
        hz, hm = self.h(self.z)
        nu = y - hz
        nu[2] = wrap(nu[2])
        s_mat = hm @ self.p @ hm.T + self.r
        nis = float(nu @ np.linalg.solve(s_mat, nu))
        if math.hypot(nu[0], nu[1]) > self.s.reset_jump:
            return self._reinit(t, slider, pusher, "reset_jump")
        if not nis <= self.s.gate:
            self.rejections += 1
            if self.rejections > self.s.max_rejections:
                return self._reinit(t, slider, pusher, "reset_outliers")
            return "rejected"
        self.rejections = 0
        k = np.linalg.solve(s_mat, hm @ self.p).T
        self.z = self.z + k @ nu
        ikh = np.eye(8) - k @ hm
        pn = ikh @ self.p @ ikh.T + k @ self.r @ k.T
        self.p = 0.5 * (pn + pn.T)
        b = [self.s.max_velocity, self.s.max_velocity, self.s.max_rate, self.s.max_velocity]
        self.z[4:] = np.clip(self.z[4:], -np.array(b), np.array(b))
        return "updated"

    def estimate(self, t: float):
        if self.z is None:
            return None
        z = self.z
        if self.s.latency_compensation and t > self.t + TIME_EPS:
            z, _ = self.predict(self.z, None, self.t, t)
        return z[:4].copy(), z[4:].copy()
