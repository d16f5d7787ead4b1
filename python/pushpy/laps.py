"""Closed-loop laps of the 8-track (SPEC §9): scenarios, metrics, outputs.

A run is described by a :class:`LapsConfig` (the CLI flags of ``pushpy laps``, or the keys
of a scenario JSON file); :func:`run` simulates it with :class:`pushpy.Sim` and writes, into
``config.out``: ``metrics.json``, ``metrics.md``, four PNGs and ``run.mcap``. Nothing is
written before the simulation completes, and the outputs are built in a staging directory
inside ``out`` and moved into place one by one with ``os.replace``, so an interrupted or
failed run leaves neither half-written files nor temporaries behind.

Scenarios:

* ``nominal``: the SPEC §9 start offset ``(0, 20 mm, 0.1 rad, 0)``, no pushes, 7 laps.
* ``perturbed``: starts on the track (zero offset, so every error is a push's), one lap by
  default, and four pushes per lap at 1/8, 3/8, 5/8 and 7/8 of it. Each push moves the
  slider 15 mm sideways (perpendicular to the nominal heading at that instant) and turns it
  by 0.1 rad, with alternating sign (+, -, +, -); the pusher stays put, so the contact
  point moves along the face.
* ``mismatch``: the nominal start, with the plant's own ``mu_p`` = 0.2 and ``c`` scaled by
  1.1 (the controller keeps the paper's 0.3 and 1.0) unless ``plant_mu_p`` / ``plant_c``
  say otherwise. The plant overrides apply in any scenario.

Plants (``plant``): ``builtin`` (SPEC §8, the pusher starts touching the face) or ``mujoco``
(SPEC §10, :mod:`pushpy.mujoco_plant`; the pusher starts ``pusher_start_gap`` = 2 cm behind
the face, so every run exercises the approach of SPEC §12). On MuJoCo, ``plant_c`` scales
the support ring's radius (a pressure mismatch), ``plant_mu_p`` sets the pusher-slider
friction, and ``mujoco`` holds any other :class:`pushpy.mujoco_plant.MujocoSettings` field.
Every controller runs behind the robot layer (``robot``: limits, contact detection,
approach; :class:`pushpy.Robot`).

The learned controller's model must have been labelled with the run's MPC settings, slider
and pusher (:class:`pushpy.LearnedMpc`); :func:`resolve` refuses a mismatch with
:class:`pushpy.ModelMismatchError` before anything runs, unless ``allow_model_mismatch``:
then the run warns (:class:`pushpy.ModelMismatchWarning`) and its metrics list what was
accepted under ``model_mismatch`` (the metrics table gets a row for it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pushpy import (
    LearnedMpc,
    LinePusher,
    ModelMismatchWarning,
    Mpc,
    PointPusher,
    Robot,
    SettingsError,
    Sim,
    Slider,
    Track,
    write_mcap,
)

PUSHERS = ("point", "line")
SLIDERS = ("square", "disk")
PLANTS = ("builtin", "mujoco")
#: Default gap between pusher and face at the start [m], per plant.
START_GAP = {"builtin": 0.0, "mujoco": 0.02}
CONTROLLERS = ("learned", "miqp", "fom", "stick")
SCENARIOS = ("nominal", "perturbed", "mismatch")

NOMINAL_OFFSET = (0.0, 0.02, 0.1, 0.0)
#: Perturbed scenario: pushes at these fractions of each lap, lateral offset [m], turn [rad].
PUSH_FRACTIONS = (1 / 8, 3 / 8, 5 / 8, 7 / 8)
PUSH_LATERAL = 0.015
PUSH_TURN = 0.1
#: Mismatch scenario defaults for the plant.
MISMATCH_MU_P = 0.2
MISMATCH_C_SCALE = 1.1
#: Orientation noise per metre of position noise when not given: one over the half-width of
#: the slider, so a noisy corner moves about as much as the noisy centre.
NOISE_THETA_PER_M = 1 / 0.045
#: Recovery: the position error must be back under this and stay so for RECOVERY_HOLD.
RECOVERY_THRESHOLD = 0.005
RECOVERY_HOLD = 0.5
DEFAULT_RATE = {"miqp": 20.0}
CHUNK = 1.0  # simulated seconds per Sim.advance call (progress and Ctrl-C granularity)


@dataclasses.dataclass
class LapsConfig:
    """One closed-loop run. ``None`` means "the scenario's default"; units in brackets."""

    pusher: str = "point"
    controller: str = "learned"
    slider: str = "square"  # square (SPEC §1) or disk (SPEC §11, point pusher only)
    model: str | None = None  # weights file; default models/{pusher}.safetensors (disk: point-disk)
    laps: float | None = None  # default 7 (nominal, mismatch) or 1 (perturbed)
    duration: float | None = None  # [s], overrides laps
    rate: float | None = None  # [Hz], default 250 (miqp: 20)
    scenario: str = "nominal"
    plant_mu_p: float | None = None
    plant_c: float | None = None  # scale of the plant's c (its pressure_scale)
    noise: float = 0.0  # pose noise std, position [m]
    noise_theta: float | None = None  # [rad], default noise / 0.045
    latency: float | None = None  # [s]
    latency_periods: float | None = None  # [control periods], alternative to latency
    pushes: str | Sequence[Sequence[float]] | None = None  # "t:dx:dy:dtheta,..." or rows
    seed: int = 0
    mpc: Mapping[str, Any] | None = None  # MpcSettings overrides, e.g. {"q": [30, 30, 1, 3000]}
    plant: str = "builtin"  # builtin or mujoco
    mujoco: Mapping[str, Any] | None = None  # MujocoSettings overrides
    robot: Mapping[str, Any] | None = None  # RobotSettings overrides (limits, approach)
    pusher_start_gap: float | None = None  # [m], default 0 (builtin) / 0.02 (mujoco)
    allow_model_mismatch: bool = False  # run a learned model labelled with other settings
    video: str | None = None  # MP4 of a MuJoCo run
    out: str | None = None  # default out/{pusher}-{controller}-{scenario}
    mcap: bool = True
    progress: bool = True


#: Keys a scenario file may hold (the config's fields but the output switches).
SCENARIO_KEYS = tuple(f.name for f in dataclasses.fields(LapsConfig) if f.name not in ("mcap", "progress", "video"))


@dataclasses.dataclass(frozen=True)
class Resolved:
    """A validated config with every default filled in (what a run actually used)."""

    pusher: str
    controller: str
    slider: str
    model: str | None
    scenario: str
    duration: float
    laps: float
    rate: float
    start_offset: tuple[float, float, float, float]
    pushes: tuple[tuple[float, float, float, float], ...]
    plant_mu_p: float | None
    plant_c: float | None
    pose_noise_std: tuple[float, float, float]
    latency: float
    seed: int
    mpc: dict[str, Any] | None
    plant: str
    mujoco: dict[str, Any] | None
    robot: dict[str, Any] | None
    pusher_start_gap: float
    allow_model_mismatch: bool
    video: str | None
    out: Path
    mcap: bool
    progress: bool

    def as_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["out"] = str(self.out)
        d["pushes"] = [list(p) for p in self.pushes]
        for k in ("start_offset", "pose_noise_std"):
            d[k] = list(d[k])
        return d


def _number(name: str, v: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{name} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ValueError(f"{name} must be >= 0, got {v!r}")
    return float(v)


def _choice(name: str, v: Any, choices: Sequence[str]) -> str:
    if v not in choices:
        raise ValueError(f"unknown {name} {v!r} (choose from {', '.join(choices)})")
    return str(v)


def parse_pushes(spec: str | Sequence[Sequence[float]]) -> tuple[tuple[float, float, float, float], ...]:
    """``"t:dx:dy:dtheta,..."`` (or rows of four numbers) as push tuples [s, m, m, rad]."""
    rows: list[Sequence[Any]]
    if isinstance(spec, str):
        items = [s.strip() for s in spec.split(",") if s.strip()]
        rows = []
        for item in items:
            parts = item.split(":")
            try:
                rows.append([float(p) for p in parts])
            except ValueError:
                msg = f"pushes: cannot read {item!r}; expected t:dx:dy:dtheta items separated by commas"
                raise ValueError(msg) from None
    elif isinstance(spec, Sequence):
        rows = list(spec)
    else:
        raise ValueError(f"pushes must be a string t:dx:dy:dtheta,... or a list of [t, dx, dy, dtheta], got {spec!r}")
    out = []
    for r in rows:
        if not isinstance(r, Sequence) or isinstance(r, str) or len(r) != 4:
            raise ValueError(f"pushes: {r!r} is not t:dx:dy:dtheta (four numbers)")
        t, dx, dy, dth = (_number("pushes", v) for v in r)
        if t < 0:
            raise ValueError(f"pushes: time {t} is negative")
        out.append((t, dx, dy, dth))
    return tuple(sorted(out))


def perturbed_pushes(laps: float, track: Track | None = None) -> tuple[tuple[float, float, float, float], ...]:
    """The perturbed scenario's pushes: four per (started) lap, lateral and turning, alternating."""
    track = track or Track.eight()
    period = float(track.period or track.duration)
    pushes = []
    for lap in range(max(1, math.ceil(laps - 1e-9))):
        for i, frac in enumerate(PUSH_FRACTIONS):
            t = (lap + frac) * period
            if t >= laps * period:
                break
            heading = float(track.pose(t)[2])
            s = 1.0 if i % 2 == 0 else -1.0
            dx, dy = s * PUSH_LATERAL * -math.sin(heading), s * PUSH_LATERAL * math.cos(heading)
            pushes.append((t, dx, dy, s * PUSH_TURN))
    return tuple(pushes)


