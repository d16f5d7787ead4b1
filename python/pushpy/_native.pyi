"""Type stubs of the Rust extension ``pushpy._native`` (hand-written; see crates/pushpy)."""

from collections.abc import Iterator, Mapping, Sequence
from os import PathLike
from typing import Any, Literal, final, type_check_only

import numpy as np
import numpy.typing as npt
from typing_extensions import Self, deprecated

_ArrayLike = npt.ArrayLike
_FloatArray = npt.NDArray[np.float64]
_Schedule = str | Sequence[int]
_Mode = int | str | None

__all__ = [
    "PushError",
    "WeightsError",
    "SolverError",
    "ModelMismatchError",
    "ModelMismatchWarning",
    "SettingsError",
    "InputError",
    "PlanError",
    "Slider",
    "PointPusher",
    "LinePusher",
    "Track",
    "Plant",
    "Mpc",
    "MpcResult",
    "HybridMpc",
    "LearnedMpc",
    "SearchResult",
    "Sim",
    "Robot",
    "RobotOutput",
    "PlantStep",
    "Estimator",
    "GoalPlanner",
    "write_mcap",
    "sensing_settings",
    "estimator_for_camera",
    "resolve_velocity",
    "goal_task",
    "__version__",
]

__version__: str

class PushError(Exception):
    """Root of every error raised by pushpy."""

class SettingsError(PushError, ValueError):
    """A setting is unknown, out of range or not changeable."""

class InputError(PushError, ValueError):
    """A state, input or array argument is invalid (NaN, wrong shape, off the face)."""

class PlanError(SettingsError):
    """No plan exists from this pose (every push takes the slider out of the workspace)."""

class WeightsError(PushError):
    """A model weights file is invalid or does not match."""

class SolverError(PushError):
    """The QP solver could not be set up or failed."""

class ModelMismatchError(WeightsError):
    """A learned model was labelled with other settings, slider or pusher than the
    controller's (or records none); the message names each differing field and both values."""

class ModelMismatchWarning(UserWarning):
    """A learned model that does not match its controller is used because
    ``allow_model_mismatch=True`` said so; the message names what was accepted."""

@final
class Slider:
    """A slider (model §1, §11, §14): ``Slider(shape="rectangle", a=0.09, b=0.09, radius=0.045,
    mass=0.827, gravity=9.81, mu_g=0.35, pressure_scale=1.0)``; ``Slider.disk()`` and
    ``Slider.square()`` for the paper's two objects, ``Slider.polygon(...)`` and
    ``Slider.tee()`` for outlines pushed on a face."""

    def __new__(cls, **params: Any) -> Self: ...
    @staticmethod
    def disk(radius: float = 0.045, **params: float) -> Slider:
        """The disk of model §11 (the point pusher's experiment A object)."""
    @staticmethod
    def square(side: float = 0.09, **params: float) -> Slider:
        """The square of model §1."""
    @staticmethod
    def polygon(
        vertices: Sequence[Sequence[float]] | None = None,
        *,
        pieces: Sequence[Sequence[Sequence[float]]] | None = None,
        face: int = 0,
        centre_of_mass: Sequence[float] | None = None,
        **params: float,
    ) -> Slider:
        """A polygon slider (model §14) from ``vertices`` (counter-clockwise) or convex
        ``pieces``, pushed on ``face``; ``c`` replaces the uniform-pressure integral."""
    @staticmethod
    def tee(face: int = 0, s: float = 0.03, **params: float) -> Slider:
        """The T of Push-T (model §14): a ``4s x s`` bar on an ``s x 3s`` stem."""
    def with_face(self, face: int) -> Slider:
        """The same polygon pushed on another face."""
    def faces(self, pusher_radius: float = 0.0) -> list[dict[str, Any]]:
        """A polygon's faces: ``index``, ``start``, ``end``, ``length``, ``midpoint``,
        ``normal``, ``tangent``, ``p_min``, ``p_max``, ``reachable``."""
    @property
    def face(self) -> int | None:
        """A polygon's pushed face (``None`` for the rectangle and the disk)."""
    @property
    def vertices(self) -> _FloatArray | None:
        """A polygon's ``(n, 2)`` boundary vertices, body frame (``None`` otherwise)."""
    @property
    def pieces(self) -> list[list[list[float]]]:
        """A polygon's convex pieces, body frame (empty otherwise)."""
    @property
    def model_name(self) -> str:
        """The name the slider's shipped models go by: ``square``, ``disk``, ``tee-face<k>``,
        ``polygon``."""
    @property
    def area(self) -> float:
        """The outline's area [m²]."""
    @property
    def mirror_symmetric(self) -> bool:
        """Whether model §7's mirror symmetry holds for this slider and face."""
    @property
    def face_angle(self) -> float:
        """Pusher heading minus slider heading that lays a bar along the pushed face."""
    def locate(self, q: Sequence[float], margin: float = 0.0) -> tuple[float, float, bool]:
        """``(s, gap, on_face)`` of a body-frame point against the outline grown by ``margin``."""
    @property
    def shape(self) -> str:
        """``"rectangle"``, ``"disk"`` or ``"polygon"``."""
    @property
    def s_max(self) -> float:
        """Largest ``|s|`` of the contact coordinate (``b/2`` [m], or the disk's 1.0 rad)."""
    @property
    def contact_error_std(self) -> float:
        """Sampling std of the contact coordinate's error (0.025 m; disk 0.55 rad)."""
    def frame(self, s: float) -> dict[str, list[float]]:
        """Contact frame at ``s``: boundary point ``r``, inward normal ``n``, tangent ``d``."""
    def outline(self, n: int = 64) -> _FloatArray:
        """``(k, 2)`` body-frame outline (a rectangle's 4 corners)."""
    @property
    def f_max(self) -> float:
        """``mu_g m g`` [N]."""
    @property
    def m_max(self) -> float:
        """Maximum friction moment [N m]."""
    @property
    def c(self) -> float:
        """``m_max / f_max`` [m]."""
    @property
    def limit_surface(self) -> _FloatArray:
        """Diagonal of ``A`` in ``t = A w``."""
    @property
    def params(self) -> dict[str, Any]: ...

