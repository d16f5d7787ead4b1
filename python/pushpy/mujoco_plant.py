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
import shutil
import subprocess
import tempfile
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pushpy import SettingsError, Slider
from pushpy._extras import MissingExtraError, require

# Offscreen rendering without a display (Mesa's EGL); a user's own choice wins.
os.environ.setdefault("MUJOCO_GL", "egl")

#: Stability bound on the servo: ``omega_n * timestep``.
SERVO_BOUND = 0.6


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    """Settings of the MuJoCo scene (module docs); units in brackets."""

    ring_scale: float = 1.0  # support ring radius / c [-]
    ring_radius: float | None = None  # [m], overrides ring_scale
    n_support: int = 8
    support_radius: float = 0.002  # [m]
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

    def validate(self, c: float, a: float, b: float, *, radius: float | None = None) -> None:
        """Raises :class:`pushpy.SettingsError` for any out-of-range value (``radius``: a
        disk slider, whose support ring must lie inside it)."""

        def need(name: str, v: Any, ok: bool, why: str) -> None:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok:
                raise SettingsError(f"invalid mujoco setting {name} = {v!r}: {why}")

        need("ring_scale", self.ring_scale, self.ring_scale > 0, "must be > 0")
        r = self.ring(c)
        need("ring_radius", r, r > 0, "must be > 0")
        inner = radius if radius is not None else 0.5 * min(a, b)
        if r + self.support_radius > inner:
            raise SettingsError(
                f"invalid mujoco setting ring_radius = {r:.4g} m: the support ring must lie inside the slider"
            )
        if not isinstance(self.n_support, int) or isinstance(self.n_support, bool) or not 3 <= self.n_support <= 64:
            raise SettingsError(f"invalid mujoco setting n_support = {self.n_support!r}: must be an integer in [3, 64]")
        need("support_radius", self.support_radius, 0 < self.support_radius <= 0.01, "must be in (0, 0.01] m")
        need("slider_height", self.slider_height, 0.005 <= self.slider_height <= 0.5, "must be in [0.005, 0.5] m")
        for name in ("mu_p", "mu_g"):
            v = getattr(self, name)
            if v is not None:
                need(name, v, 0 < v <= 1, "must be in (0, 1]")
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

    def ring(self, c: float) -> float:
        """The support ring radius [m]."""
        return float(self.ring_radius) if self.ring_radius is not None else self.ring_scale * c


