"""Closed-loop laps of the 8-track (model §9): scenarios, metrics, outputs.

One concern per module, each importing only those above it in this list:
:mod:`~pushpy.laps.config` (what a run is), :mod:`~pushpy.laps.resolve` (validation and
defaults), :mod:`~pushpy.laps.metrics`, :mod:`~pushpy.laps.outputs` (files and tables),
:mod:`~pushpy.laps.runner` (simulate, measure, write) and :mod:`~pushpy.laps.batch`
(compare and sweep). This package re-exports their public names.

A run is described by a :class:`LapsConfig` (the CLI flags of ``pushpy laps``, or the keys
of a scenario JSON file); :func:`run` simulates it with :class:`pushpy.Sim` and writes, into
``config.out``: ``metrics.json``, ``metrics.md``, four PNGs and ``run.mcap``. Nothing is
written before the simulation completes, and the outputs are built in a staging directory
inside ``out`` and moved into place one by one with ``os.replace``, so an interrupted or
failed run leaves neither half-written files nor temporaries behind.

Scenarios:

* ``nominal``: the model §9 start offset ``(0, 20 mm, 0.1 rad, 0)``, no pushes, 7 laps.
* ``perturbed``: starts on the track (zero offset, so every error is a push's), one lap by
  default, and four pushes per lap at 1/8, 3/8, 5/8 and 7/8 of it. Each push moves the
  slider 15 mm sideways (perpendicular to the nominal heading at that instant) and turns it
  by 0.1 rad, with alternating sign (+, -, +, -); the pusher stays put, so the contact
  point moves along the face.
* ``mismatch``: the nominal start, with the plant's own ``mu_p`` = 0.2 and ``c`` scaled by
  1.1 (the controller keeps the paper's 0.3 and 1.0) unless ``plant_mu_p`` / ``plant_c``
  say otherwise. The plant overrides apply in any scenario.

Plants (``plant``): ``builtin`` (model §8, the pusher starts touching the face) or ``mujoco``
(model §10, :mod:`pushpy.mujoco_plant`; the pusher starts ``pusher_start_gap`` = 2 cm behind
the face, so every run exercises the approach of model §12). On MuJoCo, ``plant_c`` scales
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

from pushpy.laps.batch import PAPER_BANDWIDTH, SWEEP_CASES, SWEEP_TRACKING_LIMIT, compare, compare_table, sweep, sweep_table
from pushpy.laps.config import (
    CONTROLLERS,
    DEFAULT_RATE,
    MISMATCH_C_SCALE,
    MISMATCH_MU_P,
    NOISE_THETA_PER_M,
    NOMINAL_OFFSET,
    PLANTS,
    PUSH_FRACTIONS,
    PUSH_LATERAL,
    PUSH_TURN,
    PUSHERS,
    SCENARIO_KEYS,
    SCENARIOS,
    SENSING_CASES,
    SLIDERS,
    START_GAP,
    LapsConfig,
    Resolved,
    config_from,
    load_scenario,
    pusher_model,
)
from pushpy.laps.metrics import RECOVERY_HOLD, RECOVERY_THRESHOLD, errors, metrics, metrics_table, recovery_times, wrap_angle
from pushpy.laps.outputs import run_title, write_outputs, write_report, write_text
from pushpy.laps.resolve import default_model, parse_pushes, perturbed_pushes, resolve
from pushpy.laps.runner import CHUNK, make_mujoco_plant, make_sim, run, simulate

__all__ = [
    "CHUNK", "CONTROLLERS", "DEFAULT_RATE", "MISMATCH_C_SCALE", "MISMATCH_MU_P", "NOISE_THETA_PER_M", "NOMINAL_OFFSET",
    "PAPER_BANDWIDTH", "PLANTS", "PUSHERS", "PUSH_FRACTIONS", "PUSH_LATERAL", "PUSH_TURN", "RECOVERY_HOLD",
    "RECOVERY_THRESHOLD", "SCENARIOS", "SCENARIO_KEYS", "SENSING_CASES",
    "SLIDERS", "START_GAP", "SWEEP_CASES", "SWEEP_TRACKING_LIMIT",
    "LapsConfig", "Resolved", "compare", "compare_table", "config_from", "default_model", "errors", "load_scenario",
    "make_mujoco_plant", "make_sim", "metrics", "metrics_table", "parse_pushes", "perturbed_pushes", "pusher_model",
    "recovery_times", "resolve", "run", "run_title", "simulate", "sweep", "sweep_table", "wrap_angle", "write_outputs",
    "write_report", "write_text",
]  # fmt: skip