def resolve(cfg: LapsConfig) -> Resolved:
    """Validates ``cfg`` and fills in the scenario's defaults.

    Raises:
        ValueError: an unknown name, a non-finite or out-of-range number, bad push syntax.
        FileNotFoundError: the learned controller's weights file does not exist.
    """
    pusher = _choice("pusher", cfg.pusher, PUSHERS)
    controller = _choice("controller", cfg.controller, CONTROLLERS)
    scenario = _choice("scenario", cfg.scenario, SCENARIOS)
    slider = _choice("slider", cfg.slider, SLIDERS)
    if slider == "disk" and pusher != "point":
        raise ValueError("the disk takes the point pusher only (--pusher point)")
    model_obj = _pusher_model(pusher, slider)
    track = Track.eight()
    period = float(track.period or track.duration)
    if cfg.duration is not None:
        duration = _number("duration", cfg.duration, positive=True)
        laps = duration / period
    else:
        default_laps = 1.0 if scenario == "perturbed" else 7.0
        laps = _number("laps", cfg.laps, positive=True) if cfg.laps is not None else default_laps
        duration = laps * period
    rate = _number("rate", cfg.rate, positive=True) if cfg.rate is not None else DEFAULT_RATE.get(controller, 250.0)
    if cfg.latency is not None and cfg.latency_periods is not None:
        raise ValueError("give latency or latency_periods, not both")
    latency = 0.0
    if cfg.latency is not None:
        latency = _number("latency", cfg.latency, nonneg=True)
    elif cfg.latency_periods is not None:
        latency = _number("latency_periods", cfg.latency_periods, nonneg=True) / rate
    noise = _number("noise", cfg.noise, nonneg=True)
    noise_theta = (
        _number("noise_theta", cfg.noise_theta, nonneg=True) if cfg.noise_theta is not None else noise * NOISE_THETA_PER_M
    )
    mu_p = _number("plant_mu_p", cfg.plant_mu_p, positive=True) if cfg.plant_mu_p is not None else None
    c = _number("plant_c", cfg.plant_c, positive=True) if cfg.plant_c is not None else None
    if scenario == "mismatch":
        mu_p = MISMATCH_MU_P if mu_p is None else mu_p
        c = MISMATCH_C_SCALE if c is None else c
    if cfg.pushes is not None:
        pushes = parse_pushes(cfg.pushes)
    else:
        pushes = perturbed_pushes(laps, track) if scenario == "perturbed" else ()
    for p in pushes:
        if p[0] >= duration:
            raise ValueError(f"pushes: time {p[0]} s is not inside the run (duration {duration:.3f} s)")
    offset = (0.0, 0.0, 0.0, 0.0) if scenario == "perturbed" else NOMINAL_OFFSET
    model = None
    if controller == "learned":
        model = cfg.model if cfg.model is not None else default_model(pusher, slider)
        if not Path(model).is_file():
            raise FileNotFoundError(
                f"model file {model} not found (train one with `pushpy train`, pass --model, or pick another controller)"
            )
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {cfg.seed!r}")
    mpc = None
    if cfg.mpc is not None:
        if not isinstance(cfg.mpc, Mapping):
            raise ValueError(f"mpc settings must be a JSON object of MpcSettings keys, got {type(cfg.mpc).__name__}")
        mpc = dict(cfg.mpc)
        # Checked here, against the pusher's own weights, so a misspelt key fails before the run.
        try:
            Mpc(model_obj, track, **mpc)
        except SettingsError as e:
            raise SettingsError(f"mpc settings {json.dumps(mpc)}: {e}") from None
    if not isinstance(cfg.allow_model_mismatch, bool):
        raise ValueError(f"allow_model_mismatch must be true or false, got {cfg.allow_model_mismatch!r}")
    if model is not None:
        # Checked here so that a mismatch fails before the run; the run itself warns.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelMismatchWarning)
            LearnedMpc(model, model_obj, track, allow_model_mismatch=cfg.allow_model_mismatch, **(mpc or {}))
    plant = _choice("plant", cfg.plant, PLANTS)
    gap = (
        START_GAP[plant] if cfg.pusher_start_gap is None else _number("pusher_start_gap", cfg.pusher_start_gap, nonneg=True)
    )
    robot = _settings_dict("robot", cfg.robot)
    if robot is not None:
        try:
            Robot("fom", model_obj, track, robot_settings=robot)
        except SettingsError as e:
            raise SettingsError(f"robot settings {json.dumps(robot)}: {e}") from None
    mujoco = _settings_dict("mujoco", cfg.mujoco)
    if plant == "builtin" and (mujoco is not None or cfg.video is not None):
        raise ValueError("mujoco settings and --video need --plant mujoco")
    if plant == "mujoco":
        from pushpy.mujoco_plant import MujocoSettings

        ms = MujocoSettings.from_mapping(_mujoco_overrides(mujoco, mu_p, c, (noise, noise, noise_theta), latency, cfg.seed))
        sl = model_obj.slider
        ms.validate(sl.c, 0.09, 0.09, radius=float(sl.params["radius"]) if slider == "disk" else None)
    out = Path(cfg.out) if cfg.out is not None else Path("out") / _run_name(pusher, controller, scenario, plant, slider)
    return Resolved(
        pusher=pusher, controller=controller, slider=slider, model=model, scenario=scenario, duration=duration, laps=laps,
        rate=rate, start_offset=offset, pushes=pushes, plant_mu_p=mu_p, plant_c=c,
        pose_noise_std=(noise, noise, noise_theta), latency=latency, seed=cfg.seed, mpc=mpc, plant=plant,
        mujoco=mujoco, robot=robot, pusher_start_gap=gap, allow_model_mismatch=cfg.allow_model_mismatch,
        video=cfg.video, out=out, mcap=bool(cfg.mcap), progress=bool(cfg.progress),
    )  # fmt: skip


