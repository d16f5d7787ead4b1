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

import os

# Offscreen rendering without a display (Mesa's EGL); a user's own choice wins. Set before
# any submodule imports MuJoCo.
os.environ.setdefault("MUJOCO_GL", "egl")

from pushpy.mujoco_plant.plant import MujocoPlant, quat_yaw  # noqa: E402
from pushpy.mujoco_plant.probes import breakaway, creep, servo_lag, start_poses  # noqa: E402
from pushpy.mujoco_plant.settings import SERVO_BOUND, MujocoSettings  # noqa: E402
from pushpy.mujoco_plant.supports import (  # noqa: E402
    SUPPORT_GRID_MIN,
    SUPPORT_GRID_POINTS,
    SUPPORT_LAYOUTS,
    SUPPORT_MAX,
    polygon_grid_supports,
    polygon_inertia,
    polygon_ring_supports,
    polygon_second_moments,
    polygon_supports,
)

__all__ = [
    "SERVO_BOUND",
    "SUPPORT_GRID_MIN",
    "SUPPORT_GRID_POINTS",
    "SUPPORT_LAYOUTS",
    "SUPPORT_MAX",
    "MujocoPlant",
    "MujocoSettings",
    "breakaway",
    "creep",
    "polygon_grid_supports",
    "polygon_inertia",
    "polygon_ring_supports",
    "polygon_second_moments",
    "polygon_supports",
    "quat_yaw",
    "servo_lag",
    "start_poses",
]
