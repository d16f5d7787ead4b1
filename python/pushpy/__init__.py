"""pushpy: real-time hybrid MPC for robotic planar pushing.

A Rust core (``pushpy._native``) implements the quasi-static pusher-slider model, the
nominal tracks, the velocity-driven plant, the convex MPC, the exact mode-schedule search
and the learned schedule classifier of Hogan, Romo Grau and Rodriguez (ICRA 2018); this
package adds the command line, lap drivers and plots.

A citation "model §N" in this package's docstrings and comments means section N of
``docs/model.md``, which states the equations, parameters and conventions the code implements.
"""

from pushpy import _native
from pushpy._extras import MissingExtraError
from pushpy._native import (
    Estimator,
    HybridMpc,
    InputError,
    LearnedMpc,
    LinePusher,
    ModelMismatchError,
    ModelMismatchWarning,
    Mpc,
    MpcResult,
    Plant,
    PlantStep,
    PointPusher,
    PushError,
    Robot,
    RobotOutput,
    SearchResult,
    SettingsError,
    Sim,
    Slider,
    SolverError,
    Track,
    WeightsError,
    resolve_velocity,
    write_mcap,
)
from pushpy.settings import (
    EstimatorSettings,
    GoalTask,
    MpcSettings,
    OffsetFreeSettings,
    RobotSettings,
    SensingSettings,
)
from pushpy.sliders import make_pusher, make_slider

__version__: str = _native.__version__

__all__ = [
    "Estimator",
    "EstimatorSettings",
    "GoalTask",
    "HybridMpc",
    "LearnedMpc",
    "Mpc",
    "MpcResult",
    "MpcSettings",
    "InputError",
    "LinePusher",
    "MissingExtraError",
    "ModelMismatchError",
    "ModelMismatchWarning",
    "OffsetFreeSettings",
    "Plant",
    "PlantStep",
    "PointPusher",
    "PushError",
    "Robot",
    "RobotOutput",
    "RobotSettings",
    "SearchResult",
    "SensingSettings",
    "SettingsError",
    "Sim",
    "Slider",
    "SolverError",
    "Track",
    "WeightsError",
    "__version__",
    "make_pusher",
    "make_slider",
    "resolve_velocity",
    "write_mcap",
]
