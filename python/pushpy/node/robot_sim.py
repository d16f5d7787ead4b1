"""``pushpy robot-sim``: a plant in real time, as a robot would be, behind a :class:`~pushpy.node.Client`.

The plant (the built-in one of model §8 or MuJoCo's of model §10) steps every ``plant_step``
seconds of the monotonic clock (sleep, then a short spin to the instant) and holds the
newest command's velocity. Its **watchdog**, as a robot driver's: when no command has
arrived for ``command_timeout`` seconds, the pusher is commanded zero until one arrives; each
such trip is counted with its reaction time (its instant less the last command's receipt,
ideally ``command_timeout`` plus at most one plant step).

A **camera** (model §13, the settings of ``pushpy._native.sensing_settings`` so cases and names
are the runner's) samples the true poses every ``1 / camera_rate`` seconds (rate 0, "every
control period", is :data:`IDEAL_CAMERA_RATE` here), adds Gaussian noise to the slider's and
the pusher's poses, loses a frame with probability ``drop_rate`` and publishes the rest
``latency`` seconds after sampling, each stamped with its sample time (``time.monotonic()``).
Noise and losses come from one numpy generator seeded with the sensing seed.

The start is the laps runner's nominal one: the slider at ``x*(0)`` plus model §9's offset
``(0, 0.02, 0.1, 0)`` on :meth:`pushpy.Track.eight`, the pusher on the face at ``p``
(built-in plant) or 2 cm behind it (MuJoCo, so the node's approach runs), as ``Sim`` places it.

With a ``goal`` pose it asks the node to push the slider there instead of following the track
(:meth:`~pushpy.node.Client.send_goal`, sent again every :data:`GOAL_RESEND` seconds until the
node's status answers it; a refused goal is reported and the node keeps tracking).

It runs for ``duration`` seconds (or until SIGINT / SIGTERM), then writes into ``out``, each
file atomically: ``robot_sim.json`` (:func:`report`) and ``trace.npz`` (one row per plant
step: ``time`` since the start [s], true ``slider`` and ``pusher`` poses before the step,
``velocity`` applied over it, the applied command's ``track_time`` and ``command_age`` (NaN
without one), ``phase`` (-1 without one), ``watchdog`` (the pusher held at zero because
commands stopped or none came yet) and ``lateness`` of the step [s]).
"""

from __future__ import annotations

import dataclasses
import gc
import io
import json
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

import numpy as np

from pushpy import Plant, Track, _native
from pushpy._files import write_atomic
from pushpy.laps.config import NOMINAL_OFFSET, PLANTS, PUSHERS, SLIDERS, START_GAP, pusher_model
from pushpy.laps.resolve import check_choice, check_number, sensing_dict, settings_dict
from pushpy.node.client import DEFAULT_ENDPOINT, Client
from pushpy.node.wire import DEFAULT_PREFIX, PHASE_NAMES, Command, pose3

#: The camera rate of model §13's "a frame every control period" (rate 0) against the node's 250 Hz.
IDEAL_CAMERA_RATE = 250.0
#: Sleep until this long before a step's instant, then spin (time.sleep overshoots by ~0.1 ms).
SPIN = 3e-4
#: A measurement's publish time is kept this long for the round trip of its command [s].
ROUND_TRIP_WINDOW = 2.0
#: A goal is sent again this often until the node answers it [s].
GOAL_RESEND = 0.25


@dataclasses.dataclass
class RobotSimConfig:
    """What ``pushpy robot-sim`` runs (its flags); units in brackets."""

    plant: str = "builtin"  # builtin | mujoco
    pusher: str = "point"  # point | line
    slider: str = "square"  # square | disk (point pusher)
    duration: float | None = 20.0  # [s]; None: until SIGINT / SIGTERM
    endpoint: str = DEFAULT_ENDPOINT
    prefix: str = DEFAULT_PREFIX
    plant_step: float = 0.001  # [s]
    command_timeout: float = 0.02  # [s] the plant's watchdog
    sensing: str | Mapping[str, Any] | None = None  # a model §13 case or settings (pushpy laps --sensing)
    seed: int = 0  # the sensing seed unless the sensing settings give one
    pusher_start_gap: float | None = None  # [m] default: 0 builtin, 0.02 mujoco
    mujoco: Mapping[str, Any] | None = None  # MujocoSettings fields
    out: str = "out/robot-sim"
    goal: tuple[float, float, float] | None = None  # [m, m, rad] slider goal pose (world); None: the track
    goal_tolerance: tuple[float, float] = (0.0, 0.0)  # [m, rad]; 0: the node's