@type_check_only
class _Pusher:
    kind: str
    nu: int
    n_contacts: int
    p_max: float
    mu_p: float
    slider: Slider
    @property
    def params(self) -> dict[str, Any]:
        """The pusher parameters: ``kind``, ``mu_p``, ``line_width`` (and ``radius`` if set)."""
    def f(self, x: _ArrayLike, u: _ArrayLike) -> _FloatArray:
        """``f(x, u)``; rows of x (k x 4) and u (k x nu) may be stacked."""
    def twist(self, x: _ArrayLike, u: _ArrayLike) -> _FloatArray: ...
    def wrench(self, x: _ArrayLike, u: _ArrayLike) -> _FloatArray: ...
    def pusher_velocity(self, x: _ArrayLike, u: _ArrayLike) -> _FloatArray:
        """World pusher velocity ``[vx, vy, omega]`` implied by (x, u)."""
    def jacobians(self, x: _ArrayLike, u: _ArrayLike) -> tuple[_FloatArray, _FloatArray]:
        """Analytic ``(df/dx, df/du)``."""
    def mode_violation(self, u: _ArrayLike, mode: _Mode = None) -> float:
        """Largest violation of the mode's constraints (<= 0: admissible)."""
    def nominal_input(self, speed: float, curvature: float, curvature_rate: float = 0.0) -> tuple[float, _FloatArray]: ...

@final
class PointPusher(_Pusher):
    """Point pusher (case A): ``PointPusher(slider=None, mu_p=0.3)``."""

    def __new__(cls, slider: Slider | None = None, **params: float) -> Self: ...

@final
class LinePusher(_Pusher):
    """Line pusher (case B): ``LinePusher(slider=None, mu_p=0.3, line_width=0.03)``."""

    def __new__(cls, slider: Slider | None = None, **params: float) -> Self: ...

_PusherLike = PointPusher | LinePusher | str

