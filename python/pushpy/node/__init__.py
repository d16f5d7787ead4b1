"""The robot's side of the controller node (docs/node.md): wire format, client, a real-time plant.

* :mod:`~pushpy.node.wire`: ``Measurement``, ``Command`` and ``Goal`` as CDR payloads, key expressions,
  phase codes. Needs nothing beyond the standard library.
* :mod:`~pushpy.node.client`: :class:`Client`, a Zenoh peer that publishes measurements and
  reads commands, and sends goals (the ``node`` extra: ``pip install 'pushpy[node]'``).
* :mod:`~pushpy.node.robot_sim`: ``pushpy robot-sim``, a plant in real time behind a
  :class:`Client`, with the sensing model of model §13 and a command watchdog.

The node itself is the Rust binary ``pushpy-node`` (``pushpy serve``).
"""

from pushpy.node.client import DEFAULT_ENDPOINT, Client, zenoh_config
from pushpy.node.wire import (
    COMMAND_SIZE,
    DEFAULT_PREFIX,
    GOAL_PHASES,
    GOAL_SIZE,
    MEASUREMENT_SIZE,
    PHASE_NAMES,
    PHASES,
    PUSHER_VALID,
    SLIDER_VALID,
    Command,
    Goal,
    Measurement,
    WireError,
    command_key,
    goal_key,
    measurement_key,
    status_key,
)

__all__ = [
    "COMMAND_SIZE", "DEFAULT_ENDPOINT", "DEFAULT_PREFIX", "GOAL_PHASES", "GOAL_SIZE", "MEASUREMENT_SIZE", "PHASES",
    "PHASE_NAMES", "PUSHER_VALID", "SLIDER_VALID", "Client", "Command", "Goal", "Measurement", "WireError",
    "command_key", "goal_key", "measurement_key", "status_key", "zenoh_config",
]  # fmt: skip