class _Plant(Protocol):
    def step(self, v: np.ndarray, dt: float) -> None: ...
    def truth(self) -> tuple[np.ndarray, np.ndarray]: ...


class _Builtin:
    def __init__(self, plant: Plant) -> None:
        self.plant = plant

    def step(self, v: np.ndarray, dt: float) -> None:
        self.plant.step(v, dt)

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.plant.slider_pose), np.asarray(self.plant.pusher_pose)


class _Mujoco:
    def __init__(self, plant: Any) -> None:
        self.plant = plant

    def step(self, v: np.ndarray, dt: float) -> None:
        self.plant.step(v, dt)

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        return self.plant.slider_pose(), self.plant.pusher_pose()


@dataclasses.dataclass
class Resolved:
    """A checked :class:`RobotSimConfig` with its camera's full settings."""

    cfg: RobotSimConfig
    sensing: dict[str, Any]  # sensing_settings(): camera_rate, *_std, latency, drop_rate, seed
    camera_rate: float  # [Hz] the rate used (IDEAL_CAMERA_RATE for 0)
    start_gap: float  # [m]

    def as_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self.cfg)
        d.update(sensing=self.sensing, camera_rate=self.camera_rate, pusher_start_gap=self.start_gap,
                 start_offset=list(NOMINAL_OFFSET), mujoco=dict(self.cfg.mujoco or {}) or None)  # fmt: skip
        return d


def resolve(cfg: RobotSimConfig) -> Resolved:
    """Checks ``cfg`` before anything runs (ValueError / SettingsError naming the setting)."""
    check_choice("plant", cfg.plant, PLANTS)
    check_choice("pusher", cfg.pusher, PUSHERS)
    check_choice("slider", cfg.slider, SLIDERS)
    if cfg.slider == "disk" and cfg.pusher != "point":
        raise ValueError("the disk takes the point pusher only (--pusher point)")
    if cfg.duration is not None:
        check_number("duration", cfg.duration, positive=True)
    check_number("plant_step", cfg.plant_step, positive=True)
    if cfg.plant_step > 0.01:
        raise ValueError(f"plant_step must be <= 0.01 s (model §8: <= 1 ms is the plant's own), got {cfg.plant_step}")
    check_number("command_timeout", cfg.command_timeout, positive=True)
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {cfg.seed!r}")
    if cfg.plant == "builtin" and cfg.mujoco is not None:
        raise ValueError("mujoco settings need --plant mujoco")
    settings_dict("mujoco", cfg.mujoco)
    gap = START_GAP[cfg.plant] if cfg.pusher_start_gap is None else cfg.pusher_start_gap
    check_number("pusher_start_gap", gap, nonneg=True)
    if cfg.goal is not None:
        g = pose3("goal", cfg.goal)
        if not all(math.isfinite(x) for x in g):
            raise ValueError(f"goal must be 3 finite numbers, got {cfg.goal!r}")
        tol = tuple(float(x) for x in cfg.goal_tolerance)
        if len(tol) != 2 or not all(math.isfinite(x) and x >= 0 for x in tol):
            raise ValueError(f"goal_tolerance must be 2 numbers >= 0 (0: the node's), got {cfg.goal_tolerance!r}")
    sensing = dict(_native.sensing_settings(sensing_dict(cfg.sensing, cfg.seed), IDEAL_CAMERA_RATE))
    rate = float(sensing["camera_rate"]) or IDEAL_CAMERA_RATE
    return Resolved(cfg=cfg, sensing=sensing, camera_rate=rate, start_gap=float(gap))