@final
class Track:
    """A nominal trajectory (model §4)."""

    @staticmethod
    def eight(radius: float = 0.15, speed: float = 0.05) -> Track: ...
    @staticmethod
    def circle(radius: float = 0.15, speed: float = 0.05, ccw: bool = True) -> Track: ...
    @staticmethod
    def line(speed: float = 0.05, heading: float = 0.0) -> Track: ...
    @staticmethod
    def path(waypoints: _ArrayLike, speed: float = 0.05, ramp: float = 0.0) -> Track: ...
    @staticmethod
    def from_json(text: str) -> Track: ...
    def to_json(self) -> str: ...
    @property
    def period(self) -> float | None: ...
    @property
    def duration(self) -> float: ...
    def pose(self, t: float | _ArrayLike) -> _FloatArray: ...
    def twist(self, t: float | _ArrayLike) -> _FloatArray: ...
    def nominal(self, t: float | _ArrayLike, pusher: _PusherLike | None = None) -> tuple[_FloatArray, _FloatArray]:
        """``(x*(t), u*(t))``; t may be an array (rows stacked)."""

@type_check_only
class _Record(Mapping[str, Any]):
    """A typed result with a read-only mapping view over its fields."""

    def __getitem__(self, key: str, /) -> Any: ...
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[str]: ...
    def __contains__(self, key: object, /) -> bool: ...
    def keys(self) -> list[str]: ...  # type: ignore[override]
    def items(self) -> list[tuple[str, Any]]: ...  # type: ignore[override]
    def values(self) -> list[Any]: ...  # type: ignore[override]
    def get(self, key: str, default: Any = None) -> Any: ...
    def as_dict(self) -> dict[str, Any]: ...

@final
class RobotOutput(_Record):
    """What one robot step produced (``out.command`` and ``out["command"]`` alike)."""

    @property
    def command(self) -> _FloatArray: ...
    @property
    def raw_command(self) -> _FloatArray: ...
    @property
    def phase(self) -> str: ...
    @property
    def limited(self) -> list[str]: ...
    @property
    def state(self) -> _FloatArray: ...
    @property
    def p(self) -> float | None: ...
    @property
    def gap(self) -> float | None: ...
    @property
    def contact_made(self) -> bool: ...
    @property
    def compute_time(self) -> float: ...
    @property
    def schedule(self) -> str | None: ...
    @property
    def objective(self) -> float | None: ...
    @property
    def certified(self) -> bool | None: ...
    @property
    def search_gap(self) -> float | None: ...
    @property
    def u0(self) -> _FloatArray | None: ...
    @property
    def fallback(self) -> str | None: ...
    @property
    def goal(self) -> dict[str, Any] | None:
        """A goal task's step (``None`` with a track): ``phase`` (transit / push / done),
        ``reached``, ``planned`` (the planner ran), ``error`` (position [m], angle [rad]),
        the reference's ``position`` and ``velocity``, its ``plan`` and the transit ``path``."""

@final
class PlantStep(_Record):
    """What one plant step did: the contact at its end and the integration's counters."""

    @property
    def contacts(self) -> list[dict[str, Any]]: ...
    @property
    def in_contact(self) -> bool: ...
    @property
    def mode(self) -> str: ...
    @property
    def mode_code(self) -> int: ...
    @property
    def gap(self) -> float: ...
    @property
    def twist(self) -> list[float]: ...
    @property
    def substeps(self) -> int: ...
    @property
    def lcp_failures(self) -> int: ...
    @property
    def lcp_retries(self) -> int: ...
    @property
    def max_pivots(self) -> int: ...
    @property
    def dropped_commands(self) -> int: ...

@final
class Plant:
    """The velocity-driven quasi-static plant (model §8)."""

    def __new__(cls, x0: _ArrayLike, pusher: _PusherLike | None = None, **settings: Any) -> Self: ...
    def step(self, cmd: _ArrayLike, duration: float) -> PlantStep:
        """Holds the pusher velocity ``cmd`` for ``duration`` s. The info's ``mode`` is always a
        name (``"separated"``, ``"stick"``, ``"slide_left"``, ``"slide_right"``, as each entry of
        ``contacts``) and ``mode_code`` the trace's code (-1, 0, 1, 2)."""
    @property
    def state(self) -> _FloatArray: ...
    def measure(self) -> _FloatArray: ...
    @property
    def slider_pose(self) -> _FloatArray: ...
    @property
    def pusher_pose(self) -> _FloatArray: ...
    @property
    def gap(self) -> float: ...
    @property
    def time(self) -> float: ...
    @property
    def contact(self) -> dict[str, Any]: ...
    def push(self, dx: float, dy: float, dtheta: float) -> None: ...