def default_model(pusher: str, slider: str = "square") -> str:
    """The shipped weights of a pusher and slider."""
    return f"models/{pusher}.safetensors" if slider == "square" else f"models/{pusher}-{slider}.safetensors"


def _run_name(pusher: str, controller: str, scenario: str, plant: str, slider: str = "square") -> str:
    base = f"{pusher}-{controller}-{scenario}" if slider == "square" else f"{pusher}-{slider}-{controller}-{scenario}"
    return base if plant == "builtin" else f"{base}-{plant}"


def _settings_dict(name: str, v: Any) -> dict[str, Any] | None:
    if v is None:
        return None
    if not isinstance(v, Mapping):
        raise ValueError(f"{name} settings must be a JSON object, got {type(v).__name__}")
    return dict(v)


def _mujoco_overrides(
    mujoco: Mapping[str, Any] | None, mu_p: float | None, c: float | None, noise: Sequence[float], latency: float,
    seed: int,
) -> dict[str, Any]:  # fmt: skip
    """The MuJoCo settings of a run: the plant mismatch (``mu_p``, ``c`` as the ring's scale),
    noise, latency and seed, under explicit ``mujoco`` overrides."""
    ms: dict[str, Any] = {"pose_noise_std": tuple(noise), "latency": latency, "seed": seed}
    if mu_p is not None:
        ms["mu_p"] = mu_p
    if c is not None:
        ms["ring_scale"] = c
    ms.update(mujoco or {})
    return ms