def make_plant(r: Resolved) -> _Plant:
    """The plant at the nominal start (module docs)."""
    model = pusher_model(r.cfg.pusher, r.cfg.slider)
    xs, _ = Track.eight().nominal(0.0, model)
    x0 = np.asarray(xs, dtype=float) + np.asarray(NOMINAL_OFFSET)
    if r.cfg.plant == "builtin":
        if r.start_gap > 0:
            raise ValueError("the built-in plant starts with the pusher on the face (pusher_start_gap 0)")
        return _Builtin(Plant(x0, model))
    from pushpy.mujoco_plant import MujocoPlant, MujocoSettings, start_poses

    ms = MujocoSettings.from_mapping(r.cfg.mujoco)
    slider_pose, pusher_pose = start_poses(
        r.cfg.pusher, x0, a=0.09, gap=r.start_gap, tip_radius=ms.tip_radius, slider=model.slider
    )
    return _Mujoco(MujocoPlant(r.cfg.pusher, slider_pose, pusher_pose, slider=model.slider, settings=ms))


class Camera:
    """model §13's camera on the monotonic clock: :meth:`sample` at the frame instants,
    :meth:`due` the frames whose latency has passed."""

    def __init__(self, sensing: Mapping[str, Any], rate: float, duration: float | None = None) -> None:
        self.rate = rate
        # The run's instants are k / rate for k < n_frames: a last loop step that runs late past
        # the end does not count the instant at the end itself as skipped.
        self.n_frames: float = math.inf if duration is None else math.ceil(duration * rate - 1e-9)
        self.latency = float(sensing["latency"])
        self.drop_rate = float(sensing["drop_rate"])
        sp, sa = float(sensing["slider_position_std"]), float(sensing["slider_angle_std"])
        pp, pa = float(sensing["pusher_position_std"]), float(sensing["pusher_angle_std"])
        self.std = np.array([sp, sp, sa, pp, pp, pa])
        self.rng = np.random.default_rng(int(sensing["seed"]))
        self.pending: deque[tuple[float, float, np.ndarray]] = deque()  # (release, stamp, 6 values)
        self.sampled = self.dropped = self.skipped = 0
        self._k = 0

    def sample(self, t0: float, now: float, slider: np.ndarray, pusher: np.ndarray) -> None:
        """Takes the frame of instant ``t0 + k / rate`` if it has come (at most one per call;
        instants the loop fell past are skipped and counted)."""
        if now < t0 + self._k / self.rate:
            return
        k_now = math.floor((now - t0) * self.rate)
        if k_now >= self.n_frames:
            self.skipped += max(0, int(self.n_frames) - self._k)
            self._k = k_now + 1
            return
        self.skipped += max(0, k_now - self._k)
        self._k = k_now + 1
        self.sampled += 1
        noise = self.rng.standard_normal(6) * self.std
        if self.rng.random() < self.drop_rate:
            self.dropped += 1
            return
        self.pending.append((now + self.latency, now, np.concatenate([slider, pusher]) + noise))

    def due(self, now: float) -> list[tuple[float, np.ndarray]]:
        """The frames to publish now: ``(stamp, slider and pusher poses)``."""
        out = []
        while self.pending and self.pending[0][0] <= now:
            _, stamp, v = self.pending.popleft()
            out.append((stamp, v))
        return out