def resolve_velocity(pusher: _PusherLike, x: _ArrayLike, v: _ArrayLike) -> dict[str, Any]:
    """Instantaneous contact resolution for a flush pusher at zero gap."""

@final
class MpcResult:
    objective: float
    qp_objective: float
    status: str
    fallback: str
    schedule_used: str | None
    iterations: int
    qp_solves: int
    solve_time: float
    compute_time: float
    certified: bool | None
    gap: float
    @property
    def u0(self) -> _FloatArray: ...
    @property
    def command(self) -> _FloatArray: ...
    @property
    def states(self) -> _FloatArray: ...
    @property
    def inputs(self) -> _FloatArray: ...

_ScheduleSource = _Schedule | Literal["family", "sticking"]

@final
class Mpc:
    """Convex MPC (model §5) on a schedule given with each call: a schedule, ``"family"``
    (the family of modes) or ``"sticking"``."""

    def __new__(
        cls,
        pusher: _PusherLike | None = None,
        track: Track | None = None,
        *,
        estimator: bool | dict[str, Any] | None = None,
        **settings: Any,
    ) -> Self: ...
    def step(self, t: float, x: _ArrayLike, schedule: _ScheduleSource, t_sample: float | None = None) -> MpcResult:
        """A control step as ``Sim`` and ``Robot`` take it: the offset-free MPC (observer, or the
        state estimator with ``estimator=``) takes ``x`` as the measurement sampled at
        ``t_sample`` (default ``t``), plans, and remembers the command as applied."""
    def plan(self, t: float, x: _ArrayLike, schedule: _ScheduleSource) -> MpcResult:
        """The plan for one state, stateless (no observation, nothing remembered)."""
    @deprecated("use plan(t, x, schedule)")
    def solve(self, t: float, x: _ArrayLike, schedule: _Schedule) -> MpcResult: ...
    @deprecated('use step(t, x, "family")')
    def step_family(self, t: float, x: _ArrayLike) -> MpcResult: ...
    @deprecated('use plan(t, x, "family")')
    def solve_family(self, t: float, x: _ArrayLike) -> MpcResult: ...
    @deprecated('use step(t, x, "sticking")')
    def step_sticking(self, t: float, x: _ArrayLike) -> MpcResult: ...
    @deprecated('use plan(t, x, "sticking")')
    def solve_sticking(self, t: float, x: _ArrayLike) -> MpcResult: ...
    def solve_qp(
        self, t: float, x: _ArrayLike, schedule: _Schedule, disturbance: _ArrayLike | None = None
    ) -> dict[str, Any]: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    @property
    def estimator_settings(self) -> dict[str, Any] | None: ...

@final
class SearchResult:
    """What the exact search found for one state (``HybridMpc.search``)."""

    schedule: str | None
    objective: float
    lower_bound: float
    certified: bool
    feasible: bool
    gap: float
    nodes: int
    seconds: float
    stats: dict[str, Any]
    """Every statistic: lower_bound, certified, feasible, nodes, failures, runner_up, gap,
    out_of_time, warm_nodes, inherited, prior_pruned, prior_expanded, cut_off, resolves,
    seconds."""

