"""Typed settings: the Rust settings structs of ``pushcore`` as Python classes.

``MpcSettings`` (with its nested ``OffsetFreeSettings``), ``EstimatorSettings``,
``RobotSettings`` and ``SensingSettings`` name and type every field of the Rust struct of the
same name (``OffsetFree`` for the nested one) and document its meaning and unit. Nothing here
validates or holds a default: every object is resolved through the bindings' own parser, the
serde deserialisation a settings dict goes through, so an unknown key, a wrong type or a
non-finite number is the same ``SettingsError`` whether it comes as a dict or as a typed
object, and a field left at ``DEFAULT`` takes the Rust default.

A settings object is also a read-only dict: the keys you set, exactly as you would have
written them in a settings dict (``MpcSettings`` leaves out ``pusher``, which a controller
takes as its first argument). That dict is what every entry point reads, so a typed object
goes wherever a settings dict goes and gives the same controller, the pusher-dependent
defaults included::

    s = pushpy.MpcSettings(max_iter=30)
    pushpy.Sim(mpc_settings=s)                    # as mpc_settings={"max_iter": 30}
    pushpy.Mpc(pushpy.PointPusher(), track, **s)  # as max_iter=30
    pushpy.Robot("fom", robot_settings=pushpy.RobotSettings(accel_limit=2.0))
    pushpy.Sim(estimator=pushpy.EstimatorSettings(gate=50.0), sensing=pushpy.SensingSettings(case="realistic"))

The attributes hold the complete settings: what you set and, for the rest, the defaults of the
object's pusher (the point pusher unless ``pusher=`` or ``default_for``) or camera case.
``to_dict()`` gives them all as plain JSON values, as the getters return them;
``from_dict(d)`` reads any settings dict back (``MpcSettings.from_dict(ctrl.settings)``);
``replace(**changes)`` is ``dataclasses.replace`` through the same parser.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Literal, NoReturn, TypeVar

from pushpy._native import Estimator, LinePusher, Mpc, PointPusher, Robot, SettingsError, goal_task, sensing_settings

__all__ = [
    "DEFAULT",
    "EstimatorSettings",
    "GoalTask",
    "MpcSettings",
    "OffsetFreeSettings",
    "RobotSettings",
    "SensingSettings",
]

PusherName = Literal["point", "line"]
CameraCase = Literal["ideal", "realistic", "noisy"]


class _Default:
    """The value of a field left to the Rust default."""

    def __repr__(self) -> str:
        return "DEFAULT"

    def __reduce__(self) -> str:
        return "DEFAULT"


#: A field left at this takes the Rust default (of the object's pusher or camera case).
DEFAULT: Any = _Default()

_S = TypeVar("_S", bound="_Settings")


def _freeze(v: Any) -> Any:
    """A settings value as an immutable equivalent: sequences (and arrays) become tuples."""
    if isinstance(v, _Settings):
        return v
    if isinstance(v, Mapping):
        return {str(k): _freeze(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return tuple(_freeze(x) for x in v)
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):
        return _freeze(v.tolist())
    return v


def _plain(v: Any) -> Any:
    """A settings value as JSON data: tuples become lists, settings objects dicts."""
    if isinstance(v, _Settings):
        return v.to_dict()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _pusher(name: str) -> Any:
    if name == "point":
        return PointPusher()
    if name == "line":
        return LinePusher()
    raise SettingsError(f"invalid pusher {name!r}: must be 'point' or 'line'")


def _immutable(self: Any, *args: Any, **kwargs: Any) -> NoReturn:
    raise TypeError(f"{type(self).__name__} is immutable: use .replace(**changes)")


def _restore(cls: type[_S], given: dict[str, Any], base: dict[str, Any], pusher: str) -> _S:
    return cls._build(given, base, pusher)


def _checked(cls: type[_S]) -> type[_S]:
    """Makes an unknown keyword of the constructor the parser's ``SettingsError`` (as an
    unknown key of a dict is) instead of Python's ``TypeError``."""
    init: Callable[..., None] = cls.__init__  # type: ignore[misc]
    names = frozenset(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]
    names |= frozenset(cls._init_only)

    @functools.wraps(init)
    def __init__(self: _S, **kwargs: Any) -> None:
        unknown = sorted(kwargs.keys() - names)
        if unknown:
            cls._build(kwargs, {}, "point")  # raises, naming the key
            raise TypeError(f"{unknown[0]!r} is not a keyword of {cls.__name__}(): use {cls.__name__}.from_dict()")
        init(self, **kwargs)

    cls.__init__ = __init__  # type: ignore[method-assign, assignment]
    return cls