class _Stop:
    """SIGINT / SIGTERM end the run (outputs are written, exit 0); handlers restored after."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Stop:
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handler)
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.event.set()

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def run(
    cfg: RobotSimConfig | Resolved, *, stop: threading.Event | None = None, write: bool = True,
    on_step: Callable[[float], None] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Runs the plant in real time until ``duration``, SIGINT / SIGTERM or ``stop``; writes
    the outputs (unless ``write`` is false) and returns the report (:func:`report`)."""
    r = cfg if isinstance(cfg, Resolved) else resolve(cfg)
    c = r.cfg
    plant = make_plant(r)
    camera = Camera(r.sensing, r.camera_rate, c.duration)
    track = Track.eight()
    period = float(track.period or track.duration)
    dt = c.plant_step
    n_max = math.inf if c.duration is None else round(c.duration / dt)
    arrivals: deque[tuple[Command, float]] = deque()  # appended on the client's thread
    cols: dict[str, list[Any]] = {k: [] for k in ("time", "slider", "pusher", "velocity", "track_time", "command_age",
                                                  "phase", "watchdog", "lateness")}  # fmt: skip
    published: dict[float, float] = {}  # stamp -> publish time, for the round trip
    round_trips: list[float] = []
    stamp_ages: list[float] = []  # command receipt - its measurement's sample time
    trips: list[dict[str, float]] = []
    per_phase: dict[str, int] = {}
    goal: dict[str, Any] | None = None
    if c.goal is not None:
        goal = {"pose": list(c.goal), "tolerance": list(c.goal_tolerance), "seq": None, "sends": 0, "reply": None}
    next_goal = 0  # plant step of the next goal send
    frames_published = 0
    zero = np.zeros(3)
    with _Stop() as sig, Client(c.endpoint, c.prefix, on_command=lambda cmd, t: arrivals.append((cmd, t))) as client:
        stopped = sig.event if stop is None else _Either(sig.event, stop)
        newest: tuple[Command, float] | None = None
        tripped = True  # before the first command the pusher waits at zero: not a trip
        gc.collect()
        gc.disable()  # no collector pauses inside the loop (it allocates no cycles)
        t0 = time.monotonic()
        k = 0
        try:
            while k < n_max and not stopped.is_set():
                target = t0 + k * dt
                _wait_until(target)
                now = time.monotonic()
                while arrivals:
                    cmd, t_recv = arrivals.popleft()
                    newest = (cmd, t_recv)
                    name = PHASE_NAMES.get(cmd.phase, f"unknown({cmd.phase})")
                    per_phase[name] = per_phase.get(name, 0) + 1
                    t_pub = published.pop(cmd.stamp, None)
                    if t_pub is not None:
                        round_trips.append(t_recv - t_pub)
                        stamp_ages.append(t_recv - cmd.stamp)
                if newest is not None and now - newest[1] <= c.command_timeout:
                    v = np.asarray(newest[0].velocity)
                    tripped = False
                    cmd, t_recv = newest
                    tt, age, phase, wd = cmd.track_time, now - t_recv, cmd.phase, False
                else:
                    if not tripped and newest is not None:
                        tripped = True
                        trips.append({"at": now - t0, "reaction": now - newest[1]})
                    v, tt, age, phase, wd = zero, math.nan, math.nan, -1, True
                slider, pusher = plant.truth()
                camera.sample(t0, now, slider, pusher)
                for stamp, frame in camera.due(now):
                    client.publish_measurement(stamp, frame[:3].tolist(), frame[3:].tolist())
                    published[stamp] = time.monotonic()
                    frames_published += 1
                plant.step(v, dt)
                for key, val in (("time", now - t0), ("slider", slider), ("pusher", pusher), ("velocity", v),
                                 ("track_time", tt), ("command_age", age), ("phase", phase), ("watchdog", wd),
                                 ("lateness", now - target)):  # fmt: skip
                    cols[key].append(val)
                if goal is not None and goal["reply"] is None and k >= next_goal:
                    if goal["seq"] is not None:
                        goal["reply"] = client.goal_reply(goal["seq"])
                    if goal["reply"] is None:
                        msg = client.send_goal(c.goal, c.goal_tolerance, seq=goal["seq"])
                        goal["seq"], goal["sends"] = msg.seq, goal["sends"] + 1
                        next_goal = k + max(1, round(GOAL_RESEND / dt))
                if k % 1000 == 0:
                    _forget_old(published, now - ROUND_TRIP_WINDOW)
                    if on_step is not None:
                        on_step(now - t0)
                k += 1
        finally:
            gc.enable()
        elapsed = time.monotonic() - t0
        status = client.status()
        counts = client.counts
        if goal is not None:
            if goal["reply"] is None and goal["seq"] is not None:
                goal["reply"] = client.goal_reply(goal["seq"])
            s_end, _ = plant.truth()
            g = np.asarray(c.goal, dtype=float)
            dth = float((s_end[2] - g[2] + math.pi) % (2 * math.pi) - math.pi)
            goal["final_error"] = [float(np.hypot(*(s_end[:2] - g[:2]))), abs(dth)]
    trace = _arrays(cols)
    rep = report(r, trace, period=period, elapsed=elapsed, trips=trips, per_phase=per_phase, round_trips=round_trips,
                 stamp_ages=stamp_ages, camera=camera, frames_published=frames_published, counts=counts,
                 status=status, goal=goal)  # fmt: skip
    if write:
        out = Path(c.out)
        out.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **trace)  # type: ignore[arg-type]  # numpy's stub types the keywords as allow_pickle
        write_atomic(out / "trace.npz", buf.getvalue())
        write_atomic(out / "robot_sim.json", (json.dumps(rep, indent=2, allow_nan=False) + "\n").encode())
    return rep