@final
class HybridMpc:
    """Exact hybrid MPC (model §6), the "MPC (MIQP)" controller.

    ``budget`` [s] makes each search anytime (best schedule so far, not certified, with its
    ``gap``); ``search="plain"`` is the search before its refinements (for comparisons);
    ``model_path`` loads a classifier whose prediction is tried as a warm incumbent. In a
    sequence of ``search``/``step`` calls the previous label and dual vectors warm-start the
    next search; ``forget()`` drops them (labels never depend on them, only the work)."""

    def __new__(
        cls,
        pusher: _PusherLike | None = None,
        track: Track | None = None,
        budget: float | None = None,
        search: str | None = None,
        model_path: str | PathLike[str] | None = None,
        *,
        estimator: bool | dict[str, Any] | None = None,
        **settings: Any,
    ) -> Self: ...
    budget: float | None
    def forget(self) -> None: ...
    def search(self, t: float, x: _ArrayLike) -> SearchResult:
        """The exact search for one state."""
    @deprecated("use search(t, x)")
    def solve(self, t: float, x: _ArrayLike) -> tuple[str | None, float, dict[str, Any]]: ...
    def enumerate(self, t: float, x: _ArrayLike) -> tuple[str, float, float] | None: ...
    def label_batch(
        self, times_: _ArrayLike, states: _ArrayLike, disturbances: _ArrayLike | None = None
    ) -> dict[str, Any]: ...
    def features(
        self, times_: _ArrayLike, states: _ArrayLike, symmetry: bool = True
    ) -> tuple[_FloatArray, npt.NDArray[np.bool_]]: ...
    def step(self, t: float, x: _ArrayLike, t_sample: float | None = None) -> MpcResult:
        """A control step (stateful, as ``Mpc.step``): observe, search, plan, remember."""
    def plan(self, t: float, x: _ArrayLike) -> MpcResult:
        """The plan for one state, stateless: search, then the QP of its label."""
    @property
    def settings(self) -> dict[str, Any]:
        """The full effective MPC settings the search labels with."""
    @property
    def estimator_settings(self) -> dict[str, Any] | None: ...
    @property
    def disturbance(self) -> _FloatArray:
        """The disturbance estimate the next step plans around."""

@final
class LearnedMpc:
    """MPC (learned modes): classifier + convex MPC. ``model_path=None`` loads the shipped model
    of the pusher and slider (:func:`pushpy.shipped.model_path`), as ``Sim`` and ``Robot`` do
    for the ``learned`` controller; an explicit path wins.

    The model must have been labelled with this controller's MPC settings, slider and pusher
    (the label-relevant fields; the observer ``offset_free`` and ``family`` cannot change a
    label and are not compared). Otherwise, or when the file records no settings, raises
    :class:`ModelMismatchError` naming each differing field and both values, unless
    ``allow_model_mismatch=True``: then it warns (:class:`ModelMismatchWarning`) and
    ``model_mismatch`` lists what was accepted."""

    def __new__(
        cls,
        model_path: str | PathLike[str] | None = None,
        pusher: _PusherLike | None = None,
        track: Track | None = None,
        allow_model_mismatch: bool = False,
        *,
        estimator: bool | dict[str, Any] | None = None,
        **settings: Any,
    ) -> Self: ...
    def predict(self, t: float, x: _ArrayLike) -> str: ...
    def step(self, t: float, x: _ArrayLike, t_sample: float | None = None) -> MpcResult:
        """A control step as ``Sim`` and ``Robot`` take it: the offset-free MPC (observer, or
        the state estimator with ``estimator=``) takes ``x`` as the measurement sampled at
        ``t_sample`` (default ``t``), the classifier predicts for the state the QP plans
        from, the command is remembered as applied."""
    def plan(self, t: float, x: _ArrayLike) -> MpcResult:
        """The plan for one state, stateless: what ``step`` plans, nothing observed or remembered."""
    @deprecated("use plan(t, x)")
    def solve(self, t: float, x: _ArrayLike) -> MpcResult: ...
    @property
    def disturbance(self) -> _FloatArray:
        """The disturbance estimate the next step plans around."""
    @property
    def model_mismatch(self) -> list[str]:
        """Mismatches accepted by ``allow_model_mismatch=True``, one line each
        (``field: model labelled with A, controller has B``); empty for a matching model."""
    @property
    def labelled_with(self) -> dict[str, Any] | None:
        """``{"mpc": .., "slider": .., "pusher": ..}`` recorded in the file, or None."""
    @property
    def estimator_settings(self) -> dict[str, Any] | None: ...
    @property
    def settings(self) -> dict[str, Any]: ...

