"""Validation of a :class:`~pushpy.laps.config.LapsConfig` and its defaults: :func:`resolve`
turns it into a :class:`~pushpy.laps.config.Resolved` or fails before anything runs."""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pushpy import LearnedMpc, ModelMismatchWarning, Mpc, Robot, SettingsError, Sim, Track, shipped
from pushpy._extras import require
from pushpy.laps.config import (
    CONTROLLERS,
    DEFAULT_RATE,
    MISMATCH_C_SCALE,
    MISMATCH_MU_P,
    NOISE_THETA_PER_M,
    NOMINAL_OFFSET,
    PLAIN_SEARCH_RATE,
    PLANTS,
    PUSH_FRACTIONS,
    PUSH_LATERAL,
    PUSH_TURN,
    PUSHERS,
    SCENARIOS,
    SEARCH_BUDGET_SHARE,
    SEARCHES,
    SENSING_CASES,
    SENSING_KEYS,
    SLIDERS,
    START_GAP,
    LapsConfig,
    Resolved,
    pusher_model,
)
from pushpy.sliders import slider_name


def check_number(name: str, v: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """A finite float (optionally > 0 or >= 0), or ValueError naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{name} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ValueError(f"{name} must be >= 0, got {v!r}")
    return float(v)


def check_choice(name: str, v: Any, choices: Sequence[str]) -> str:
    """``v`` if it is one of ``choices``, else ValueError naming them."""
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
        t, dx, dy, dth = (check_number("pushes", v) for v in r)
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
    pusher = check_choice("pusher", cfg.pusher, PUSHERS)
    controller = check_choice("controller", cfg.controller, CONTROLLERS)
    scenario = check_choice("scenario", cfg.scenario, SCENARIOS)
    slider = cfg.slider if cfg.slider not in SLIDERS and Path(cfg.slider).suffix in (".json", ".toml") else None
    slider = slider or check_choice("slider", cfg.slider, SLIDERS + ("an outline file (.json, .toml)",))
    if slider == "disk" and pusher != "point":
        raise ValueError("the disk takes the point pusher only (--pusher point)")
    face = None if cfg.face is None else int(check_number("face", cfg.face, nonneg=True))
    pusher_mu = None if cfg.mu_p is None else check_number("mu_p", cfg.mu_p, nonneg=True)
    model_obj = pusher_model(pusher, slider, pusher_mu, face=face)
    if face is not None and model_obj.slider.shape != "polygon":
        raise ValueError(f"face: the {slider} has one pushed face; only a polygon (tee, an outline file) takes --face")
    face = model_obj.slider.face
    track = Track.eight()
    period = float(track.period or track.duration)
    if cfg.duration is not None:
        duration = check_number("duration", cfg.duration, positive=True)
        laps = duration / period
    else:
        default_laps = 1.0 if scenario == "perturbed" else 7.0
        laps = check_number("laps", cfg.laps, positive=True) if cfg.laps is not None else default_laps
        duration = laps * period
    search = check_choice("search", cfg.search, SEARCHES)
    default_rate = PLAIN_SEARCH_RATE if (controller, search) == ("miqp", "plain") else DEFAULT_RATE.get(controller, 250.0)
    rate = check_number("rate", cfg.rate, positive=True) if cfg.rate is not None else default_rate
    if cfg.latency is not None and cfg.latency_periods is not None:
        raise ValueError("give latency or latency_periods, not both")
    latency = 0.0
    if cfg.latency is not None:
        latency = check_number("latency", cfg.latency, nonneg=True)
    elif cfg.latency_periods is not None:
        latency = check_number("latency_periods", cfg.latency_periods, nonneg=True) / rate
    noise = check_number("noise", cfg.noise, nonneg=True)
    noise_theta = (
        check_number("noise_theta", cfg.noise_theta, nonneg=True)
        if cfg.noise_theta is not None
        else noise * NOISE_THETA_PER_M
    )
    mu_p = check_number("plant_mu_p", cfg.plant_mu_p, positive=True) if cfg.plant_mu_p is not None else None
    c = check_number("plant_c", cfg.plant_c, positive=True) if cfg.plant_c is not None else None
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
    if controller == "learned" and pusher_mu == 0 and cfg.model is None:
        pass  # frictionless: one contact mode, nothing learned (model §14); no model
    elif controller == "learned":
        model = cfg.model if cfg.model is not None else default_model(pusher, slider_name(model_obj.slider))
        if not Path(model).is_file():
            raise FileNotFoundError(
                f"model file {model} not found (train one with `pushpy train`, pass --model, or pick another controller)"
            )
    search_budget = None
    if controller == "miqp" and search == "realtime":
        # Warm-started, budgeted within one period (applying the label, the robot layer and
        # the solver's last iteration past the deadline need the rest: with the whole period
        # as budget every step overran it, measured); the classifier's
        # prediction (the shipped one unless --model says otherwise) is a warm incumbent,
        # which changes the work only.
        search_budget = SEARCH_BUDGET_SHARE / rate
        model = cfg.model if cfg.model is not None else default_model(pusher, slider_name(model_obj.slider))
        if not Path(model).is_file():
            if cfg.model is not None or model_obj.slider.shape != "polygon":
                raise FileNotFoundError(f"model file {model} not found (the real-time search's hint; pass --model)")
            model = None  # a polygon without a trained model: the search runs without a hint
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
    if model is not None and controller == "learned":
        # Checked here so that a mismatch fails before the run; the run itself warns.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelMismatchWarning)
            LearnedMpc(model, model_obj, track, allow_model_mismatch=cfg.allow_model_mismatch, **(mpc or {}))
    plant = check_choice("plant", cfg.plant, PLANTS)
    gap = (
        START_GAP[plant]
        if cfg.pusher_start_gap is None
        else check_number("pusher_start_gap", cfg.pusher_start_gap, nonneg=True)
    )
    robot = settings_dict("robot", cfg.robot)
    if robot is not None:
        try:
            Robot("fom", model_obj, track, robot_settings=robot)
        except SettingsError as e:
            raise SettingsError(f"robot settings {json.dumps(robot)}: {e}") from None
    mujoco = settings_dict("mujoco", cfg.mujoco)
    if plant == "builtin" and (mujoco is not None or cfg.video is not None):
        raise ValueError("mujoco settings and --video need --plant mujoco")
    if plant == "mujoco":
        require("mujoco", "mujoco", "the MuJoCo plant (--plant mujoco)")  # before anything runs
        from pushpy.mujoco_plant import MujocoSettings

        ms = MujocoSettings.from_mapping(mujoco_overrides(mujoco, mu_p, c, (noise, noise, noise_theta), latency, cfg.seed))
        sl = model_obj.slider
        if sl.shape != "polygon":
            ms.validate(sl.c, 0.09, 0.09, radius=float(sl.params["radius"]) if slider == "disk" else None)
    sensing = sensing_dict(cfg.sensing, cfg.seed)
    estimator: dict[str, Any] | bool | None = None
    plant_noise = (noise, noise, noise_theta)
    if cfg.estimator is None:
        # The Sim's default for its camera (MpcSettings::estimator_for_camera: the estimator
        # told the camera, none with the ideal one or the paper's settings). The plant's own
        # pose noise (model §9, --noise) is a camera's noise (the built-in plant's Sim folds it
        # in itself; MuJoCo's is an engine the Sim does not see into); its latency (--latency)
        # delays commands, not frames, and is not.
        if plant == "mujoco" and (noise > 0 or noise_theta > 0):
            offset_free = Mpc(model_obj, track, **(mpc or {})).settings["offset_free"]["enabled"]
            estimator = estimator_for(sensing, rate, plant_noise) if offset_free else False
    elif cfg.estimator is True:
        estimator = estimator_for(sensing, rate, plant_noise)
    elif isinstance(cfg.estimator, bool):
        estimator = cfg.estimator
    else:
        estimator = {**estimator_for(sensing, rate, plant_noise), **(settings_dict("estimator", cfg.estimator) or {})}
    charge = compute_charge(cfg.compute_charge)
    try:  # the Rust core validates both, before anything runs
        Sim(controller="stick", pusher=model_obj, track=track, duration=1.0 / rate, rate=rate, sensing=sensing,
            compute_charge=charge, estimator=estimator)  # fmt: skip
    except SettingsError as e:
        raise SettingsError(f"sensing {json.dumps(sensing)} / compute_charge {charge!r} / estimator: {e}") from None
    name = slider_name(model_obj.slider) if model_obj.slider.shape == "polygon" else slider
    if name == "polygon":
        name = Path(slider).stem + (f"-face{face}" if face else "")
    out = Path(cfg.out) if cfg.out is not None else Path("out") / run_name(pusher, controller, scenario, plant, name)
    return Resolved(
        pusher=pusher, controller=controller, slider=slider, face=face, mu_p=pusher_mu, model=model, scenario=scenario,
        duration=duration, laps=laps, rate=rate, start_offset=offset, pushes=pushes, plant_mu_p=mu_p, plant_c=c,
        pose_noise_std=(noise, noise, noise_theta), latency=latency, seed=cfg.seed, mpc=mpc, plant=plant,
        mujoco=mujoco, robot=robot, sensing=sensing, compute_charge=charge, estimator=estimator, search=search,
        search_budget=search_budget, pusher_start_gap=gap, allow_model_mismatch=cfg.allow_model_mismatch,
        video=cfg.video, out=out, mcap=bool(cfg.mcap), progress=bool(cfg.progress),
    )  # fmt: skip


def sensing_dict(v: Any, seed: int = 0) -> dict[str, Any]:
    """The sensing (model §13) of a run as a mapping of :data:`SENSING_KEYS`: a case name, a mapping
    (``case`` picks the case its other keys override), or ``None`` (ideal). The noise seed is
    the run's unless the mapping sets one."""
    if v is None:
        v = "ideal"
    if isinstance(v, str):
        d: dict[str, Any] = {"case": check_choice("sensing case", v, SENSING_CASES)}
    elif isinstance(v, Mapping):
        d = dict(v)
        unknown = sorted(set(d) - set(SENSING_KEYS))
        if unknown:
            raise ValueError(f"unknown sensing keys {unknown} (known: {', '.join(SENSING_KEYS)})")
        if "case" in d:
            check_choice("sensing case", d["case"], SENSING_CASES)
    else:
        raise ValueError(f"sensing must be a case name ({', '.join(SENSING_CASES)}) or a mapping, got {v!r}")
    d.setdefault("seed", seed)
    return d


def estimator_for(
    sensing: Mapping[str, Any], rate: float, pose_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> dict[str, Any]:
    """The estimator's measurement model for a run's camera, with the plant's own pose noise
    folded in: its noise (with a floor, so an ideal camera still gives a well-posed filter)
    and its frame rate (``EstimatorSettings::told_camera``). A robot sets these from its own
    sensors; the simulated run knows its camera."""
    from pushpy import _native

    return dict(_native.estimator_for_camera(dict(sensing), rate, tuple(pose_noise_std)))


def compute_charge(v: Any) -> str | float | None:
    """The compute charge of a run: ``None`` (not charged), ``"measured"`` or seconds per step."""
    if v is None or v == "none":
        return None
    if v == "measured":
        return "measured"
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            raise ValueError(f"compute_charge must be 'measured', 'none' or seconds, got {v!r}") from None
    return check_number("compute_charge", v, nonneg=True)


def default_model(pusher: str, slider: str = "square") -> str:
    """The shipped weights of a pusher and slider (package data: :mod:`pushpy.shipped`)."""
    return str(shipped.model_path(pusher, slider))


def run_name(pusher: str, controller: str, scenario: str, plant: str, slider: str = "square") -> str:
    """The default output folder's name of a run."""
    base = f"{pusher}-{controller}-{scenario}" if slider == "square" else f"{pusher}-{slider}-{controller}-{scenario}"
    return base if plant == "builtin" else f"{base}-{plant}"


def settings_dict(name: str, v: Any) -> dict[str, Any] | None:
    """A settings mapping as a dict (``None`` stays ``None``)."""
    if v is None:
        return None
    if not isinstance(v, Mapping):
        raise ValueError(f"{name} settings must be a JSON object, got {type(v).__name__}")
    return dict(v)


def mujoco_overrides(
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