def load_scenario(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Reads a scenario JSON file: an object whose keys are :data:`SCENARIO_KEYS` (``-`` or ``_``)."""
    try:
        text = Path(path).read_text()
    except OSError as e:
        raise OSError(f"scenario file {path}: {e.strerror or e}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"scenario file {path}: invalid JSON ({e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {path}: expected a JSON object, got {type(data).__name__}")
    out = {}
    for k, v in data.items():
        key = str(k).replace("-", "_")
        if key not in SCENARIO_KEYS:
            raise ValueError(f"scenario file {path}: unknown key {k!r} (known: {', '.join(SCENARIO_KEYS)})")
        out[key] = v
    return out


def config_from(overrides: Mapping[str, Any], scenario_file: str | os.PathLike[str] | None = None) -> LapsConfig:
    """Defaults < scenario file < ``overrides`` (entries that are ``None`` are ignored)."""
    values: dict[str, Any] = load_scenario(scenario_file) if scenario_file is not None else {}
    values.update({k: v for k, v in overrides.items() if v is not None})
    return LapsConfig(**values)


# ---------------------------------------------------------------------------------------
# Metrics


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles in [-π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def errors(trace: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Per-row position error ``|(x, y) - (x*, y*)|`` [m] and wrapped orientation error [rad]."""
    x, xs = np.asarray(trace["x"]), np.asarray(trace["x_star"])
    return np.hypot(x[:, 0] - xs[:, 0], x[:, 1] - xs[:, 1]), wrap_angle(x[:, 2] - xs[:, 2])


def recovery_times(
    t: np.ndarray, pos_err: np.ndarray, push_rows: Sequence[int], *, threshold: float = RECOVERY_THRESHOLD,
    hold: float = RECOVERY_HOLD,
) -> list[float | None]:  # fmt: skip
    """Time from each push until the position error is under ``threshold`` and stays so for
    ``hold`` (or until the next push, if sooner); ``None`` if that is never observed."""
    n = len(t)
    bad = pos_err >= threshold
    # next_bad[i]: the first row >= i whose error is over the threshold (n if none).
    idx = np.where(bad, np.arange(n), n)
    next_bad = np.minimum.accumulate(idx[::-1])[::-1] if n else idx
    rows = sorted(int(r) for r in push_rows)
    out: list[float | None] = []
    for j, r in enumerate(rows):
        stop = rows[j + 1] if j + 1 < len(rows) else n  # rows of this push's interval: [r, stop)
        t_stop = t[stop] if stop < n else math.inf
        found = None
        i = r
        while i < stop:
            if bad[i]:
                i = int(np.argmax(~bad[i:stop])) + i if (~bad[i:stop]).any() else stop
                continue
            t_end = min(t[i] + hold, t_stop)
            end = int(np.searchsorted(t, t_end - 1e-12, side="left"))  # rows [i, end) must be good
            observed = t_end <= t[-1] + 1e-12 or t_stop < math.inf
            if next_bad[i] >= min(end, stop) and observed:
                found = float(t[i] - t[r])
                break
            i = int(next_bad[i])
        out.append(found)
    return out


def metrics(trace: Mapping[str, Any], period: float) -> dict[str, Any]:
    """Run metrics (SPEC §9), a pure function of ``Sim.trace()`` and the lap period [s].

    Position and orientation errors are taken over the last lap; a run shorter than a lap
    uses its last quarter instead, and ``window`` says which.
    """
    t = np.asarray(trace["t"], dtype=float)
    n = len(t)
    if n == 0:
        raise ValueError("empty trace")
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    duration = n * dt if n > 1 else 0.0
    pos, ang = errors(trace)
    if duration >= period - 1e-9:
        window, start = "last lap", duration - period
    else:
        window, start = "last quarter of the run (shorter than a lap)", 0.75 * duration
    w = t >= start - 1e-9
    ct = np.asarray(trace["compute_time"], dtype=float)
    p50, p99, cmax = (float(v) for v in np.percentile(ct, [50, 99, 100]))
    fb = np.asarray(trace["fallback"])
    contact = np.asarray(trace["contact"])
    first = np.asarray(trace["schedule"])[:, 0]
    first = first[first != 255]
    push_rows = [int(r) for r in trace["push_rows"]]
    return {
        "window": window,
        "window_start_s": float(start),
        "position_error_rms_m": float(np.sqrt(np.mean(pos[w] ** 2))),
        "position_error_max_m": float(pos[w].max()),
        "position_error_mean_m": float(pos[w].mean()),
        "orientation_error_rms_rad": float(np.sqrt(np.mean(ang[w] ** 2))),
        "orientation_error_max_rad": float(np.abs(ang[w]).max()),
        "final_position_error_m": float(pos[-1]),
        "push_times_s": [float(t[r]) for r in push_rows],
        "recovery_times_s": recovery_times(t, pos, push_rows),
        "compute_time_p50_ms": 1e3 * p50,
        "compute_time_p99_ms": 1e3 * p99,
        "compute_time_max_ms": 1e3 * cmax,
        "bandwidth_hz": 1.0 / p99 if p99 > 0 else None,
        "fallback_family": int(np.sum(fb == 1)),
        "fallback_safe_stop": int(np.sum(fb == 2)),
        "stick_share": float(np.mean(contact == 0)),
        "separated_share": float(np.mean(contact == -1)),
        "approach_steps": int(np.sum(np.asarray(trace["phase"]) == 1)) if "phase" in trace else 0,
        "limited_share": float(np.mean(np.asarray(trace["limited"]) > 0)) if "limited" in trace else 0.0,
        "mode_switches": int(np.count_nonzero(np.diff(first))) if len(first) > 1 else 0,
        "steps": n,
        "duration_s": float(duration),
    }


def metrics_table(m: Mapping[str, Any], *, title: str | None = None) -> str:
    """The metrics as a Markdown table."""

    def ms(v: float) -> str:
        return f"{v:.3f}"

    rec = ", ".join("never" if r is None else f"{r:.2f}" for r in m["recovery_times_s"]) or "no pushes"
    cmax = f"{m['compute_time_max_ms']:.3f}"
    rows = [
        ("window", f"{m['window']} (from {m['window_start_s']:.1f} s)"),
        ("position error RMS [mm]", ms(1e3 * m["position_error_rms_m"])),
        ("position error mean [mm]", ms(1e3 * m["position_error_mean_m"])),
        ("position error max [mm]", ms(1e3 * m["position_error_max_m"])),
        ("orientation error RMS [deg]", ms(math.degrees(m["orientation_error_rms_rad"]))),
        ("final position error [mm]", ms(1e3 * m["final_position_error_m"])),
        ("recovery after pushes [s]", rec),
        ("compute p50 / p99 / max [ms]", f"{m['compute_time_p50_ms']:.3f} / {m['compute_time_p99_ms']:.3f} / {cmax}"),
        ("bandwidth 1/p99 [Hz]", f"{m['bandwidth_hz']:.0f}"),
        ("fallbacks: family / safe stop", f"{m['fallback_family']} / {m['fallback_safe_stop']}"),
        ("steps sticking", f"{100 * m['stick_share']:.1f} %"),
        ("steps separated", f"{100 * m['separated_share']:.1f} %"),
        (
            "steps approaching / commands limited",
            f"{m.get('approach_steps', 0)} / {100 * m.get('limited_share', 0.0):.1f} %",
        ),
        ("mode switches (first segment)", str(m["mode_switches"])),
        ("steps / simulated time", f"{m['steps']} / {m['duration_s']:.1f} s"),
    ]
    if m.get("model_mismatch"):
        rows.append(("model mismatch (allowed)", "; ".join(m["model_mismatch"])))
    lines = [f"### {title}", ""] if title else []
    lines += ["| metric | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# Running


def _pusher_model(
    kind: str, slider: str = "square", mu_p: float | None = None, c_scale: float | None = None
) -> PointPusher | LinePusher:
    base = Slider.disk if slider == "disk" else Slider.square
    sl = base(pressure_scale=c_scale) if c_scale is not None else base()
    params = {"mu_p": mu_p} if mu_p is not None else {}
    return PointPusher(sl, **params) if kind == "point" else LinePusher(sl, **params)


def make_mujoco_plant(r: Resolved) -> Any:
    """The MuJoCo plant of a resolved config, at its start poses."""
    from pushpy.mujoco_plant import MujocoPlant, MujocoSettings, start_poses

    track = Track.eight()
    ms = MujocoSettings.from_mapping(
        _mujoco_overrides(r.mujoco, r.plant_mu_p, r.plant_c, r.pose_noise_std, r.latency, r.seed)
    )
    model = _pusher_model(r.pusher, r.slider)
    xs, _ = track.nominal(0.0, model)
    x0 = np.asarray(xs, dtype=float) + np.asarray(r.start_offset)
    slider_pose, pusher_pose = start_poses(
        r.pusher, x0, a=0.09, gap=r.pusher_start_gap, tip_radius=ms.tip_radius, slider=model.slider
    )
    period = float(track.period or r.duration)
    ts = np.linspace(0.0, period, 400)
    path = np.array([track.pose(float(t))[:2] for t in ts]) if r.video else None
    return MujocoPlant(r.pusher, slider_pose, pusher_pose, slider=model.slider, settings=ms, track_points=path)


def make_sim(r: Resolved) -> tuple[Sim, Any]:
    """The :class:`pushpy.Sim` of a resolved config and its external plant (``None`` for
    the built-in one)."""
    common: dict[str, Any] = dict(
        controller=r.controller, pusher=_pusher_model(r.pusher, r.slider), track=Track.eight(), model_path=r.model,
        duration=r.duration,
        rate=r.rate, start_offset=r.start_offset, pushes=list(r.pushes), mpc_settings=r.mpc,
        pusher_start_gap=r.pusher_start_gap, allow_model_mismatch=r.allow_model_mismatch,
    )  # fmt: skip
    if r.plant == "mujoco":
        engine = make_mujoco_plant(r)
        robot = {"tip_radius": engine.tip_radius, **(r.robot or {})}
        if r.video:
            engine.record(r.video)
        return Sim(**common, robot_settings=robot, engine=engine), engine
    plant = None
    if r.plant_mu_p is not None or r.plant_c is not None:
        plant = _pusher_model(r.pusher, r.slider, r.plant_mu_p, r.plant_c)
    sim = Sim(**common, plant=plant, pose_noise_std=r.pose_noise_std, latency=r.latency, seed=r.seed,
              robot_settings=r.robot)  # fmt: skip
    return sim, None


def simulate(r: Resolved, *, on_chunk: Callable[[float], None] | None = None) -> Sim:
    """Runs the sim to the end in ``CHUNK``-second pieces (a progress bar unless ``r.progress`` is false)."""
    sim, engine = make_sim(r)
    try:
        _advance(r, sim, on_chunk)
    except BaseException:
        if engine is not None:
            engine.abort_video()  # no half-written video
        raise
    if engine is not None and r.video:
        engine.close()
    return sim


def _advance(r: Resolved, sim: Sim, on_chunk: Callable[[float], None] | None) -> None:
    bar = None
    if r.progress:
        from tqdm import tqdm

        bar = tqdm(total=round(r.duration, 1), unit="s", desc=f"{r.pusher}/{r.controller}/{r.scenario}", leave=False)
    try:
        while not sim.done:
            before = sim.time
            sim.advance(before + CHUNK)
            if bar is not None:
                bar.update(round(sim.time - before, 3))
            if on_chunk is not None:
                on_chunk(sim.time)
    finally:
        if bar is not None:
            bar.close()


def _write_text(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _write_report(out_dir: Path, name: str, doc: Mapping[str, Any], table: str) -> dict[str, Path]:
    """Writes ``<name>.json`` and ``<name>.md`` (the table) into ``out_dir``, each atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return {
        "json": _write_text(out_dir / f"{name}.json", json.dumps(doc, indent=2) + "\n"),
        "md": _write_text(out_dir / f"{name}.md", table),
    }


def _plant_note(doc: Mapping[str, Any]) -> str:
    plant = doc.get("plant", "builtin")
    return "" if plant == "builtin" else f" on {plant}"


def _mpc_note(doc: Mapping[str, Any]) -> str:
    mpc = doc.get("mpc")
    return ", MPC settings " + json.dumps(mpc, separators=(",", ":")) if mpc else ""


def _title(r: Resolved) -> str:
    plant = "" if r.plant == "builtin" else f" on {r.plant}"
    shape = "" if r.slider == "square" else f" ({r.slider})"
    return f"{r.pusher} pusher{shape}, {r.controller} @ {r.rate:g} Hz, {r.scenario}{plant}{_mpc_note({'mpc': r.mpc})}"


def write_outputs(r: Resolved, sim: Sim, trace: Mapping[str, Any], m: Mapping[str, Any]) -> dict[str, Path]:
    """Writes every output into ``r.out``: built in a staging directory, then moved into place."""
    from pushpy import plots

    r.out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=r.out))
    try:
        doc = {"config": r.as_json(), "metrics": dict(m)}
        names = [
            _write_text(stage / "metrics.json", json.dumps(doc, indent=2) + "\n").name,
            _write_text(stage / "metrics.md", metrics_table(m, title=_title(r))).name,
        ]
        t = np.asarray(trace["t"])
        pos, ang = errors(trace)
        title = _title(r)
        plural = "" if r.laps == 1 else "s"
        names.append(
            plots.track_overlay(
                stage / "track.png", np.asarray(trace["x_star"]), np.asarray(trace["x"]),
                pusher=np.asarray(trace["pusher"]), title=f"{title}: {m['steps']} steps, {r.laps:.3g} lap{plural}",
                outline=None if r.slider == "square" else np.asarray(_pusher_model(r.pusher, r.slider).slider.outline(64)),
            ).name
        )  # fmt: skip
        names.append(plots.error_vs_time(stage / "error.png", t, pos, ang, title=title, pushes=m["push_times_s"]).name)
        first = np.asarray(trace["schedule"])[:, 0].astype(float)
        first[first == 255] = np.nan  # safe stop: no schedule
        names.append(plots.mode_timeline(stage / "modes.png", t, first, title=f"{title}: first-segment mode").name)
        names.append(
            plots.histogram(
                stage / "compute.png",
                1e6 * np.asarray(trace["compute_time"]),
                title=f"{title}: compute time",
                xlabel="compute time per control step [µs]",
            ).name
        )
        if r.mcap:
            write_mcap(stage / "run.mcap", sim, scenario=r.scenario)
            names.append("run.mcap")
        paths = {}
        for name in names:
            os.replace(stage / name, r.out / name)
            paths[name] = r.out / name
        return paths
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def run(cfg: LapsConfig | Resolved, *, write: bool = True) -> tuple[dict[str, Any], dict[str, Any], dict[str, Path]]:
    """Simulates ``cfg`` and writes its outputs; returns ``(trace, metrics, paths)``.

    The metrics hold ``model_mismatch``: what ``allow_model_mismatch`` accepted (empty if
    nothing)."""
    r = cfg if isinstance(cfg, Resolved) else resolve(cfg)
    sim = simulate(r)
    trace = dict(sim.trace())
    period = float(Track.eight().period or r.duration)
    m = metrics(trace, period)
    m["model_mismatch"] = list(sim.model_mismatch)
    paths = write_outputs(r, sim, trace, m) if write else {}
    return trace, m, paths


# ---------------------------------------------------------------------------------------
# Comparison of controllers

#: The paper's bandwidths [Hz] (learned modes, MIQP).
PAPER_BANDWIDTH = {"point": {"learned": 250.0, "miqp": 20.0}, "line": {"learned": 200.0, "miqp": 15.0}}


def compare(
    pusher: str, scenario: str, *, laps: float | None = None, out: str | os.PathLike[str] | None = None,
    model: str | None = None, miqp_rate: float = 20.0, rate: float = 250.0, progress: bool = True,
    mpc: Mapping[str, Any] | None = None, plant: str = "builtin", mujoco: Mapping[str, Any] | None = None,
    robot: Mapping[str, Any] | None = None, slider: str = "square", allow_model_mismatch: bool = False,
) -> tuple[dict[str, Any], dict[str, Path]]:  # fmt: skip
    """Runs every controller on one scenario; writes ``compare.json``, ``compare.md`` and a
    subdirectory of outputs per controller (without MCAP). Learned is skipped, with a note,
    when its weights file is missing."""
    pusher = _choice("pusher", pusher, PUSHERS)
    scenario = _choice("scenario", scenario, SCENARIOS)
    plant = _choice("plant", plant, PLANTS)
    slider = _choice("slider", slider, SLIDERS)
    suffix = "" if plant == "builtin" else f"-{plant}"
    shape = "" if slider == "square" else f"-{slider}"
    out_dir = Path(out) if out is not None else Path("out") / f"compare-{pusher}{shape}-{scenario}{suffix}"
    results: dict[str, Any] = {}
    notes: list[str] = []
    for ctrl in CONTROLLERS:
        cfg = LapsConfig(pusher=pusher, controller=ctrl, model=model, laps=laps, scenario=scenario,
                         rate=miqp_rate if ctrl == "miqp" else rate, out=str(out_dir / ctrl), mcap=False,
                         progress=progress, mpc=mpc, plant=plant, mujoco=mujoco, robot=robot,
                         slider=slider, allow_model_mismatch=allow_model_mismatch)  # fmt: skip
        try:
            r = resolve(cfg)
        except FileNotFoundError as e:
            if ctrl != "learned":
                raise
            notes.append(f"learned skipped: {e}")
            continue
        _, m, _ = run(r)
        results[ctrl] = {"rate_hz": r.rate, "metrics": m}
        if ctrl == "miqp" and m["compute_time_p99_ms"] > 1e3 / r.rate:
            notes.append(
                f"miqp: p99 compute {m['compute_time_p99_ms']:.1f} ms exceeds its {1e3 / r.rate:.1f} ms period, "
                "so this rate would not be real time on this machine"
            )
    doc = {"pusher": pusher, "slider": slider, "scenario": scenario, "plant": plant,
           "paper_bandwidth_hz": PAPER_BANDWIDTH[pusher],
           "notes": notes, "mpc": dict(mpc) if mpc else None, "mujoco": dict(mujoco) if mujoco else None,
           "robot": dict(robot) if robot else None, "controllers": results}  # fmt: skip
    return doc, _write_report(out_dir, "compare", doc, compare_table(doc))


def compare_table(doc: Mapping[str, Any]) -> str:
    """The comparison as Markdown."""
    paper = doc["paper_bandwidth_hz"]
    first = next(iter(doc["controllers"].values()), None)
    window = first["metrics"]["window"] if first else "-"
    lines = [
        f"### {doc['pusher']} pusher, {doc['scenario']} scenario{_plant_note(doc)} (errors over the {window})"
        f"{_mpc_note(doc)}",
        "",
        "| controller | rate [Hz] | mean [mm] | RMS [mm] | max [mm] | θ RMS [deg] | p99 compute [ms] "
        "| bandwidth 1/p99 [Hz] | paper bandwidth [Hz] | family / safe stop | recovery [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ctrl, res in doc["controllers"].items():
        m = res["metrics"]
        rec = ", ".join("never" if v is None else f"{v:.2f}" for v in m["recovery_times_s"]) or "-"
        p = paper.get(ctrl)
        lines.append(
            f"| {ctrl} | {res['rate_hz']:g} | {1e3 * m['position_error_mean_m']:.3f} "
            f"| {1e3 * m['position_error_rms_m']:.3f} "
            f"| {1e3 * m['position_error_max_m']:.3f} | {math.degrees(m['orientation_error_rms_rad']):.3f} "
            f"| {m['compute_time_p99_ms']:.3f} | {m['bandwidth_hz']:.0f} | {'-' if p is None else f'{p:g}'} "
            f"| {m['fallback_family']} / {m['fallback_safe_stop']} | {rec} |"
        )
    lines.append("")
    lines.append(
        "Paper (Hogan, Romo Grau, Rodriguez, ICRA 2018): learned modes 250 Hz vs MIQP 20 Hz (point pusher), "
        "200 Hz vs 15 Hz (line pusher)."
    )
    lines += [f"\nNote: {n}" for n in doc["notes"]]
    return "\n".join(lines) + "\n"


#: The mismatch sweep of the issue's protocol: one plant or sensing change per row, applied
#: to the nominal start (label, config overrides).
SWEEP_CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("nominal plant", {}),
    ("plant mu_p 0.2", {"plant_mu_p": 0.2}),
    ("plant mu_p 0.4", {"plant_mu_p": 0.4}),
    ("plant c x0.9", {"plant_c": 0.9}),
    ("plant c x1.1", {"plant_c": 1.1}),
    ("pose noise 1 mm", {"noise": 0.001}),
    ("latency 1 period", {"latency_periods": 1.0}),
)
#: A sweep row passes when its last-lap mean error stays under this [m] and no safe stop.
SWEEP_TRACKING_LIMIT = 0.005


def sweep(
    pusher: str, controller: str = "learned", *, laps: float = 2.0, rate: float | None = None,
    model: str | None = None, out: str | os.PathLike[str] | None = None, progress: bool = True,
    mpc: Mapping[str, Any] | None = None, plant: str = "builtin", mujoco: Mapping[str, Any] | None = None,
    robot: Mapping[str, Any] | None = None, slider: str = "square", allow_model_mismatch: bool = False,
) -> tuple[dict[str, Any], dict[str, Path]]:  # fmt: skip
    """Runs the mismatch sweep (:data:`SWEEP_CASES`) for one pusher and controller; writes
    ``sweep.json``, ``sweep.md`` and a subdirectory of outputs per case (without MCAP). On
    MuJoCo the ``c`` cases scale the support ring's radius (a pressure mismatch)."""
    pusher = _choice("pusher", pusher, PUSHERS)
    controller = _choice("controller", controller, CONTROLLERS)
    plant = _choice("plant", plant, PLANTS)
    laps = _number("laps", laps, positive=True)
    slider = _choice("slider", slider, SLIDERS)
    suffix = "" if plant == "builtin" else f"-{plant}"
    shape = "" if slider == "square" else f"-{slider}"
    out_dir = Path(out) if out is not None else Path("out") / f"sweep-{pusher}{shape}-{controller}{suffix}"
    rows: list[dict[str, Any]] = []
    for i, (label, overrides) in enumerate(SWEEP_CASES):
        if plant == "mujoco":
            label = label.replace("plant c x", "support ring x")
        cfg = LapsConfig(pusher=pusher, controller=controller, model=model, laps=laps, rate=rate, scenario="nominal",
                         out=str(out_dir / f"case{i}"), mcap=False, progress=progress, mpc=mpc, plant=plant,
                         mujoco=mujoco, robot=robot, slider=slider, allow_model_mismatch=allow_model_mismatch,
                         **overrides)  # fmt: skip
        r = resolve(cfg)
        _, m, _ = run(r)
        tracking = m["position_error_mean_m"] <= SWEEP_TRACKING_LIMIT and m["fallback_safe_stop"] == 0
        rows.append({"case": label, "overrides": overrides, "rate_hz": r.rate, "tracking": tracking, "metrics": m})
    doc = {"pusher": pusher, "slider": slider, "controller": controller, "plant": plant, "laps": laps,
           "limit_m": SWEEP_TRACKING_LIMIT,
           "mpc": dict(mpc) if mpc else None, "mujoco": dict(mujoco) if mujoco else None,
           "robot": dict(robot) if robot else None, "rows": rows}  # fmt: skip
    return doc, _write_report(out_dir, "sweep", doc, sweep_table(doc))


def sweep_table(doc: Mapping[str, Any]) -> str:
    """The sweep as Markdown."""
    lines = [
        f"### {doc['pusher']} pusher, {doc['controller']}{_plant_note(doc)}: mismatch sweep ({doc['laps']:g} laps, "
        f"errors over the last lap){_mpc_note(doc)}",
        "",
        "| case | mean [mm] | RMS [mm] | max [mm] | θ RMS [deg] | family / safe stop | tracking |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in doc["rows"]:
        m = row["metrics"]
        lines.append(
            f"| {row['case']} | {1e3 * m['position_error_mean_m']:.3f} | {1e3 * m['position_error_rms_m']:.3f} "
            f"| {1e3 * m['position_error_max_m']:.3f} | {math.degrees(m['orientation_error_rms_rad']):.3f} "
            f"| {m['fallback_family']} / {m['fallback_safe_stop']} | {'yes' if row['tracking'] else 'NO'} |"
        )
    lines.append("")
    lines.append(f"Tracking: last-lap mean position error <= {1e3 * doc['limit_m']:g} mm and no safe stop.")
    return "\n".join(lines) + "\n"