class _Either:
    def __init__(self, a: threading.Event, b: threading.Event) -> None:
        self.a, self.b = a, b

    def is_set(self) -> bool:
        return self.a.is_set() or self.b.is_set()


def _wait_until(target: float) -> None:
    left = target - time.monotonic()
    if left > SPIN:
        time.sleep(left - SPIN)
    while time.monotonic() < target:
        time.sleep(0)  # lets the client's threads take the GIL while spinning


def _forget_old(published: dict[float, float], before: float) -> None:
    for stamp in [s for s, t in published.items() if t < before]:
        del published[stamp]


def _arrays(cols: Mapping[str, list[Any]]) -> dict[str, np.ndarray]:
    n = len(cols["time"])
    out: dict[str, np.ndarray] = {}
    for k, v in cols.items():
        if k in ("slider", "pusher", "velocity"):
            out[k] = np.asarray(v, dtype=float).reshape(n, 3)
        elif k == "phase":
            out[k] = np.asarray(v, dtype=np.int16)
        elif k == "watchdog":
            out[k] = np.asarray(v, dtype=bool)
        else:
            out[k] = np.asarray(v, dtype=float)
    return out


def _stats(v: list[float] | np.ndarray) -> dict[str, float | int | None]:
    """n, p50, p99, max of ``v`` [s] (None when empty)."""
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    p50, p99, mx = (float(x) for x in np.percentile(a, [50, 99, 100]))
    return {"n": int(a.size), "p50": p50, "p99": p99, "max": mx}


def tracking(trace: Mapping[str, np.ndarray], period: float, track: Track | None = None) -> dict[str, Any]:
    """Position error ``|(x, y) - (x*, y*)|`` of the true slider against the nominal at the
    applied command's track time advanced by its age (the node's clock runs on meanwhile),
    over the rows with a live command: the whole run and the last lap of track time (a run
    shorter than a lap: its last quarter, as the laps metrics; ``window`` says which)."""
    track = track or Track.eight()
    tt = np.asarray(trace["track_time"]) + np.asarray(trace["command_age"])
    live = np.isfinite(tt)
    if not live.any():
        return {"rows": 0, "window": None, "whole_run": None, "last_lap": None, "lap_s": period}
    tt_live = tt[live]
    nominal = np.asarray(track.pose(tt_live))
    err = np.hypot(trace["slider"][live, 0] - nominal[:, 0], trace["slider"][live, 1] - nominal[:, 1])
    end = float(tt_live.max())
    if end >= period:
        window, w = "last lap", tt_live >= end - period
    else:
        window, w = "last quarter of the run (shorter than a lap)", tt_live >= 0.75 * end
    return {
        "rows": int(live.sum()),
        "track_time_end_s": end,
        "lap_s": period,
        "window": window,
        "whole_run": {"mean_m": float(err.mean()), "max_m": float(err.max())},
        "last_lap": {"mean_m": float(err[w].mean()), "max_m": float(err[w].max())},
    }


