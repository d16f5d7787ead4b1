"""The MuJoCo plant (model §10): the scene built from the slider and pusher, stepped behind
the plant protocol of :class:`pushpy.Sim`, and its state, contacts and measurements read out."""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pushpy._extras import require
from pushpy._native import SettingsError, Slider
from pushpy.mujoco_plant.scene import scene_xml
from pushpy.mujoco_plant.settings import MujocoSettings
from pushpy.mujoco_plant.supports import polygon_inertia, polygon_supports
from pushpy.mujoco_plant.video import VideoRecorder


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
        self.xml = scene_xml(self, track_points)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        self._rng = np.random.default_rng(self.settings.seed)
        self._queue: deque[tuple[float, np.ndarray]] = deque()
        self._active = np.zeros(3)
        self.time = 0.0
        self._recorder: VideoRecorder | None = None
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
        self._recorder = VideoRecorder(self, Path(path), fps=fps, speedup=speedup, size=size)

    def close(self) -> Path | None:
        """Finishes the video, if any; returns its path."""
        rec, self._recorder = self._recorder, None
        return rec.finish() if rec is not None else None

    def abort_video(self) -> None:
        """Stops recording and removes the unfinished video, if any."""
        rec, self._recorder = self._recorder, None
        if rec is not None:
            rec.abort()