@final
class Sim:
    """A closed-loop run (model §9), advanced in chunks."""

    def __new__(
        cls,
        controller: str = "fom",
        pusher: _PusherLike | None = None,
        track: Track | None = None,
        model_path: str | PathLike[str] | None = None,
        duration: float = 10.0,
        rate: float = 250.0,
        start_offset: _ArrayLike | None = None,
        pushes: Sequence[_ArrayLike] | None = None,
        plant: PointPusher | LinePusher | str | None = None,
        pose_noise_std: _ArrayLike | None = None,
        latency: float = 0.0,
        seed: int = 0,
        mpc_settings: dict[str, Any] | None = None,
        robot_settings: dict[str, Any] | None = None,
        pusher_start_gap: float = 0.0,
        engine: Any | None = None,
        allow_model_mismatch: bool = False,
        sensing: str | dict[str, Any] | None = None,
        compute_charge: str | float | None = None,
        search_budget: float | None = None,
        estimator: bool | dict[str, Any] | None = None,
        task: Track | Mapping[str, Any] | None = None,
        start_pose: _ArrayLike | None = None,
        pusher_start: _ArrayLike | None = None,
        start_face: int = 0,
    ) -> Self:
        """``task``: a goal pose instead of the track (as ``Robot``'s), the slider starting at
        ``start_pose`` and the finger at ``pusher_start`` or touching face ``start_face``; the
        run ends at the goal (``trace()["goal_reached"]``) or at ``duration``.
        ``sensing``: model §13's camera (``"ideal"``, ``"realistic"``, ``"noisy"`` or a dict);
        ``compute_charge``: ``None``, ``"measured"`` or seconds per step; ``search_budget``:
        seconds per exact search (``miqp``; ``model_path`` gives it the classifier's hint);
        ``estimator``: the state estimator (``True`` or its settings)."""
    def advance(self, until: float) -> None: ...
    @property
    def model_mismatch(self) -> list[str]:
        """As :attr:`LearnedMpc.model_mismatch` (learned controller only)."""
    @property
    def done(self) -> bool: ...
    @property
    def time(self) -> float: ...
    @property
    def plant_name(self) -> str: ...
    def trace(self) -> dict[str, Any]:
        """Per control step: t, x, x_meas, x_star, u0, command, pusher, gap, contact, schedule,
        objective, status, fallback, iterations, qp_solves, compute_time, phase, limited,
        disturbance, integral, frame_time, deadline, certified, search_gap, estimate, covariance,
        nis; push_rows; goal_reached (a goal task's row at the goal, or ``None``)."""

@final
class Robot:
    """A controller a robot can run (model §12): measured poses in, a limited command out."""

    def __new__(
        cls,
        controller: str = "learned",
        pusher: _PusherLike | None = None,
        track: Track | None = None,
        model_path: str | PathLike[str] | None = None,
        rate: float = 250.0,
        mpc_settings: dict[str, Any] | None = None,
        robot_settings: dict[str, Any] | None = None,
        allow_model_mismatch: bool = False,
        search_budget: float | None = None,
        estimator: bool | dict[str, Any] | None = None,
        task: Track | Mapping[str, Any] | None = None,
    ) -> Self:
        """``task``: the track (default), or a goal pose (``{"goal": [x, y, θ], "tolerance":
        [e_pos, e_θ]}`` or a :class:`pushpy.GoalTask`): the goal planner at its rate, its
        reference followed, ``phase`` transit / push / done; the controller is not run."""
    @property
    def model_mismatch(self) -> list[str]:
        """As :attr:`LearnedMpc.model_mismatch` (learned controller only)."""
    def step(self, t: float, slider_pose: _ArrayLike, pusher_pose: _ArrayLike, t_sample: float | None = None) -> RobotOutput:
        """One period from poses sampled at ``t_sample <= t`` (default ``t``; the state
        estimator predicts a late frame forward to ``t``): command, raw_command, phase
        (contact / approach / bad_measurement / stop), limited, state, p, gap, contact_made,
        compute_time, schedule, objective, u0, fallback."""
    def step_state(self, t: float, x: _ArrayLike) -> RobotOutput: ...
    def reset(self) -> None: ...
    @property
    def in_contact(self) -> bool: ...
    @property
    def task(self) -> dict[str, Any]:
        """``{"track": {...}}`` or ``{"goal": {...}}``, every field."""
    @property
    def settings(self) -> dict[str, Any]: ...