class _Settings(dict[str, Any]):
    """A resolved settings object: typed attributes, and the read-only dict of the keys set."""

    #: Nested settings classes by field name.
    _nested: ClassVar[dict[str, type[_Settings]]] = {}
    #: Keys of a settings dict that pick the defaults instead of naming a field.
    _base_keys: ClassVar[tuple[str, ...]] = ()
    #: Init-only keywords of the constructor (``dataclasses.InitVar``), each a base key.
    _init_only: ClassVar[tuple[str, ...]] = ()
    #: Keys the dict view leaves out (given to the entry point otherwise).
    _not_in_view: ClassVar[tuple[str, ...]] = ()

    _given: dict[str, Any]
    _base: dict[str, Any]
    _pusher: str

    # The parser of this settings type: the complete settings (JSON data) of a settings
    # dict, unset fields taking the defaults of `pusher`.
    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def _pusher_of(cls, given: Mapping[str, Any], pusher: str) -> str:
        return pusher

    def __post_init__(self, *initvars: Any) -> None:
        base = {k: v for k, v in zip(self._init_only, initvars, strict=True) if v is not DEFAULT}
        given = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        self._fill({k: v for k, v in given.items() if v is not DEFAULT}, base, "point")

    @classmethod
    def _build(cls: type[_S], given: Mapping[str, Any], base: Mapping[str, Any], pusher: str) -> _S:
        obj = cls.__new__(cls)
        obj._fill(dict(given), dict(base), pusher)
        return obj

    def _fill(self, given: dict[str, Any], base: dict[str, Any], pusher: str) -> None:
        base = {**base, **{k: given.pop(k) for k in self._base_keys if k in given}}
        given = {k: _freeze(v) for k, v in given.items()}
        pusher = self._pusher_of(given, pusher)
        resolved = self._resolve({**base, **given}, pusher)
        self._set(resolved, given, base, pusher)

    def _set(self, resolved: Mapping[str, Any], given: dict[str, Any], base: dict[str, Any], pusher: str) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = resolved.get(f.name, DEFAULT)
            sub = self._nested.get(f.name)
            if sub is not None:
                g = given.get(f.name)
                keys = g._given if isinstance(g, _Settings) else dict(g) if isinstance(g, Mapping) else {}
                v = sub.__new__(sub)
                v._set(resolved[f.name], dict(keys), {}, pusher)
                if f.name in given:
                    given[f.name] = v
            object.__setattr__(self, f.name, _freeze(v))
        object.__setattr__(self, "_given", given)
        object.__setattr__(self, "_base", base)
        object.__setattr__(self, "_pusher", pusher)
        view = {**base, **{k: v for k, v in given.items() if k not in self._not_in_view}}
        dict.clear(self)
        dict.update(self, view)

    @classmethod
    def from_dict(cls: type[_S], d: Mapping[str, Any]) -> _S:
        """The settings of a settings dict (as a controller, ``Sim`` or ``Robot`` reads it:
        unknown keys and invalid values raise ``SettingsError``), e.g. of a getter's result."""
        if isinstance(d, cls):
            return d
        return cls._build(dict(d), {}, "point")

    def to_dict(self) -> dict[str, Any]:
        """Every field as JSON data (lists, nested dicts), as the getters return settings."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def replace(self: _S, **changes: Any) -> _S:
        """A copy with ``changes`` (``dataclasses.replace``), resolved by the same parser."""
        return type(self)._build({**self._given, **changes}, self._base, self._pusher)

    @property
    def fields_set(self) -> frozenset[str]:
        """The fields set explicitly; the others hold their defaults."""
        return frozenset(self._given)

    def __reduce__(self) -> Any:
        return (_restore, (type(self), dict(self._given), dict(self._base), self._pusher))

    __setitem__ = _immutable
    __delitem__ = _immutable
    __ior__ = _immutable  # type: ignore[assignment]
    clear = _immutable
    pop = _immutable  # type: ignore[assignment]
    popitem = _immutable
    setdefault = _immutable  # type: ignore[assignment]
    update = _immutable  # type: ignore[assignment]


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class OffsetFreeSettings(_Settings):
    """Offset-free tracking (model §5's MPC with a disturbance observer; Rust
    ``pushcore::mpc::OffsetFree``), the ``offset_free`` field of ``MpcSettings``. Unset fields
    take the pusher's default (``OffsetFree::default_for``): the line pusher's observer is
    faster."""

    enabled: bool = DEFAULT
    """Estimate the disturbance and plan with it (off in the paper's settings)."""
    time_constant: float = DEFAULT
    """Observer time constant τ [s]."""
    max_velocity: float = DEFAULT
    """Bound on the disturbance velocities ``|d_x|, |d_y|, |d_p|`` [m/s]."""
    max_rate: float = DEFAULT
    """Bound on the disturbance turn rate ``|d_ω|`` [rad/s]."""
    jump: float = DEFAULT
    """Position innovation above which an observer update is skipped [m]."""
    reset_jump: float = DEFAULT
    """Position innovation above which the estimate is reset [m]."""
    window: float = DEFAULT
    """Length of the prediction window [s]."""
    integral_gain: float = DEFAULT
    """Integral action gain ``k`` on the position error [1/s]; 0 switches it off."""
    integral_limit: float = DEFAULT
    """Bound on each component of the integral state ``z`` [m]."""
    integral_window: float = DEFAULT
    """The error is integrated only while ``|e_xy|`` is at most this [m]."""
    integral_mirror: bool = DEFAULT
    """Mirror the lateral integral on clockwise stretches of the track."""
    target: bool = DEFAULT
    """Plan around the steady-state target of the disturbed model (off: the disturbance only
    enters the predicted motion)."""
    target_max_angle: float = DEFAULT
    """Bound on the target's heading offset ``|δθ_s|`` [rad]."""

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        mpc = Mpc(_pusher(pusher), estimator=False, offset_free=doc)
        out: dict[str, Any] = mpc.settings["offset_free"]
        return out

    @classmethod
    def default_for(cls, pusher: PusherName, **changes: Any) -> OffsetFreeSettings:
        """The project's default for ``pusher`` (``OffsetFree::default_for``), with ``changes``."""
        return cls._build(changes, {}, pusher)


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class MpcSettings(_Settings):
    """Settings of the convex MPC (model §5-6; Rust ``pushcore::mpc::MpcSettings``): what the
    controller classes take as keywords and ``Sim`` / ``Robot`` as ``mpc_settings``. Unset
    fields take the project's default for ``pusher`` (``MpcSettings::default_for``: the
    paper's values with offset-free tracking on); ``paper()`` starts from the paper's.

    As a dict it holds the keys set but ``pusher``, so ``Mpc(pusher, track, **s)`` works."""

    _nested: ClassVar[dict[str, type[_Settings]]] = {"offset_free": OffsetFreeSettings}
    _base_keys: ClassVar[tuple[str, ...]] = ("paper",)
    _not_in_view: ClassVar[tuple[str, ...]] = ("pusher",)

    pusher: PusherName = DEFAULT
    """The pusher the weights are for (``"point"`` or ``"line"``); a controller takes its
    pusher as its first argument, and the settings must be for that one."""
    horizon: int = DEFAULT
    """Horizon length ``N`` [steps]; fixed after construction."""
    step: float = DEFAULT
    """Discretisation step ``h`` [s]."""
    segments: tuple[int, ...] = DEFAULT
    """Steps per segment of the mode schedule (8 segments); they sum to ``horizon``."""
    q: tuple[float, ...] = DEFAULT
    """Diagonal of the stage state weight ``Q`` on the ``[x, y, θ, p]`` errors [1/m², 1/m²,
    1/rad², 1/m²]."""
    q_terminal: tuple[float, ...] = DEFAULT
    """Diagonal of the terminal weight ``Q_N``, added to ``Q`` on the last state (units of ``q``)."""
    r: tuple[float, ...] = DEFAULT
    """Diagonal of the input weight ``R``, one per input (3 point, 5 line), all > 0 [s²/m²,
    s²/rad² for the input velocities]."""
    mode_cost: tuple[float, ...] = DEFAULT
    """Mode cost ``W_m`` of a non-sticking segment (model §6), one per segment, >= 0 [-]."""
    family: tuple[str, ...] = DEFAULT
    """The family-of-modes schedules (8 characters of ``012``, no relaxed segment), tried in
    order; the fallback of every controller."""
    tol_gap_abs: float = DEFAULT
    """Clarabel ``tol_gap_abs``, absolute duality gap [-]."""
    tol_gap_rel: float = DEFAULT
    """Clarabel ``tol_gap_rel``, relative duality gap [-]."""
    tol_feas: float = DEFAULT
    """Clarabel ``tol_feas``, relative primal and dual residual [-]."""
    tol_infeas_abs: float = DEFAULT
    """Clarabel ``tol_infeas_abs``, absolute infeasibility certificate [-]."""
    tol_infeas_rel: float = DEFAULT
    """Clarabel ``tol_infeas_rel``, relative infeasibility certificate [-]."""
    iterative_refinement: bool = DEFAULT
    """Clarabel's iterative refinement of every KKT solve (off: 2-2.5x faster, no measurable
    change on these QPs)."""
    max_iter: int = DEFAULT
    """Interior-point iteration limit per QP [iterations]."""
    time_limit: float | None = DEFAULT
    """Wall-clock limit per QP solve [s]; ``None``: no limit."""
    offset_free: OffsetFreeSettings = DEFAULT
    """Offset-free tracking: the disturbance observer the MPC plans with (a dict or an
    ``OffsetFreeSettings``; unset keys take the pusher's default)."""
    plan_switches: bool = DEFAULT
    """Planned lobe switches (model §16): on the 8-track with the point pusher, the nominal
    crosses each lobe switch on a planned trajectory of the model instead of jumping. Off by
    default."""

    @classmethod
    def _pusher_of(cls, given: Mapping[str, Any], pusher: str) -> str:
        return str(given.get("pusher", pusher))

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        doc = {k: v for k, v in doc.items() if k != "pusher"}
        for k in ("track", "estimator"):  # the keywords of Mpc that are not settings
            if k in doc:
                raise SettingsError(f"unknown field `{k}` of the MPC settings")
        out: dict[str, Any] = Mpc(_pusher(pusher), estimator=False, **doc).settings
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MpcSettings:
        """The settings of a settings dict (as the controllers read it: ``{"paper": True}``
        starts from the paper's settings; unknown keys and invalid values raise
        ``SettingsError``), e.g. ``MpcSettings.from_dict(ctrl.settings)``."""
        return super().from_dict(d)

    @classmethod
    def default_for(cls, pusher: PusherName, **changes: Any) -> MpcSettings:
        """The project's default for ``pusher`` (``MpcSettings::default_for``), with ``changes``."""
        return cls._build(changes, {}, pusher)

    @classmethod
    def paper(cls, pusher: PusherName = "point", **changes: Any) -> MpcSettings:
        """The paper's settings for ``pusher`` (``MpcSettings::paper``, model §5: offset-free
        tracking off), with ``changes``; as a dict ``{"paper": True, **changes}``."""
        return cls._build(changes, {"paper": True}, pusher)


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class EstimatorSettings(_Settings):
    """Settings of the offset-free state estimator, an EKF on ``[x, y, θ, p, d]`` (Rust
    ``pushcore::estimator::EstimatorSettings``): what ``estimator=`` takes on the controllers,
    ``Sim`` and ``Robot``, and ``Estimator(settings=...)``. Unset fields take the pusher's
    default (``EstimatorSettings::default_for``; the point pusher's unless ``default_for``),
    and a controller fills them with its own pusher's, as it does for a dict."""

    enabled: bool = DEFAULT
    """Run the filter (off: the newest frame's state passes through with ``d = 0``)."""
    sigma_slider_pos: float = DEFAULT
    """Standard deviation of the measured slider position, per axis, ``σ_s`` [m]."""
    sigma_slider_angle: float = DEFAULT
    """Standard deviation of the measured slider angle ``σ_θ`` [rad]."""
    sigma_pusher_pos: float = DEFAULT
    """Standard deviation of the measured pusher reference point, per axis, ``σ_p`` [m]."""
    rate: float = DEFAULT
    """Nominal frame rate [Hz]: turns ``time_constant`` into the disturbance's process noise."""
    time_constant: float = DEFAULT
    """Time constant of the disturbance estimate τ [s]."""
    position_noise: float = DEFAULT
    """Process noise density on ``x, y``, ``q_s`` [m/√s]."""
    contact_noise: float = DEFAULT
    """Process noise density on the contact coordinate ``p``, ``q_p`` [m/√s]."""
    angle_noise: float = DEFAULT
    """Process noise density on ``θ``, ``q_θ`` [rad/√s]."""
    initial_disturbance_std: tuple[float, ...] = DEFAULT
    """Initial standard deviation of ``d = (d_x, d_y, d_ω, d_p)`` [m/s, m/s, rad/s, m/s]."""
    max_velocity: float = DEFAULT
    """Bound on ``|d_x|, |d_y|, |d_p|`` [m/s]."""
    max_rate: float = DEFAULT
    """Bound on ``|d_ω|`` [rad/s]."""
    reset_jump: float = DEFAULT
    """Slider position innovation above which the filter resets [m]."""
    gate: float = DEFAULT
    """Normalised innovation (NIS) above which a frame is rejected [-] (chi-square, 5 degrees
    of freedom)."""
    max_rejections: int = DEFAULT
    """Consecutive rejected frames after which the filter resets [frames]."""
    latency_compensation: bool = DEFAULT
    """Predict the estimate from a frame's sample time to the time asked for."""
    max_substep: float = DEFAULT
    """Longest integration substep ``h_max`` [s], in (0, 0.01]."""
    tip_radius: float = DEFAULT
    """Radius of the pusher's round tip; the measured reference point is its centre [m]."""

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        out: dict[str, Any] = Estimator(_pusher(pusher), settings=doc).settings
        return out

    @classmethod
    def default_for(cls, pusher: PusherName, **changes: Any) -> EstimatorSettings:
        """The default for ``pusher`` (``EstimatorSettings::default_for``), with ``changes``."""
        return cls._build(changes, {}, pusher)


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class RobotSettings(_Settings):
    """Settings of the robot layer (model §12, docs/robot.md; Rust
    ``pushcore::robot::RobotSettings``): ``robot_settings=`` of ``Sim`` and ``Robot``."""

    period: float = DEFAULT
    """Control period [s]; ``Sim`` and ``Robot`` set it from their ``rate``."""
    speed_limit: float = DEFAULT
    """Pusher speed limit [m/s]."""
    accel_limit: float = DEFAULT
    """Pusher acceleration limit [m/s²]."""
    turn_rate_limit: float = DEFAULT
    """Line pusher turn-rate limit [rad/s]."""
    contact_gap: float = DEFAULT
    """In contact when the gap is at most this [m]."""
    release_gap: float = DEFAULT
    """Leave contact at once when the gap exceeds this [m]."""
    release_steps: int = DEFAULT
    """Leave contact after this many consecutive out-of-contact measurements [steps]."""
    face_tolerance: float = DEFAULT
    """``|p|`` up to ``p_max`` plus this counts as on the face, and is clamped [m]."""
    max_misalignment: float = DEFAULT
    """Line pusher: largest bar angle to the face that counts as in contact [rad]."""
    tip_radius: float = DEFAULT
    """Radius of the pusher's round tip; its reference point is the tip's centre [m]."""
    approach_speed: float = DEFAULT
    """Transit speed of the approach [m/s]."""
    approach_speed_final: float = DEFAULT
    """Speed of the final move onto the face [m/s]."""
    approach_gain: float = DEFAULT
    """Proportional gain of the approach's transit moves [1/s]."""
    standoff: float = DEFAULT
    """Distance of the stand-off line from the face [m]."""
    clearance: float = DEFAULT
    """Clearance beside the slider while going round it [m]."""
    hold_steps: int = DEFAULT
    """Steps the last command is held on a bad measurement before ramping down [steps]."""
    limit_in_mpc: bool = DEFAULT
    """Give the acceleration limit to the MPC as well (its soft command-rate rows)."""

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        out: dict[str, Any] = Robot("stick", pusher, robot_settings=doc).settings
        if "period" in doc:  # the Robot sets its period from its rate; the parser checked it
            out["period"] = float(doc["period"])
        return out


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class SensingSettings(_Settings):
    """The camera of model §13 (Rust ``pushcore::sensing::SensingSettings``): ``sensing=`` of
    ``Sim``. Unset fields take the ``case``'s values: ``"ideal"`` (a frame every control
    period, exact), ``"realistic"`` (a lab's motion capture) or ``"noisy"``. Validated at a
    control rate of 250 Hz (the frames in flight depend on it; a ``Sim`` checks its own)."""

    _base_keys: ClassVar[tuple[str, ...]] = ("case",)
    _init_only: ClassVar[tuple[str, ...]] = ("case",)

    case: dataclasses.InitVar[CameraCase] = DEFAULT
    """The named camera the other fields override: ``"ideal"`` (the default), ``"realistic"``
    or ``"noisy"``."""
    camera_rate: float = DEFAULT
    """Camera rate ``f_cam`` [Hz]; 0: a frame every control period."""
    slider_position_std: float = DEFAULT
    """Slider position noise ``σ_s``, per axis [m]."""
    slider_angle_std: float | None = DEFAULT
    """Slider angle noise ``σ_θ`` [rad]; ``None``: ``σ_s / 0.045``. Reads as the value in effect."""
    pusher_position_std: float = DEFAULT
    """Pusher position noise ``σ_p``, per axis [m]."""
    pusher_angle_std: float | None = DEFAULT
    """Pusher angle noise [rad]; ``None``: ``σ_p / 0.015``. Reads as the value in effect."""
    latency: float = DEFAULT
    """Delay from a frame's sample time to its arrival [s], in [0, 1]."""
    drop_rate: float = DEFAULT
    """Probability that a frame is lost [-], in [0, 1)."""
    seed: int = DEFAULT
    """Seed of the noise and the losses."""

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        out: dict[str, Any] = sensing_settings(doc, 250.0)
        return out

    def _set(self, resolved: Mapping[str, Any], given: dict[str, Any], base: dict[str, Any], pusher: str) -> None:
        super()._set(resolved, given, base, pusher)
        object.__setattr__(self, "case", base.get("case", "ideal"))


@_checked
@dataclasses.dataclass(frozen=True, kw_only=True)
class GoalTask(_Settings):
    """A goal pose with its tolerances (model §15; Rust ``pushcore::task::GoalTask``):
    ``task=`` of ``Robot`` and ``Sim``, as the dict ``{"goal": [x, y, θ], ...}`` of the keys
    set. The goal is reached when the planner is done, the pose is within both tolerances and
    the command is zero (docs/goals.md)."""

    goal: tuple[float, float, float] = DEFAULT
    """The goal pose ``(x, y, θ)`` of the slider's body frame [m, m, rad]."""
    tolerance: tuple[float, float] = DEFAULT
    """``(e_pos [m], e_θ [rad])``; default 2 mm and 2 degrees."""
    planner: dict[str, Any] = DEFAULT
    """The goal planner's settings (``pushpy.goal.Settings``' keys, in units of the slider's size)."""
    planner_rate: float = DEFAULT
    """The planner's rate [Hz] (default 20): it runs every ``round(rate / planner_rate)`` steps."""
    workspace: tuple[float, float, float, float] | None = DEFAULT
    """``(x_min, y_min, x_max, y_max)`` the slider must stay within [m]; ``None``: anywhere."""
    finger_box: tuple[float, float, float, float] | None = DEFAULT
    """The same for the finger's centre [m]."""
    position_gain: float = DEFAULT
    """Gain on the finger's position error from the planner's reference [1/s]."""
    stop_tolerance: float | None = DEFAULT
    """The planner's stop (RMS point distance) [m]; ``None``: from ``tolerance``."""
    push_tracker: str = DEFAULT
    """What drives the finger while it presses in a push: ``"mpc"`` (the default: the sticking
    MPC on the pushed face, tracking the push's arc at the control rate) or ``"reference"``
    (the planner's reference, re-planned at its rate; docs/goals.md)."""

    @classmethod
    def _resolve(cls, doc: dict[str, Any], pusher: str) -> dict[str, Any]:
        out: dict[str, Any] = goal_task({k: _plain(v) for k, v in doc.items()})
        return out