def quat_yaw(q: Sequence[float]) -> float:
    """Yaw of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class MujocoPlant:
    """The MuJoCo scene of model §10 behind the plant protocol of :class:`pushpy.Sim`.

    Args:
        pusher: ``"point"`` or ``"line"``.
        slider_pose: start pose ``(x, y, theta)`` of the slider.
        pusher_pose: start pose ``(x, y, theta)`` of the pusher's reference point.
        slider: the slider's parameters (:class:`pushpy.Slider`); its ``pressure_scale`` is
            ignored (a pressure mismatch is a ring radius here).
        mu_p: pusher-slider friction (``settings.mu_p`` overrides it).
        line_width: distance of the line pusher's two tips [m].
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
        self.settings.validate(self.c, self.a, self.b, radius=self.radius if self.shape == "disk" else None)
        if not 0 < line_width < self.b:
            raise SettingsError(f"invalid line_width = {line_width!r}: must be in (0, b)")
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
        self._box_id = self.model.geom("slider_box").id
        self.place(slider_pose, pusher_pose)

    # ---- scene ----

    @property
    def n_tips(self) -> int:
        return 1 if self.pusher_kind == "point" else 2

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
        if self.shape == "disk":
            r = self.radius
            ixx = iyy = m * (3 * r**2 + h**2) / 12
            izz = m * r**2 / 2
            body = f'type="cylinder" size="{r} {h / 2}"'
        else:
            ixx, iyy, izz = m * (self.b**2 + h**2) / 12, m * (self.a**2 + h**2) / 12, m * (self.a**2 + self.b**2) / 12
            body = f'type="box" size="{self.a / 2} {self.b / 2} {h / 2}"'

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
            f'    <pair geom1="tip{k}" geom2="slider_box" condim="3" friction="{fp}"/>' for k in range(len(offsets))
        )
        pairs += "\n" + "\n".join(
            f'    <pair geom1="support{k}" geom2="table" condim="3" friction="{self.mu_g} {self.mu_g} 0.005 0.0001 0.0001"/>'
            for k in range(s.n_support)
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
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="2 2 0.01" material="grid"/>
{path}
    <body name="slider" pos="0 0 {z0:.9g}">
      <freejoint name="slider"/>
      <inertial pos="0 0 0" mass="{m}" diaginertia="{ixx:.9g} {iyy:.9g} {izz:.9g}"/>
      <geom name="slider_box" {body} mass="0" rgba="0.95 0.75 0.2 1"/>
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
        or to the disk, ``|q| - r - r_tip``."""
        out = []
        for e in self.tips():
            qx, qy = self._body(e)
            if self.shape == "disk":
                out.append(math.hypot(qx, qy) - self.radius - self.tip_radius)
            else:
                out.append(-self.a / 2 - self.tip_radius - qx)
        return out

    def geometry(self) -> tuple[float, float]:
        """``(p, gap)`` from the true poses: the reference point's contact coordinate (body y,
        or the disk's angle ``atan2(q.y, -q.x)``) and the smallest tip gap (as the built-in
        plant's ``gap`` and the controller's contact test, model §12)."""
        qx, qy = self._body(self.pusher_pose()[:2])
        p = math.atan2(qy, -qx) if self.shape == "disk" else qy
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
        """Total normal force between pusher tips and slider [N]."""
        mj, d = self._mj, self.data
        total = 0.0
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            if {con.geom1, con.geom2} & {self._box_id} and ({con.geom1, con.geom2} & set(self._tip_ids)):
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
            # Along the contact's inward normal (body x on the square's face).
            n = (math.cos(p), -math.sin(p)) if self.shape == "disk" else (1.0, 0.0)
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


def ffmpeg_exe() -> str | None:
    """An ffmpeg binary: imageio-ffmpeg's, else the system's."""
    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:  # noqa: BLE001 - any failure means "not available"
        return shutil.which("ffmpeg")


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
    side ``a``), or along the disk's normal at ``phi`` (``slider`` a disk)."""
    x, y, th, p = (float(v) for v in x0)
    if slider is not None and slider.shape == "disk":
        fr = slider.frame(p)
        off = tip_radius + gap
        bx, by = fr["r"][0] - fr["n"][0] * off, fr["r"][1] - fr["n"][1] * off
    else:
        bx, by = -a / 2 - tip_radius - gap, p
    c, s = math.cos(th), math.sin(th)
    return (x, y, th), (x + c * bx - s * by, y + s * bx + c * by, th)


# ---------------------------------------------------------------------------------------
# Calibration: measurements of the scene (tests/test_mujoco.py compares them with model §1)


def _free_slider(settings: MujocoSettings | Mapping[str, Any] | None = None) -> MujocoPlant:
    """A plant whose pusher is parked far from the slider."""
    return MujocoPlant("point", (0.0, 0.0, 0.0), (-0.5, 0.0, 0.0), settings=settings)


def breakaway(
    kind: str, *, direction: float = 0.0, settings: MujocoSettings | Mapping[str, Any] | None = None,
    ramp: float = 0.05, speed: float = 1e-3,
) -> float:  # fmt: skip
    """The load at which the slider starts to slip, over ``f_max`` (``kind="force"``, a
    horizontal force at the centre at angle ``direction``) or over ``m_max`` (``"moment"``, a
    pure torque): a ramp from 0.8 of the nominal value rising by ``ramp`` of it per second,
    until the slider moves at ``speed`` [m/s] (the moment's speed at radius ``c``)."""
    pl = _free_slider(settings)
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
    fraction: float = 0.5, *, settings: MujocoSettings | Mapping[str, Any] | None = None, seconds: float = 1.0
) -> float:
    """Slider speed [m/s] under a constant force of ``fraction * f_max`` (after 0.5 s to settle)."""
    pl = _free_slider(settings)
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