def report(
    r: Resolved, trace: Mapping[str, np.ndarray], *, period: float, elapsed: float, trips: list[dict[str, float]],
    per_phase: Mapping[str, int], round_trips: list[float], stamp_ages: list[float], camera: Camera,
    frames_published: int, counts: Mapping[str, int], status: Mapping[str, Any] | None,
    goal: Mapping[str, Any] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """``robot_sim.json``: what ran and what it measured (times in seconds, errors in metres).

    * ``settings``: the config with the camera's full settings and the rate used;
    * ``steps``, ``elapsed_s``, ``loop_lateness_s`` (n, p50, p99, max of each step's start
      past its instant);
    * ``frames``: sampled, dropped (model §13's loss), skipped (instants the loop fell past),
      published, unpublished (still in their latency at the end);
    * ``commands``: received, ignored (malformed), ``per_phase`` counts;
    * ``watchdog``: timeout, ``trips``, ``trip_at_s`` (since the start), ``reaction_s`` (each
      trip's instant less the last command's receipt), ``stopped_steps`` (pusher held at
      zero, the wait for a first command included);
    * ``round_trip_s``: measurement publish to receipt of the first command carrying its
      stamp; ``stamp_to_command_s``: from the frame's sample time instead (adds the latency);
    * ``tracking``: :func:`tracking`;
    * ``node_status``: the node's newest status message (``None`` if none came);
    * ``goal`` (with a goal): ``pose``, ``tolerance``, ``seq``, ``sends``, the node's ``reply``
      (``None``: none came) and the true slider pose's ``final_error`` ``[m, rad]``.
    """
    lateness = trace["lateness"]
    return {
        "settings": r.as_json(),
        "steps": int(lateness.size),
        "elapsed_s": elapsed,
        "loop_lateness_s": _stats(lateness),
        "frames": {
            "sampled": camera.sampled,
            "dropped": camera.dropped,
            "skipped": camera.skipped,
            "published": frames_published,
            "unpublished": len(camera.pending),
        },
        "commands": {
            "received": int(counts.get("commands_received", 0)),
            "ignored": int(counts.get("commands_ignored", 0)),
            "per_phase": dict(sorted(per_phase.items())),
        },
        "watchdog": {
            "timeout_s": r.cfg.command_timeout,
            "trips": len(trips),
            "trip_at_s": [t["at"] for t in trips],
            "reaction_s": [t["reaction"] for t in trips],
            "stopped_steps": int(np.count_nonzero(trace["watchdog"])),
        },
        "round_trip_s": _stats(round_trips),
        "stamp_to_command_s": _stats(stamp_ages),
        "tracking": tracking(trace, period),
        "node_status": _json_safe(status),
        **({"goal": _json_safe(dict(goal))} if goal is not None else {}),
    }


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, Mapping):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    return v


def summary(rep: Mapping[str, Any]) -> str:
    """One line: steps, commands, watchdog trips, round trip, lateness, last-lap error."""

    def ms(v: float | None) -> str:
        return "-" if v is None else f"{1e3 * v:.2f}"

    rt, late, wd = rep["round_trip_s"], rep["loop_lateness_s"], rep["watchdog"]
    tr = rep["tracking"]
    err = "-" if tr["last_lap"] is None else f"{1e3 * tr['last_lap']['mean_m']:.3f} / {1e3 * tr['last_lap']['max_m']:.3f}"
    return (f"robot-sim: {rep['steps']} steps in {rep['elapsed_s']:.1f} s, {rep['commands']['received']} commands, "
            f"{rep['frames']['published']} frames, watchdog trips {wd['trips']}, round trip p50/p99 {ms(rt['p50'])}/"
            f"{ms(rt['p99'])} ms, lateness p99 {ms(late['p99'])} ms, error mean/max {err} mm"
            + _goal_summary(rep.get("goal")))  # fmt: skip


def _goal_summary(goal: Mapping[str, Any] | None) -> str:
    if goal is None:
        return ""
    reply = goal.get("reply")
    if reply is None:
        return ", goal: no answer from the node"
    if not reply.get("accepted"):
        return f", goal refused: {reply.get('reason')}"
    pos, ang = goal.get("final_error") or (math.nan, math.nan)
    return f", goal accepted, final error {1e3 * pos:.1f} mm / {math.degrees(ang):.1f} deg"
