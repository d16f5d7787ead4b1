"""The node's messages on the wire (docs/node.md): ``Measurement``, ``Command`` and ``Goal``, CDR-encoded.

Little-endian CDR (ROS 2's wire format): the encapsulation header ``00 01 00 00``, then the
fields in order at their natural alignment counted from the end of the header. The layouts
happen to need no padding, so a little-endian :mod:`struct` format (which never pads) with
the fields in order is the encoding exactly; :data:`MEASUREMENT_OFFSETS`,
:data:`COMMAND_OFFSETS` and :data:`GOAL_OFFSETS` state where each field starts and the tests
check them.

Decoding refuses another size, another header or another ``version`` with :class:`WireError`;
the node ignores and counts such a message, and so does :class:`pushpy.node.Client`.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Sequence

from pushpy._native import PushError

#: The CDR encapsulation header: representation CDR_LE (``00 01``), options ``00 00``.
HEADER = b"\x00\x01\x00\x00"
#: The message version every layout carries first.
VERSION = 1

DEFAULT_PREFIX = "pushpy"

_MEASUREMENT = struct.Struct("<II d 3d 3d I")
_COMMAND = struct.Struct("<II d d d 3d d III 8B")
_GOAL = struct.Struct("<II 3d 2d I")

#: Byte offset of each field after the header (docs/node.md).
MEASUREMENT_OFFSETS = {"version": 0, "seq": 4, "stamp": 8, "slider": 16, "pusher": 40, "flags": 64}
COMMAND_OFFSETS = {"version": 0, "seq": 4, "stamp": 8, "sent": 16, "track_time": 24, "velocity": 32,
                   "compute_time": 56, "phase": 64, "limited": 68, "misses": 72, "schedule": 76}  # fmt: skip
GOAL_OFFSETS = {"version": 0, "seq": 4, "goal": 8, "tolerance": 32, "action": 48}
#: Message sizes with the header [bytes].
MEASUREMENT_SIZE = len(HEADER) + _MEASUREMENT.size  # 72
COMMAND_SIZE = len(HEADER) + _COMMAND.size  # 88
GOAL_SIZE = len(HEADER) + _GOAL.size  # 56

#: ``Goal.action``: back to the track; bring the slider to the goal pose.
GOAL_CLEAR = 0
GOAL_SET = 1

#: ``Measurement.flags`` bits.
SLIDER_VALID = 1
PUSHER_VALID = 2

#: ``Command.phase`` codes by name; :data:`PHASE_NAMES` the other way.
PHASES = {"contact": 0, "approach": 1, "bad_measurement": 2, "stop": 3, "stale": 4, "stopped": 5, "waiting": 6,
          "transit": 7, "push": 8, "done": 9}  # fmt: skip
#: The phases of a goal task (the robot layer's; the others are the track's and the node's).
GOAL_PHASES = frozenset({"transit", "push", "done"})
PHASE_NAMES = {code: name for name, code in PHASES.items()}

#: ``Command.limited`` bits.
LIMIT_SPEED = 1
LIMIT_ACCEL = 2
LIMIT_TURN = 4

#: ``Command.schedule`` codes: 0 stick, 1 slide left, 2 slide right, 255 relaxed or none.
SCHEDULE_NONE = 255


class WireError(PushError, ValueError):
    """A payload that is not a message of this layout: another size, header or version."""


def measurement_key(prefix: str = DEFAULT_PREFIX) -> str:
    """The key of measurements (robot -> node): ``{prefix}/measurement``."""
    return f"{_check_prefix(prefix)}/measurement"


def command_key(prefix: str = DEFAULT_PREFIX) -> str:
    """The key of commands (node -> robot): ``{prefix}/command``."""
    return f"{_check_prefix(prefix)}/command"


def status_key(prefix: str = DEFAULT_PREFIX) -> str:
    """The key of the node's JSON status (2 Hz): ``{prefix}/status``."""
    return f"{_check_prefix(prefix)}/status"


def goal_key(prefix: str = DEFAULT_PREFIX) -> str:
    """The key of goals (anyone -> node): ``{prefix}/goal``."""
    return f"{_check_prefix(prefix)}/goal"


