"""Type stubs of the Rust extension ``pushpy._native`` (hand-written; see crates/pushpy)."""

from collections.abc import Sequence
from os import PathLike
from typing import Any

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
Schedule = str | Sequence[int]
Mode = int | str | None

__version__: str

class PushError(Exception):
    """Root of every error raised by pushpy."""

class SettingsError(PushError, ValueError):
    """A setting is unknown, out of range or not changeable."""

class InputError(PushError, ValueError):
    """A state, input or array argument is invalid (NaN, wrong shape, off the face)."""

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

class Slider:
    """A slider (model §1, §11): ``Slider(shape="rectangle", a=0.09, b=0.09, radius=0.045,
    mass=0.827, gravity=9.81, mu_g=0.35, pressure_scale=1.0)``; ``Slider.disk()`` and
    ``Slider.square()`` for the paper's two objects."""

    def __init__(self, **params: float | str) -> None: ...
    @staticmethod
    def disk(radius: float = 0.045, **params: float) -> Slider:
        """The disk of model §11 (the point pusher's experiment A object)."""
    @staticmethod
    def square(side: float = 0.09, **params: float) -> Slider:
        """The square of model §1."""
    @property
    def shape(self) -> str:
        """``"rectangle"`` or ``"disk"``."""
    @property
    def s_max(self) -> float:
        """Largest ``|s|`` of the contact coordinate (``b/2`` [m], or the disk's 1.0 rad)."""
    @property
    def contact_error_std(self) -> float:
        """Sampling std of the contact coordinate's error (0.025 m; disk 0.55 rad)."""
    def frame(self, s: float) -> dict[str, list[float]]:
        """Contact frame at ``s``: boundary point ``r``, inward normal ``n``, tangent ``d``."""
    def outline(self, n: int = 64) -> FloatArray:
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
    def limit_surface(self) -> FloatArray:
        """Diagonal of ``A`` in ``t = A w``."""
    @property
    def params(self) -> dict[str, Any]: ...