def goal_task(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The complete goal task of a goal document (``{"goal": [x, y, θ], ...}``), every field
    filled with its default: ``goal``, ``tolerance``, ``planner``, ``planner_rate``,
    ``workspace``, ``finger_box``, ``position_gain``, ``stop_tolerance``."""

def sensing_settings(spec: str | dict[str, Any] | None = None, rate: float = 250.0) -> dict[str, Any]:
    """The full sensing settings of ``spec`` (a case name or a dict, as ``Sim(sensing=...)``)
    at control rate ``rate``, every default filled in (model §13): ``camera_rate``,
    ``slider_position_std``, ``slider_angle_std``, ``pusher_position_std``,
    ``pusher_angle_std``, ``latency``, ``drop_rate``, ``seed``."""

def estimator_for_camera(
    spec: str | dict[str, Any] | None = None, rate: float = 250.0, pose_noise_std: Sequence[float] = ...
) -> dict[str, float]:
    """The state estimator's measurement model for a run's camera (``spec`` as
    ``Sim(sensing=...)``, at control rate ``rate``, a plant's own pose noise folded in):
    ``sigma_slider_pos``, ``sigma_slider_angle``, ``sigma_pusher_pos``, ``rate``.

    ``pose_noise_std`` defaults to ``(0.0, 0.0, 0.0)`` (no plant pose noise)."""

def write_mcap(path: str | PathLike[str], sim: Sim, scenario: str = "nominal") -> dict[str, Any]:
    """Writes the run to an MCAP file (Foxglove schemas), atomically."""

@final
class Estimator:
    """The offset-free state estimator (an EKF on ``[x, y, θ, p, d]``, ``docs/realtime.md``)."""

    def __new__(cls, pusher: _PusherLike, settings: dict[str, Any] | str | None = None, **kwargs: Any) -> Self: ...
    def record_command(self, t: float, v: _ArrayLike, in_contact: bool = True) -> str: ...
    def update(self, t_s: float, slider_pose: _ArrayLike, pusher_pose: _ArrayLike, in_contact: bool = True) -> str: ...
    def estimate(self, t: float) -> tuple[_FloatArray, _FloatArray] | None: ...
    def covariance(self) -> _FloatArray: ...
    def innovation(self) -> tuple[_FloatArray, float]: ...
    def snapshot(self) -> dict[str, Any]: ...
    def reset(self) -> None: ...
    @property
    def settings(self) -> dict[str, Any]: ...

@final
class GoalPlanner:
    """The goal-pose planner of model §15 in Rust (``pushpy.goal.make_pusher(..., backend="rust")``).

    ``vertices`` (or ``pieces``, convex polygons whose union is the outline) in the frame of the
    poses, ``centre`` the limit surface's centre there, ``c`` its length, ``radius`` the
    finger's, ``mu`` the finger-slider friction, ``settings`` the fields of
    ``pushpy.goal.Settings``; ``goal`` the outline frame's pose, ``dt`` the control period,
    ``workspace`` and ``finger_box`` ``(x_min, y_min, x_max, y_max)`` or None.
    """

    def __new__(
        cls,
        vertices: _ArrayLike | None,
        centre: _ArrayLike,
        c: float,
        radius: float,
        goal: _ArrayLike,
        dt: float,
        *,
        mu: float = 0.0,
        settings: dict[str, Any] | None = None,
        workspace: _ArrayLike | None = None,
        finger_box: _ArrayLike | None = None,
        tolerance: float | None = None,
        pieces: Sequence[_ArrayLike] | None = None,
    ) -> Self: ...
    def step(
        self, pose: _ArrayLike, finger: _ArrayLike
    ) -> tuple[_FloatArray, _FloatArray, Literal["transit", "push", "done"], dict[str, Any] | None, _FloatArray]:
        """The finger's reference at the next sample: ``(position, velocity, phase, plan, path)``;
        ``plan`` a dict (``face``, ``s``, ``u``, ``time``, ``error``), ``path`` the transit's
        points (K, 2), world frame."""
    def plan(self, pose: _ArrayLike, finger: _ArrayLike) -> dict[str, Any]:
        """The best two pushes from ``pose`` with the finger at ``finger``."""
    def error(self, pose: _ArrayLike) -> float:
        """The RMS distance of the slider's points from their goal positions."""
    def twist(self, face: int, s: float) -> tuple[float, float, float]:
        """The slider's body twist per unit normal travel at the contact ``(face, s)``."""
    @property
    def tolerance(self) -> float: ...
    @property
    def size(self) -> float: ...
    @property
    def contacts(self) -> list[tuple[int, float]]: ...
