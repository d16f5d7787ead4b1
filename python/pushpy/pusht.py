"""The Push-T benchmark (gym-pusht), driven unmodified by pushpy's goal-pose pusher.

:class:`PushTPolicy` reads, once per episode, what the environment defines: the T's outline
(its two rectangles), mass, moment and centre of gravity, the agent's radius and PD gains,
the walls and the goal pose. After that it acts on the state observation alone
(``[agent_x, agent_y, block_x, block_y, block_angle]``), its action the agent's target
position at the environment's control rate::

    import gymnasium as gym
    import gym_pusht  # noqa: F401  (registers the environment)
    from pushpy.pusht import PushTPolicy

    env = gym.make("gym_pusht/PushT-v0", obs_type="state")
    obs, info = env.reset(seed=0)
    policy = PushTPolicy.from_env(env)
    policy.reset(obs)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break

The environment's physics as its source gives it (model §15): pymunk with space damping 0 (a
dynamic body's velocity is dropped at every 10 ms substep, so the T moves quasi-statically,
its limit surface the mass matrix about its centre of gravity, ``c = sqrt(I / m)``), shapes
without friction (the finger pushes along a face's normal only), and a kinematic agent that
follows its target through ``v += (k_p (a - p) - k_v v) dt`` at every substep. The agent is
not moved by contacts, so the policy knows its velocity exactly from its own actions, and it
inverts that linear system to put the agent where the plan wants it at the next step.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pushpy._native import SettingsError
from pushpy.goal import DEFAULT_BACKEND, GoalPusher, PushGeometry, Reference, RustGoalPusher, Settings, make_pusher

__all__ = ["AgentModel", "PushTPolicy"]


class AgentModel:
    """The agent's PD loop over one control step: ``x' = Phi x + Gamma a`` per axis, with the
    state ``x = (position, velocity)`` and ``a`` the target held for ``substeps`` substeps."""

    def __init__(self, k_p: float, k_v: float, dt: float, substeps: int) -> None:
        M = np.array([[1.0 - k_p * dt * dt, dt * (1.0 - k_v * dt)], [-k_p * dt, 1.0 - k_v * dt]])
        B = np.array([k_p * dt * dt, k_p * dt])
        Phi, Gam = np.eye(2), np.zeros(2)
        for _ in range(substeps):
            Phi, Gam = M @ Phi, M @ Gam + B
        self.Phi, self.Gamma = Phi, Gam
        self.period = dt * substeps

    def predict(self, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p2 = self.Phi[0, 0] * p + self.Phi[0, 1] * v + self.Gamma[0] * a
        v2 = self.Phi[1, 0] * p + self.Phi[1, 1] * v + self.Gamma[1] * a
        return p2, v2

    def action(self, p: np.ndarray, v: np.ndarray, p_ref: np.ndarray, v_ref: np.ndarray, w: float) -> np.ndarray:
        """The target that puts the agent nearest ``p_ref`` with velocity nearest ``v_ref``
        (weight ``w`` [s^2]) at the end of the step."""
        fp = self.Phi[0, 0] * p + self.Phi[0, 1] * v
        fv = self.Phi[1, 0] * p + self.Phi[1, 1] * v
        gp, gv = self.Gamma
        return (gp * (p_ref - fp) + w * gv * (v_ref - fv)) / (gp * gp + w * gv * gv)


class PushTPolicy:
    """pushpy's goal-pose pusher as a Push-T policy (see the module's docstring)."""

    def __init__(self, geometry: PushGeometry, goal: np.ndarray, agent: AgentModel, *,
                 workspace: tuple[float, float, float, float], action_box: tuple[float, float, float, float],
                 backend: str = DEFAULT_BACKEND) -> None:  # fmt: skip
        self.geometry, self.goal, self.agent = geometry, np.asarray(goal, dtype=float), agent
        self.workspace, self.action_box = workspace, action_box
        self.backend = backend
        self._pusher: GoalPusher | RustGoalPusher | None = None
        self._p = np.zeros(2)
        self._v = np.zeros(2)
        self.last: Reference | None = None

    @classmethod
    def from_env(cls, env: Any, settings: Settings | dict[str, Any] | None = None, *,
                 backend: str = DEFAULT_BACKEND) -> PushTPolicy:  # fmt: skip
        """Reads the T, the agent, the walls and the goal from a gym-pusht environment;
        ``backend`` the planner's implementation (``pushpy.goal.BACKENDS``)."""
        import pymunk
        import shapely.geometry as sg
        from shapely.ops import unary_union

        u = env.unwrapped
        if not hasattr(u, "block") or not hasattr(u, "agent"):
            env.reset(seed=0)  # the bodies exist after the first reset
        block, agent = u.block, u.agent
        polys = [sg.Polygon([tuple(v) for v in s.get_vertices()]) for s in block.shapes if isinstance(s, pymunk.Poly)]
        if not polys:
            raise SettingsError("Push-T: the block has no polygon shapes")
        outline = unary_union(polys)
        if outline.geom_type != "Polygon":
            raise SettingsError("Push-T: the block's shapes do not form one outline")
        vertices = np.asarray(outline.exterior.coords)[:-1]
        radius = max(s.radius for s in agent.shapes if isinstance(s, pymunk.Circle))
        c = math.sqrt(float(block.moment) / float(block.mass))
        st = settings if isinstance(settings, Settings) else Settings.from_dict(settings)
        geometry = PushGeometry(vertices, tuple(block.center_of_gravity), c, float(radius), st)
        substeps = int(round(1.0 / (u.dt * u.control_hz)))
        model = AgentModel(float(u.k_p), float(u.k_v), float(u.dt), substeps)
        # The walls are segments of the static body; the slider stays inside their inner faces.
        walls = [s for s in u.space.static_body.shapes if isinstance(s, pymunk.Segment)]
        if walls:
            xs = [p.x for s in walls for p in (s.a, s.b)]
            ys = [p.y for s in walls for p in (s.a, s.b)]
            rad = max(s.radius for s in walls)
            workspace = (min(xs) + rad, min(ys) + rad, max(xs) - rad, max(ys) - rad)
        else:
            workspace = (-math.inf, -math.inf, math.inf, math.inf)
        lo, hi = np.asarray(env.action_space.low, dtype=float), np.asarray(env.action_space.high, dtype=float)
        box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        return cls(geometry, np.asarray(u.goal_pose, dtype=float), model, workspace=workspace, action_box=box,
                   backend=backend)  # fmt: skip

    def reset(self, obs: np.ndarray) -> None:
        """Starts an episode from its first observation (the agent at rest)."""
        obs = self._check(obs)
        self._p = obs[:2].copy()
        self._v = np.zeros(2)
        margin = 1.0
        x0, y0, x1, y1 = self.workspace
        # The agent's references stay a little inside the action box: a target clipped at its
        # edge would not bring the agent where the plan wants it.
        r = self.geometry.radius
        a0, b0, a1, b1 = self.action_box
        self._pusher = make_pusher(self.geometry, self.goal, self.agent.period, backend=self.backend,
                                   workspace=(x0 + margin, y0 + margin, x1 - margin, y1 - margin),
                                   finger_box=(a0 + r, b0 + r, a1 - r, b1 - r))  # fmt: skip
        self.last = None

    def _check(self, obs: np.ndarray) -> np.ndarray:
        a = np.asarray(obs, dtype=float)
        if a.shape != (5,) or not np.all(np.isfinite(a)):
            raise SettingsError(f"Push-T: the state observation must be 5 finite numbers, got {obs!r}")
        return a

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action (the agent's target position) for the state observation ``obs``."""
        obs = self._check(obs)
        if self._pusher is None:
            self.reset(obs)
        assert self._pusher is not None
        p = obs[:2]
        # The agent's velocity follows from its last target; its position is observed.
        v = self._v
        ref = self._pusher.step(obs[2:5], p)
        self.last = ref
        a = self.agent.action(p, v, ref.position, ref.velocity, w=(0.5 * self.agent.period) ** 2)
        x0, y0, x1, y1 = self.action_box
        a = np.clip(a, [x0, y0], [x1, y1])
        _, self._v = self.agent.predict(p, v, a)
        return a.astype(np.float32)