def _check_prefix(prefix: str) -> str:
    if not isinstance(prefix, str) or not prefix or prefix.startswith("/") or prefix.endswith("/"):
        raise ValueError(f"key prefix must be a non-empty key expression without a leading or trailing '/', got {prefix!r}")
    if any(c in prefix for c in "*$?#"):
        raise ValueError(f"key prefix must not hold wildcards or '$?#', got {prefix!r}")
    return prefix


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One camera frame (robot -> node): poses ``(x, y, theta)`` [m, m, rad] in the world.

    ``stamp`` is the sample time [s] on the sender's clock; ``flags`` bit 0 says the slider
    pose is valid, bit 1 the pusher pose (a point pusher's angle is ignored)."""

    seq: int
    stamp: float
    slider: tuple[float, float, float]
    pusher: tuple[float, float, float]
    flags: int = SLIDER_VALID | PUSHER_VALID
    version: int = VERSION

    def encode(self) -> bytes:
        """The 72-byte CDR payload."""
        return _pack("Measurement", _MEASUREMENT, self.version, self.seq, self.stamp, *pose3("slider", self.slider),
                     *pose3("pusher", self.pusher), self.flags)  # fmt: skip

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Measurement:
        """Parses a payload; raises :class:`WireError` for another size, header or version."""
        v = _unpack("Measurement", _MEASUREMENT, data)
        return cls(version=v[0], seq=v[1], stamp=v[2], slider=v[3:6], pusher=v[6:9], flags=v[9])


@dataclasses.dataclass(frozen=True)
class Command:
    """One control period's answer (node -> robot).

    ``stamp`` is the stamp of the measurement it answers (NaN: none yet), ``sent`` the node's
    clock when published [s], ``track_time`` the time on the nominal trajectory [s],
    ``velocity`` the pusher velocity ``(vx, vy, omega)`` [m/s, m/s, rad/s] (world),
    ``compute_time`` the step's [s], ``phase`` a code of :data:`PHASES`, ``limited`` the
    active limits' bits, ``misses`` the node's deadline misses so far, ``schedule`` the mode
    per MPC segment (0 stick, 1 left, 2 right, 255 relaxed or none)."""

    seq: int
    stamp: float
    sent: float
    track_time: float
    velocity: tuple[float, float, float]
    compute_time: float = 0.0
    phase: int = PHASES["contact"]
    limited: int = 0
    misses: int = 0
    schedule: tuple[int, ...] = (SCHEDULE_NONE,) * 8
    version: int = VERSION

    @property
    def phase_name(self) -> str:
        """The phase's name (``"contact"``, ``"approach"``, ...; ``"unknown(N)"`` for a code
        this version does not know)."""
        return PHASE_NAMES.get(self.phase, f"unknown({self.phase})")

    @property
    def schedule_text(self) -> str:
        """The schedule as the controller writes it: ``'0'`` stick, ``'1'`` left, ``'2'`` right,
        ``'*'`` relaxed or none."""
        return "".join(str(m) if m in (0, 1, 2) else "*" for m in self.schedule)

    @property
    def answered(self) -> bool:
        """Whether the command answers a measurement (its ``stamp`` is not NaN)."""
        return not math.isnan(self.stamp)

    def encode(self) -> bytes:
        """The 88-byte CDR payload."""
        if len(self.schedule) != 8:
            raise ValueError(f"schedule must have 8 entries, got {len(self.schedule)}")
        return _pack(
            "Command", _COMMAND, self.version, self.seq, self.stamp, self.sent, self.track_time,
            *pose3("velocity", self.velocity), self.compute_time, self.phase, self.limited, self.misses, *self.schedule,
        )  # fmt: skip

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Command:
        """Parses a payload; raises :class:`WireError` for another size, header or version."""
        v = _unpack("Command", _COMMAND, data)
        return cls(version=v[0], seq=v[1], stamp=v[2], sent=v[3], track_time=v[4], velocity=v[5:8], compute_time=v[8],
                   phase=v[9], limited=v[10], misses=v[11], schedule=v[12:20])  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Goal:
    """A goal for the slider (anyone -> node), or back to the track.

    ``goal`` is the slider's goal pose ``(x, y, theta)`` [m, m, rad] (world), ``tolerance``
    ``(position [m], angle [rad])`` (0: the node's configured one), ``action``
    :data:`GOAL_SET` or :data:`GOAL_CLEAR` (the pose is then not read). The node answers in
    its status (``goal.last``: ``seq``, ``accepted``, ``reason``)."""

    seq: int
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tolerance: tuple[float, float] = (0.0, 0.0)
    action: int = GOAL_SET
    version: int = VERSION

    def encode(self) -> bytes:
        """The 56-byte CDR payload."""
        tol = tuple(float(x) for x in self.tolerance)
        if len(tol) != 2:
            raise ValueError(f"tolerance must have 2 entries, got {len(tol)}")
        return _pack("Goal", _GOAL, self.version, self.seq, *pose3("goal", self.goal), *tol, self.action)

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Goal:
        """Parses a payload; raises :class:`WireError` for another size, header or version."""
        v = _unpack("Goal", _GOAL, data)
        return cls(version=v[0], seq=v[1], goal=v[2:5], tolerance=v[5:7], action=v[7])


def pose3(name: str, v: Sequence[float]) -> tuple[float, float, float]:
    """``v`` as a tuple of 3 floats, or ValueError naming ``name``."""
    t = tuple(float(x) for x in v)
    if len(t) != 3:
        raise ValueError(f"{name} must have 3 entries, got {len(t)}")
    return t  # type: ignore[return-value]


def _pack(what: str, layout: struct.Struct, *values: object) -> bytes:
    try:
        return HEADER + layout.pack(*values)
    except struct.error as e:  # an integer out of its field's range, a non-number
        raise ValueError(f"{what}: cannot encode {values!r}: {e}") from None


def _unpack(what: str, layout: struct.Struct, data: bytes | bytearray | memoryview) -> tuple:
    b = bytes(data)
    size = len(HEADER) + layout.size
    if len(b) != size:
        raise WireError(f"{what}: {len(b)} bytes, expected {size}")
    if b[:4] != HEADER:
        raise WireError(f"{what}: encapsulation header {b[:4].hex(' ')}, expected {HEADER.hex(' ')} (CDR little-endian)")
    v = layout.unpack_from(b, 4)
    if v[0] != VERSION:
        raise WireError(f"{what}: version {v[0]}, this side speaks version {VERSION}")
    return v
