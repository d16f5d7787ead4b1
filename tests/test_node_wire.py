"""The node's wire format (docs/node.md): layouts, offsets, round trips, refusals."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pushpy import PushError
from pushpy.node import wire
from pushpy.node.wire import Command, Goal, Measurement, WireError

# The tables of docs/node.md, typed by field: (offset after the header, struct code, count).
MEASUREMENT_FIELDS = {"version": (0, "I", 1), "seq": (4, "I", 1), "stamp": (8, "d", 1), "slider": (16, "d", 3),
                      "pusher": (40, "d", 3), "flags": (64, "I", 1)}  # fmt: skip
COMMAND_FIELDS = {"version": (0, "I", 1), "seq": (4, "I", 1), "stamp": (8, "d", 1), "sent": (16, "d", 1),
                  "track_time": (24, "d", 1), "velocity": (32, "d", 3), "compute_time": (56, "d", 1),
                  "phase": (64, "I", 1), "limited": (68, "I", 1), "misses": (72, "I", 1),
                  "schedule": (76, "B", 8)}  # fmt: skip
GOAL_FIELDS = {"version": (0, "I", 1), "seq": (4, "I", 1), "goal": (8, "d", 3), "tolerance": (32, "d", 2),
               "action": (48, "I", 1)}  # fmt: skip


def measurement() -> Measurement:
    # A distinct value in every field, so a field read at another's offset cannot pass.
    return Measurement(seq=0xA1B2C3D4, stamp=1234.5678, slider=(0.11, -0.22, 0.33), pusher=(-0.44, 0.55, -0.66), flags=3)


def command() -> Command:
    return Command(seq=77, stamp=98.765, sent=98.766, track_time=12.25, velocity=(0.01, -0.02, 0.3), compute_time=2.5e-4,
                   phase=4, limited=5, misses=9, schedule=(0, 1, 2, 255, 2, 1, 0, 255))  # fmt: skip


def goal() -> Goal:
    return Goal(seq=0x0102A0B0, goal=(0.12, -0.07, 1.25), tolerance=(0.003, 0.04), action=wire.GOAL_SET)


def read_field(payload: bytes, offset: int, code: str, count: int) -> tuple:
    return struct.unpack_from(f"<{count}{code}", payload, 4 + offset)


@pytest.mark.parametrize(
    ("msg", "fields", "size"),
    [(measurement(), MEASUREMENT_FIELDS, 72), (command(), COMMAND_FIELDS, 88), (goal(), GOAL_FIELDS, 56)],
    ids=["measurement", "command", "goal"],
)
def test_each_field_sits_at_its_documented_offset(msg: Measurement | Command | Goal, fields: dict, size: int) -> None:
    b = msg.encode()
    assert len(b) == size
    assert b[:4] == bytes([0x00, 0x01, 0x00, 0x00])
    offsets = {Measurement: wire.MEASUREMENT_OFFSETS, Command: wire.COMMAND_OFFSETS, Goal: wire.GOAL_OFFSETS}[type(msg)]
    assert offsets == {name: off for name, (off, _, _) in fields.items()}
    for name, (off, code, count) in fields.items():
        want = getattr(msg, name)
        got = read_field(b, off, code, count)
        assert got == (want if count > 1 else (want,)), name
        # natural alignment, counted from the end of the header (CDR)
        assert off % struct.calcsize(code) == 0, name
    # the last field ends the payload: no trailing bytes
    last = max(fields.values())
    assert 4 + last[0] + struct.calcsize(f"<{last[2]}{last[1]}") == size


def test_round_trips() -> None:
    m, c = measurement(), command()
    assert Measurement.decode(m.encode()) == m
    assert Command.decode(c.encode()) == c
    assert Command.decode(bytearray(c.encode())) == c
    assert Measurement.decode(memoryview(m.encode())) == m
    assert Goal.decode(goal().encode()) == goal()
    clear = Goal(seq=3, action=wire.GOAL_CLEAR)
    assert Goal.decode(clear.encode()) == clear
    assert c.phase_name == "stale" and c.schedule_text == "012*210*" and c.answered


def test_nan_stamp_means_no_measurement_yet() -> None:
    c = Command(seq=0, stamp=math.nan, sent=1.0, track_time=0.0, velocity=(0.0, 0.0, 0.0), phase=wire.PHASES["waiting"])
    back = Command.decode(c.encode())
    assert math.isnan(back.stamp) and not back.answered and back.phase_name == "waiting"


def test_phase_codes_and_keys() -> None:
    assert wire.PHASES == {"contact": 0, "approach": 1, "bad_measurement": 2, "stop": 3, "stale": 4, "stopped": 5,
                           "waiting": 6, "transit": 7, "push": 8, "done": 9}  # fmt: skip
    assert {wire.PHASE_NAMES[c] for c in (7, 8, 9)} == wire.GOAL_PHASES
    assert wire.PHASE_NAMES[4] == "stale"
    assert Command(seq=0, stamp=0, sent=0, track_time=0, velocity=(0, 0, 0), phase=42).phase_name == "unknown(42)"
    assert (wire.measurement_key(), wire.command_key(), wire.status_key()) == (
        "pushpy/measurement", "pushpy/command", "pushpy/status",
    )  # fmt: skip
    assert wire.command_key("lab/arm1") == "lab/arm1/command"
    assert wire.goal_key() == "pushpy/goal" and wire.goal_key("lab/arm1") == "lab/arm1/goal"
    for bad in ("", "/x", "x/", "a/*", "a/**"):
        with pytest.raises(ValueError, match="prefix"):
            wire.measurement_key(bad)


@pytest.mark.parametrize("cls", [Measurement, Command, Goal])
def test_refuses_another_size_header_or_version(cls: type[Measurement] | type[Command] | type[Goal]) -> None:
    good = {Measurement: measurement, Command: command, Goal: goal}[cls]().encode()
    bad = {
        "empty": b"",
        "header only": good[:4],
        "truncated by one": good[:-1],
        "one byte more": good + b"\x00",
        "the other message": (command() if cls is Measurement else measurement()).encode(),
        "big-endian header": b"\x00\x00\x00\x00" + good[4:],
        "PL_CDR header": b"\x00\x03\x00\x00" + good[4:],
        "options set": b"\x00\x01\x00\x01" + good[4:],
        "version 2": good[:4] + struct.pack("<I", 2) + good[8:],
        "version 0": good[:4] + struct.pack("<I", 0) + good[8:],
    }
    for what, payload in bad.items():
        with pytest.raises(WireError) as e:
            cls.decode(payload)
        assert isinstance(e.value, ValueError) and isinstance(e.value, PushError), what
    with pytest.raises(WireError, match="version 2"):
        cls.decode(bad["version 2"])
    with pytest.raises(WireError, match="71 bytes|87 bytes|55 bytes"):
        cls.decode(bad["truncated by one"])


def test_encode_refuses_what_the_layout_cannot_hold() -> None:
    with pytest.raises(ValueError):
        Measurement(seq=2**32, stamp=0.0, slider=(0, 0, 0), pusher=(0, 0, 0)).encode()
    with pytest.raises(ValueError, match="3 entries"):
        Measurement(seq=0, stamp=0.0, slider=(0, 0), pusher=(0, 0, 0)).encode()  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="8 entries"):
        Command(seq=0, stamp=0, sent=0, track_time=0, velocity=(0, 0, 0), schedule=(0,) * 7).encode()
    with pytest.raises(ValueError):
        Command(seq=0, stamp=0, sent=0, track_time=0, velocity=(0, 0, 0), schedule=(256,) * 8).encode()


@given(st.binary(max_size=120))
def test_any_bytes_decode_or_raise_wire_error(data: bytes) -> None:
    for cls in (Measurement, Command, Goal):
        try:
            msg = cls.decode(data)
        except WireError:
            continue
        assert msg.encode() == data


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
u32 = st.integers(0, 2**32 - 1)


@given(u32, finite, st.tuples(finite, finite, finite), st.tuples(finite, finite, finite), u32)
def test_measurement_round_trip_property(seq: int, stamp: float, slider: tuple, pusher: tuple, flags: int) -> None:
    m = Measurement(seq=seq, stamp=stamp, slider=slider, pusher=pusher, flags=flags)
    assert Measurement.decode(m.encode()) == m


@given(u32, st.tuples(finite, finite, finite), u32, u32, u32, st.tuples(*[st.integers(0, 255)] * 8))
def test_command_round_trip_property(seq: int, v: tuple, phase: int, limited: int, misses: int, sched: tuple) -> None:
    c = Command(seq=seq, stamp=1.0, sent=2.0, track_time=3.0, velocity=v, compute_time=4.0, phase=phase,
                limited=limited, misses=misses, schedule=sched)  # fmt: skip
    assert Command.decode(c.encode()) == c
