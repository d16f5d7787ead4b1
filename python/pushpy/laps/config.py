"""What a run of the laps is: :class:`LapsConfig` (the CLI flags of ``pushpy laps``, or the
keys of a scenario JSON file), :class:`Resolved` (the same with every default filled in), the
scenario constants and the scenario files. Nothing here validates or runs anything; see
:mod:`pushpy.laps.resolve` and :mod:`pushpy.laps.runner`."""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pushpy import LinePusher, PointPusher, Slider

PUSHERS = ("point", "line")
SLIDERS = ("square", "disk", "tee")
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
#: The exact search's two ways: "realtime" (250 Hz, warm-started, the classifier's hint, a
#: budget of SEARCH_BUDGET_SHARE of the period) and "plain" (the paper's MIQP: 20 Hz, run to the certificate).
SEARCHES = ("realtime", "plain")
DEFAULT_RATE = {"miqp": 250.0}
PLAIN_SEARCH_RATE = 20.0
#: The real-time search's budget as a share of the control period. Measured (2 laps, compute
#: charged, ``pushpy compare``, with the search of that time): 0.85 certified 90 / 61 / 74 / 4 %
#: of the steps (built-in point / line, MuJoCo point / line) against 94 / 0 / 41 / 0 % at 0.6,
#: with at most one deadline miss per run either way (step p99 2.1-2.6 ms of the 4 ms period).
SEARCH_BUDGET_SHARE = 0.85
#: The named sensing cases of model §13 (``ideal`` is the paper's experiment and the default).
SENSING_CASES = ("ideal", "realistic", "noisy")
#: The keys of a sensing mapping: SensingSettings' fields, and ``case`` to start from a named case.
SENSING_KEYS = ("case", "camera_rate", "slider_position_std", "slider_angle_std", "pusher_position_std",
                "pusher_angle_std", "latency", "drop_rate", "seed")  # fmt: skip


@dataclasses.dataclass
class LapsConfig:
    """One closed-loop run. ``None`` means "the scenario's default"; units in brackets."""

    pusher: str = "point"
    controller: str = "learned"
    slider: str = "square"  # square (model §1), disk (model §11, point pusher only), tee or an outline file (§14)
    face: int | None = None  # a polygon's pushed face (default: the outline file's, else 0)
    mu_p: float | None = None  # the pusher's friction, controller and plant (default 0.3; 0: frictionless, §14)
    model: str | None = None  # weights file; default: the shipped one (pushpy.shipped)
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
    # What the controller measures (model §13): a case name (ideal, realistic, noisy) or a mapping
    # of SENSING_KEYS, e.g. {"case": "realistic", "camera_rate": 100}; default ideal.
    sensing: str | Mapping[str, Any] | None = None
    compute_charge: str | float | None = None  # "measured", seconds per step, or None (not charged)
    # State estimator (EKF): None: on with a camera but the ideal one, and on a polygon with
    # every camera (off with paper settings), told the camera; True: on; False: the observer; a
    # mapping: its settings.
    estimator: bool | Mapping[str, Any] | None = None
    search: str = "realtime"  # miqp: realtime (budget within the period, hint) or plain (the paper's 20 Hz search)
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
    face: int | None
    mu_p: float | None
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
    sensing: dict[str, Any]
    compute_charge: str | float | None
    estimator: dict[str, Any] | bool | None
    search: str
    search_budget: float | None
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


def pusher_model(
    kind: str, slider: str = "square", mu_p: float | None = None, c_scale: float | None = None,
    face: int | None = None,
) -> PointPusher | LinePusher:  # fmt: skip
    """The pusher model of a run: ``kind`` on the named slider (or outline file, pushed on
    ``face``), optionally with the plant's own ``mu_p`` and pressure scale ``c_scale`` (a
    mismatch)."""
    from pushpy.shapes import slider_of

    sl = slider_of(slider, face)
    if c_scale is not None:
        sl = Slider(**{**sl.params, "pressure_scale": c_scale})
    params = {"mu_p": mu_p} if mu_p is not None else {}
    return PointPusher(sl, **params) if kind == "point" else LinePusher(sl, **params)
