"""The MJCF scene of a :class:`~pushpy.mujoco_plant.MujocoPlant` (model §10): the slider's
geoms, support spheres and inertia, the servoed pusher, the contact pairs and the drawn path."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pushpy.mujoco_plant.supports import polygon_inertia


def scene_xml(plant: Any, track_points: np.ndarray | None) -> str:
    """The MJCF document of ``plant``'s scene (its slider, pusher and settings, as
    :class:`~pushpy.mujoco_plant.MujocoPlant` resolved them), with ``track_points`` drawn."""
    s = plant.settings
    h = s.slider_height
    r_ring = s.ring(plant.c)
    z0 = h / 2 + s.support_radius  # slider body height: spheres' centres at its bottom face
    m = plant.mass
    meshes = ""
    if plant.shape == "polygon":
        # Full precision (the inertia and the grid's mean radius are checked to 1e-9).
        inertia = polygon_inertia(plant.slider, h)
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
            for k, piece in enumerate(plant.pieces)
        )
        slider_geoms = "\n".join(
            f'      <geom name="{g}" type="mesh" mesh="{g}" mass="0" rgba="0.95 0.75 0.2 1"/>' for g in plant.slider_geoms
        )
        supports = "\n".join(
            f'      <geom name="support{k}" type="sphere" size="{s.support_radius}" mass="0" rgba="0.2 0.2 0.2 1" '
            f'pos="{x:.17g} {y:.17g} {-h / 2:.9g}"/>'
            for k, (x, y) in enumerate(plant.support_points)
        )
    else:
        if plant.shape == "disk":
            r = plant.radius
            ixx = iyy = m * (3 * r**2 + h**2) / 12
            izz = m * r**2 / 2
            body = f'type="cylinder" size="{r} {h / 2}"'
        else:
            ixx, iyy, izz = m * (plant.b**2 + h**2) / 12, m * (plant.a**2 + h**2) / 12, m * (plant.a**2 + plant.b**2) / 12
            body = f'type="box" size="{plant.a / 2} {plant.b / 2} {h / 2}"'
        inertial = f'diaginertia="{ixx:.9g} {iyy:.9g} {izz:.9g}"'
        slider_geoms = f'      <geom name="slider_box" {body} mass="0" rgba="0.95 0.75 0.2 1"/>'
        supports = "\n".join(
            f'      <geom name="support{k}" type="sphere" size="{s.support_radius}" mass="0" rgba="0.2 0.2 0.2 1" '
            f'pos="{r_ring * math.cos(2 * math.pi * k / s.n_support):.9g} '
            f'{r_ring * math.sin(2 * math.pi * k / s.n_support):.9g} {-h / 2:.9g}"/>'
            for k in range(s.n_support)
        )
    tip_z = s.support_radius + s.tip_height  # world height of the tips
    offsets = [0.0] if plant.pusher_kind == "point" else [-plant.line_width / 2, plant.line_width / 2]
    tips = "\n".join(
        f'      <geom name="tip{k}" type="sphere" size="{s.tip_radius}" pos="0 {o:.9g} 0" mass="0" rgba="0.85 0.2 0.1 1"/>'
        for k, o in enumerate(offsets)
    )
    bar = ""
    if plant.pusher_kind == "line":
        bar = (
            f'      <geom name="bar" type="box" size="{s.tip_radius * 0.6} {plant.line_width / 2} {s.tip_radius * 0.6}" '
            f'pos="{-s.tip_radius:.9g} 0 0" mass="0" rgba="0.85 0.2 0.1 1" group="1"/>'
        )
    kp, kv = plant.gains()
    names = plant._joint_names()
    hinge = '      <joint name="pusher_theta" type="hinge" axis="0 0 1" damping="0"/>' if len(names) == 3 else ""
    actuators = "\n".join(
        f'    <position name="servo_{n}" joint="{n}" kp="{kp[i]:.9g}" kv="{kv[i]:.9g}" ctrllimited="false"/>'
        for i, n in enumerate(names)
    )
    mp = s.pusher_mass
    ip = plant._pusher_inertia()
    fp = f"{plant.mu_p} {plant.mu_p} 0.005 0.0001 0.0001"
    pairs = "\n".join(
        f'    <pair geom1="tip{k}" geom2="{g}" condim="3" friction="{fp}"/>'
        for k in range(len(offsets))
        for g in plant.slider_geoms
    )
    pairs += "\n" + "\n".join(
        f'    <pair geom1="support{k}" geom2="table" condim="3" friction="{plant.mu_g} {plant.mu_g} 0.005 0.0001 0.0001"/>'
        for k in range(len(plant.support_points))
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
          noslip_iterations="{s.noslip_iterations}" solver="Newton" gravity="0 0 -{plant.gravity}"/>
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