class _Pusher:
    kind: str
    nu: int
    n_contacts: int
    p_max: float
    mu_p: float
    slider: Slider
    @property
    def params(self) -> dict[str, Any]:
        """The pusher parameters: ``kind``, ``mu_p``, ``line_width``."""
    def f(self, x: ArrayLike, u: ArrayLike) -> FloatArray:
        """``f(x, u)``; rows of x (k x 4) and u (k x nu) may be stacked."""
    def twist(self, x: ArrayLike, u: ArrayLike) -> FloatArray: ...
    def wrench(self, x: ArrayLike, u: ArrayLike) -> FloatArray: ...
    def pusher_velocity(self, x: ArrayLike, u: ArrayLike) -> FloatArray:
        """World pusher velocity ``[vx, vy, omega]`` implied by (x, u)."""
    def jacobians(self, x: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Analytic ``(df/dx, df/du)``."""
    def mode_violation(self, u: ArrayLike, mode: Mode = None) -> float:
        """Largest violation of the mode's constraints (<= 0: admissible)."""
    def nominal_input(self, speed: float, curvature: float, curvature_rate: float = 0.0) -> tuple[float, FloatArray]: ...

class PointPusher(_Pusher):
    """Point pusher (case A): ``PointPusher(slider=None, mu_p=0.3)``."""

    def __init__(self, slider: Slider | None = None, **params: float) -> None: ...

class LinePusher(_Pusher):
    """Line pusher (case B): ``LinePusher(slider=None, mu_p=0.3, line_width=0.03)``."""

    def __init__(self, slider: Slider | None = None, **params: float) -> None: ...

PusherLike = PointPusher | LinePusher | str

class Track:
    """A nominal trajectory (model §4)."""

    @staticmethod
    def eight(radius: float = 0.15, speed: float = 0.05) -> Track: ...
    @staticmethod
    def circle(radius: float = 0.15, speed: float = 0.05, ccw: bool = True) -> Track: ...
    @staticmethod
    def line(speed: float = 0.05, heading: float = 0.0) -> Track: ...
    @staticmethod
    def path(waypoints: ArrayLike, speed: float = 0.05, ramp: float = 0.0) -> Track: ...
    @staticmethod
    def from_json(text: str) -> Track: ...
    def to_json(self) -> str: ...
    @property
    def period(self) -> float | None: ...
    @property
    def duration(self) -> float: ...
    def pose(self, t: float | ArrayLike) -> FloatArray: ...
    def twist(self, t: float | ArrayLike) -> FloatArray: ...
    def nominal(self, t: float | ArrayLike, pusher: PusherLike | None = None) -> tuple[FloatArray, FloatArray]:
        """``(x*(t), u*(t))``; t may be an array (rows stacked)."""

class Plant:
    """The velocity-driven quasi-static plant (model §8)."""

    def __init__(self, x0: ArrayLike, pusher: PusherLike | None = None, **settings: Any) -> None: ...
    def step(self, cmd: ArrayLike, duration: float) -> dict[str, Any]:
        """Holds the pusher velocity ``cmd`` for ``duration`` s. The info's ``mode`` is always a
        name (``"separated"``, ``"stick"``, ``"slide_left"``, ``"slide_right"``, as each entry of
        ``contacts``) and ``mode_code`` the trace's code (-1, 0, 1, 2)."""
    @property
    def state(self) -> FloatArray: ...
    def measure(self) -> FloatArray: ...
    @property
    def slider_pose(self) -> FloatArray: ...
    @property
    def pusher_pose(self) -> FloatArray: ...
    @property
    def gap(self) -> float: ...
    @property
    def time(self) -> float: ...
    @property
    def contact(self) -> dict[str, Any]: ...
    def push(self, dx: float, dy: float, dtheta: float) -> None: ...

def resolve_velocity(pusher: PusherLike, x: ArrayLike, v: ArrayLike) -> dict[str, Any]:
    """Instantaneous contact resolution for a flush pusher at zero gap."""

class MpcResult:
    objective: float
    qp_objective: float
    status: str
    fallback: str
    schedule_used: str | None
    iterations: int
    qp_solves: int
    solve_time: float
    @property
    def u0(self) -> FloatArray: ...
    @property
    def command(self) -> FloatArray: ...
    @property
    def states(self) -> FloatArray: ...
    @property
    def inputs(self) -> FloatArray: ...

class Mpc:
    """Convex MPC for a given schedule (model §5)."""

    def __init__(
        self,
        pusher: PusherLike | None = None,
        track: Track | None = None,
        *,
        estimator: bool | dict[str, Any] | None = None,
        **settings: Any,
    ) -> None: ...
    def step(self, t: float, x: ArrayLike, schedule: Schedule) -> MpcResult:
        """A control step as ``Sim`` and ``Robot`` take it: the offset-free MPC (observer, or the
        state estimator with ``estimator=``) takes ``x`` as the measurement at ``t``, plans,
        and remembers the command."""
    def solve(self, t: float, x: ArrayLike, schedule: Schedule) -> MpcResult:
        """The plan for one state, stateless (no observation, nothing remembered)."""
    def step_family(self, t: float, x: ArrayLike) -> MpcResult: ...
    def solve_family(self, t: float, x: ArrayLike) -> MpcResult: ...
    def step_sticking(self, t: float, x: ArrayLike) -> MpcResult: ...
    def solve_sticking(self, t: float, x: ArrayLike) -> MpcResult: ...
    def solve_qp(
        self, t: float, x: ArrayLike, schedule: Schedule, disturbance: ArrayLike | None = None
    ) -> dict[str, Any]: ...
    @property
    def settings(self) -> dict[str, Any]: ...

class HybridMpc:
    """Exact hybrid MPC (model §6).

    ``budget`` [s] makes each search anytime (best schedule so far, not certified, with its
    ``gap``); ``search="plain"`` is the search before its refinements (for comparisons);
    ``model_path`` loads a classifier whose prediction is tried as a warm incumbent. In a
    sequence of ``solve``/``step`` calls the previous label and dual vectors warm-start the
    next search; ``forget()`` drops them (labels never depend on them, only the work)."""

    def __init__(
        self,
        pusher: PusherLike | None = None,
        track: Track | None = None,
        budget: float | None = None,
        search: str | None = None,
        model_path: str | PathLike[str] | None = None,
        **settings: Any,
    ) -> None: ...
    budget: float | None
    def forget(self) -> None: ...
    def solve(self, t: float, x: ArrayLike) -> tuple[str | None, float, dict[str, Any]]:
        """``(label or None, objective, stats)``; stats: lower_bound, certified, feasible,
        nodes, failures, runner_up, gap, out_of_time, warm_nodes, inherited, prior_pruned,
        prior_expanded, cut_off, resolves, seconds."""
    def enumerate(self, t: float, x: ArrayLike) -> tuple[str, float, float] | None: ...
    def label_batch(self, times_: ArrayLike, states: ArrayLike, disturbances: ArrayLike | None = None) -> dict[str, Any]: ...
    def features(
        self, times_: ArrayLike, states: ArrayLike, symmetry: bool = True
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]: ...
    def step(self, t: float, x: ArrayLike) -> MpcResult:
        """A control step (stateful, as ``Mpc.step``): observe, search, plan, remember."""
    @property
    def settings(self) -> dict[str, Any]:
        """The full effective MPC settings the search labels with."""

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

    def __init__(
        self,
        model_path: str | PathLike[str] | None = None,
        pusher: PusherLike | None = None,
        track: Track | None = None,
        allow_model_mismatch: bool = False,
        *,
        estimator: bool | dict[str, Any] | None = None,
        **settings: Any,
    ) -> None: ...
    def predict(self, t: float, x: ArrayLike) -> str: ...
    def step(self, t: float, x: ArrayLike) -> MpcResult:
        """A control step as ``Sim`` and ``Robot`` take it: the offset-free MPC (observer, or
        the state estimator with ``estimator=``) takes ``x`` as the measurement at ``t``, the
        classifier predicts for the state the QP plans from, the command is remembered."""
    def solve(self, t: float, x: ArrayLike) -> MpcResult:
        """The plan for one state, stateless: predict, solve (nothing observed or remembered)."""
    @property
    def disturbance(self) -> FloatArray:
        """The disturbance estimate the next step plans around."""
    @property
    def model_mismatch(self) -> list[str]:
        """Mismatches accepted by ``allow_model_mismatch=True``, one line each
        (``field: model labelled with A, controller has B``); empty for a matching model."""
    @property
    def labelled_with(self) -> dict[str, Any] | None:
        """``{"mpc": .., "slider": .., "pusher": ..}`` recorded in the file, or None."""
    @property
    def settings(self) -> dict[str, Any]: ...

class Sim:
    """A closed-loop run (model §9), advanced in chunks."""

    def __init__(
        self,
        controller: str = "fom",
        pusher: PusherLike | None = None,
        track: Track | None = None,
        model_path: str | PathLike[str] | None = None,
        duration: float = 10.0,
        rate: float = 250.0,
        start_offset: ArrayLike | None = None,
        pushes: Sequence[ArrayLike] | None = None,
        plant: PointPusher | LinePusher | str | None = None,
        pose_noise_std: ArrayLike | None = None,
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
    ) -> None:
        """``sensing``: model §13's camera (``"ideal"``, ``"realistic"``, ``"noisy"`` or a dict);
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
        nis; push_rows."""

class Robot:
    """A controller a robot can run (model §12): measured poses in, a limited command out."""

    def __init__(
        self,
        controller: str = "learned",
        pusher: PusherLike | None = None,
        track: Track | None = None,
        model_path: str | PathLike[str] | None = None,
        rate: float = 250.0,
        mpc_settings: dict[str, Any] | None = None,
        robot_settings: dict[str, Any] | None = None,
        allow_model_mismatch: bool = False,
        search_budget: float | None = None,
        estimator: bool | dict[str, Any] | None = None,
    ) -> None: ...
    @property
    def model_mismatch(self) -> list[str]:
        """As :attr:`LearnedMpc.model_mismatch` (learned controller only)."""
    def step(
        self, t: float, slider_pose: ArrayLike, pusher_pose: ArrayLike, t_sample: float | None = None
    ) -> dict[str, Any]:
        """One period from poses sampled at ``t_sample <= t`` (default ``t``; the state
        estimator predicts a late frame forward to ``t``): command, raw_command, phase
        (contact / approach / bad_measurement / stop), limited, state, p, gap, contact_made,
        compute_time, schedule, objective, u0, fallback."""
    def step_state(self, t: float, x: ArrayLike) -> dict[str, Any]: ...
    def reset(self) -> None: ...
    @property
    def in_contact(self) -> bool: ...
    @property
    def settings(self) -> dict[str, Any]: ...

def sensing_settings(spec: str | dict[str, Any] | None = None, rate: float = 250.0) -> dict[str, Any]:
    """The full sensing settings of ``spec`` (a case name or a dict, as ``Sim(sensing=...)``)
    at control rate ``rate``, every default filled in (model §13): ``camera_rate``,
    ``slider_position_std``, ``slider_angle_std``, ``pusher_position_std``,
    ``pusher_angle_std``, ``latency``, ``drop_rate``, ``seed``."""

def estimator_for_camera(
    spec: str | dict[str, Any] | None = None, rate: float = 250.0, pose_noise_std: Sequence[float] = (0.0, 0.0, 0.0)
) -> dict[str, float]:
    """The state estimator's measurement model for a run's camera (``spec`` as
    ``Sim(sensing=...)``, at control rate ``rate``, a plant's own pose noise folded in):
    ``sigma_slider_pos``, ``sigma_slider_angle``, ``sigma_pusher_pos``, ``rate``."""

def write_mcap(path: str | PathLike[str], sim: Sim, scenario: str = "nominal") -> dict[str, Any]:
    """Writes the run to an MCAP file (Foxglove schemas), atomically."""

class Estimator:
    """The offset-free state estimator (an EKF on ``[x, y, θ, p, d]``, ``docs/realtime.md``)."""

    def __init__(self, pusher: PusherLike, settings: dict[str, Any] | str | None = None, **kwargs: Any) -> None: ...
    def record_command(self, t: float, v: ArrayLike, in_contact: bool = True) -> str: ...
    def update(self, t_s: float, slider_pose: ArrayLike, pusher_pose: ArrayLike, in_contact: bool = True) -> str: ...
    def estimate(self, t: float) -> tuple[FloatArray, FloatArray] | None: ...
    def covariance(self) -> FloatArray: ...
    def innovation(self) -> tuple[FloatArray, float]: ...
    def snapshot(self) -> dict[str, Any]: ...
    def reset(self) -> None: ...
    @property
    def settings(self) -> dict[str, Any]: ...
