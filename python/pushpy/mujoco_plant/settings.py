"""The MuJoCo scene's settings (:class:`MujocoSettings`, model §10) and their checks."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from pushpy._native import SettingsError, Slider
from pushpy.mujoco_plant.supports import SUPPORT_LAYOUTS, SUPPORT_MAX, polygon_supports

#: Stability bound on the servo: ``omega_n * timestep``.
SERVO_BOUND = 0.6


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    """Settings of the MuJoCo scene (:mod:`pushpy.mujoco_plant`); units in brackets."""

    ring_scale: float = 1.0  # support ring radius / c [-]
    ring_radius: float | None = None  # [m], overrides ring_scale
    n_support: int = 8  # spheres on the ring (rectangle, disk)
    support_radius: float = 0.002  # [m]
    support_layout: str = "ring"  # polygon: "ring" (on its arcs inside the outline) or "grid" (package docs)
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
