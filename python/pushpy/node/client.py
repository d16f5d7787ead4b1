"""The robot's side of the node (docs/node.md): publish measurements, read commands.

A few lines of a robot driver::

    from pushpy.node import Client

    with Client("tcp/127.0.0.1:7447") as node:
        while running:
            node.publish_measurement(time.monotonic(), slider_pose, pusher_pose)
            cmd = node.wait_command(0.02)
            arm.set_velocity(cmd.velocity if cmd is not None else (0.0, 0.0, 0.0))

The session is a Zenoh peer that connects to the node's endpoint and listens on nothing
(:func:`zenoh_config`). Opening never waits for the node: the connection is made in the
background, and made again whenever the node restarts, so a driver can start first and
survive the node's restarts without any code of its own. Stopping the arm when commands stop
is the driver's job: :meth:`Client.newest` gives the receive time to run a watchdog on.
"""

from __future__ import annotations

import atexit
import json
import math
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any

from pushpy._extras import require
from pushpy._native import SettingsError
from pushpy.node.wire import (
    DEFAULT_PREFIX,
    GOAL_CLEAR,
    GOAL_SET,
    PUSHER_VALID,
    SLIDER_VALID,
    Command,
    Goal,
    Measurement,
    WireError,
    command_key,
    goal_key,
    measurement_key,
    pose3,
    status_key,
)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

#: Reconnection attempts start this often and back off to at most ``RETRY_MAX_MS`` [ms]
#: (Zenoh's defaults are 1000 and 4000: up to 4 s without commands after a node restart).
RETRY_INIT_MS = 100
RETRY_MAX_MS = 500


def zenoh_config(endpoint: str = DEFAULT_ENDPOINT) -> dict[str, str]:
    """The Zenoh settings of a client, as ``key: JSON5 value`` for ``Config.insert_json5``.

    * ``connect/timeout_ms = -1`` with ``connect/exit_on_failure = false``: ``zenoh.open``
      returns at once when the node is not up and keeps connecting in the background (the
      peer-mode defaults of zenoh 1.10, stated here so they cannot change under us);
    * ``connect/retry``: after a lost connection the runtime dials the endpoint again, from
      every ``RETRY_INIT_MS`` backing off to every ``RETRY_MAX_MS``;
    * ``scouting/delay = 0``: no half-second wait in ``open`` for scouting replies (there is
      no scouting: multicast is off and the endpoint is given);
    * ``listen/endpoints = []``: a peer otherwise listens on ``tcp/[::]:0``, every interface.
    """
    return {
        "mode": '"peer"',
        "connect/endpoints": json.dumps([endpoint]),
        "connect/timeout_ms": "-1",
        "connect/exit_on_failure": "false",
        "connect/retry": json.dumps(
            {"period_init_ms": RETRY_INIT_MS, "period_max_ms": RETRY_MAX_MS, "period_increase_factor": 2}
        ),
        "listen/endpoints": "[]",
        "scouting/multicast/enabled": "false",
        "scouting/delay": "0",
    }


def _zenoh() -> Any:
    return require("zenoh", "node", "pushpy.node.Client")


#: Messages queued between Zenoh and the client's threads: a ring, so a starved thread loses
#: the oldest and never blocks Zenoh's.
QUEUE = 64

#: Sessions still open at interpreter exit are closed there.
_OPEN: weakref.WeakSet[Client] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    for c in list(_OPEN):
        c.close()


class Client:
    """A connection to a ``pushpy-node`` at ``endpoint``, under the key ``prefix``.

    Args:
        endpoint: the node's Zenoh endpoint (its ``--listen``), e.g. ``"tcp/127.0.0.1:7447"``.
        prefix: the key prefix (the node's ``--prefix``).
        on_command: called as ``on_command(command, received)`` on Zenoh's thread for each
            command (``received``: ``time.monotonic()`` at receipt); keep it short.

    Raises:
        MissingExtraError: the ``zenoh`` module is missing (``pip install 'pushpy[node]'``).
        SettingsError: an invalid endpoint or prefix.
    """

    def __init__(
        self, endpoint: str = DEFAULT_ENDPOINT, prefix: str = DEFAULT_PREFIX, *,
        on_command: Callable[[Command, float], None] | None = None,
    ) -> None:  # fmt: skip
        zenoh = _zenoh()
        try:
            keys = (measurement_key(prefix), command_key(prefix), status_key(prefix), goal_key(prefix))
        except ValueError as e:
            raise SettingsError(str(e)) from None
        self.endpoint, self.prefix = endpoint, prefix
        self._lock = threading.Condition()
        self._on_command = on_command
        self._command: tuple[Command, float] | None = None
        self._status: dict[str, Any] | None = None
        self._seq = 0
        self._goal_seq = 0
        self._counts = {"measurements_sent": 0, "commands_received": 0, "commands_ignored": 0,
                        "statuses_received": 0, "statuses_ignored": 0, "goals_sent": 0}  # fmt: skip
        config = zenoh.Config()
        try:
            for key, value in zenoh_config(endpoint).items():
                config.insert_json5(key, value)
            self._session = zenoh.open(config)
        except zenoh.ZError as e:
            raise SettingsError(f"cannot open a Zenoh session to {endpoint!r}: {e}") from None
        self._closed = False
        try:
            self._pub = self._session.declare_publisher(
                keys[0], express=True, congestion_control=zenoh.CongestionControl.DROP
            )
            # A goal is rare and must arrive: reliable, blocking under congestion.
            self._goal_pub = self._session.declare_publisher(keys[3], congestion_control=zenoh.CongestionControl.BLOCK)
            # Channels read by daemon threads of our own, not Python callbacks: zenoh runs
            # those on non-daemon threads, and a session left open then keeps the
            # interpreter from exiting.
            self._subs = [
                self._session.declare_subscriber(keys[1], zenoh.handlers.RingChannel(QUEUE)),
                self._session.declare_subscriber(keys[2], zenoh.handlers.RingChannel(QUEUE)),
            ]
        except BaseException:
            self._session.close()
            raise
        self._threads = [
            threading.Thread(target=self._drain, args=(sub, fn), name=f"pushpy-node-{name}", daemon=True)
            for sub, fn, name in zip(
                self._subs, (self._command_arrived, self._status_arrived), ("commands", "status"), strict=False
            )
        ]
        for t in self._threads:
            t.start()
        _OPEN.add(self)

    @staticmethod
    def _drain(sub: Any, fn: Callable[[Any], None]) -> None:
        try:
            for sample in sub:  # ends when the subscriber is undeclared
                fn(sample)
        except Exception:  # noqa: BLE001 - a closed session's channel: the thread's end
            return

    # ---- the client's threads ----

    def _command_arrived(self, sample: Any) -> None:
        received = time.monotonic()
        try:
            cmd = Command.decode(sample.payload.to_bytes())
        except WireError:
            with self._lock:
                self._counts["commands_ignored"] += 1
            return
        with self._lock:
            self._command = (cmd, received)
            self._counts["commands_received"] += 1
            self._lock.notify_all()
        if self._on_command is not None:
            self._on_command(cmd, received)

    def _status_arrived(self, sample: Any) -> None:
        try:
            status = json.loads(sample.payload.to_bytes())
        except (ValueError, UnicodeDecodeError):
            status = None
        with self._lock:
            if isinstance(status, dict):
                self._status = status
                self._counts["statuses_received"] += 1
            else:
                self._counts["statuses_ignored"] += 1

    # ---- the robot's thread ----

    def publish_measurement(
        self, stamp: float, slider_pose: Sequence[float], pusher_pose: Sequence[float],
        flags: int = SLIDER_VALID | PUSHER_VALID,
    ) -> Measurement:  # fmt: skip
        """Publishes one frame: poses ``(x, y, theta)`` sampled at ``stamp`` (``time.monotonic()``
        on this host, or the node's ``--clock``); returns the message with its sequence number."""
        if not math.isfinite(stamp):
            raise ValueError(f"stamp must be finite, got {stamp!r}")
        with self._lock:
            self._check_open()
            m = Measurement(seq=self._seq, stamp=float(stamp), slider=pose3("slider_pose", slider_pose),
                            pusher=pose3("pusher_pose", pusher_pose),
                            flags=int(flags))  # fmt: skip
            payload = m.encode()
            self._seq = (self._seq + 1) % 2**32
            self._counts["measurements_sent"] += 1
        self._pub.put(payload)
        return m

    def send_goal(
        self, goal: Sequence[float] | None, tolerance: Sequence[float] = (0.0, 0.0), *, seq: int | None = None,
    ) -> Goal:  # fmt: skip
        """Asks the node to bring the slider to ``goal`` ``(x, y, theta)`` [m, m, rad] (world)
        within ``tolerance`` ``(position [m], angle [rad])`` (0: the node's configured ones);
        ``goal=None`` sends it back to the track. Returns the message; the node's answer is
        :meth:`goal_reply` for its ``seq``. A message sent before the node is connected is
        lost: send it again (``seq=`` the same) until answered, as :meth:`request_goal` does."""
        with self._lock:
            self._check_open()
            if seq is None:
                self._goal_seq = (self._goal_seq + 1) % 2**32
                seq = self._goal_seq
            if goal is None:
                msg = Goal(seq=int(seq), action=GOAL_CLEAR)
            else:
                msg = Goal(seq=int(seq), goal=pose3("goal", goal), tolerance=tuple(tolerance),  # type: ignore[arg-type]
                           action=GOAL_SET)  # fmt: skip
            payload = msg.encode()
            self._counts["goals_sent"] += 1
        self._goal_pub.put(payload)
        return msg

    def goal_reply(self, seq: int) -> dict[str, Any] | None:
        """The node's answer to goal ``seq`` from its newest status (``{"seq", "accepted",
        "action", "reason"}``), ``None`` before it answered (docs/node.md)."""
        st = self.status() or {}
        last = (st.get("goal") or {}).get("last")
        return last if isinstance(last, dict) and last.get("seq") == seq else None

    def request_goal(
        self, goal: Sequence[float] | None, tolerance: Sequence[float] = (0.0, 0.0), *, timeout: float = 5.0,
        resend: float = 0.25,
    ) -> dict[str, Any] | None:  # fmt: skip
        """:meth:`send_goal`, sent again every ``resend`` seconds until the node's status
        answers it or ``timeout`` passes; returns the answer (``None``: none came)."""
        msg = self.send_goal(goal, tolerance)
        deadline = time.monotonic() + timeout
        next_send = time.monotonic() + resend
        while time.monotonic() < deadline:
            reply = self.goal_reply(msg.seq)
            if reply is not None:
                return reply
            if time.monotonic() >= next_send:
                self.send_goal(goal, tolerance, seq=msg.seq)
                next_send = time.monotonic() + resend
            time.sleep(0.01)
        return None

    def newest(self) -> tuple[Command, float] | None:
        """The newest command and its receive time (``time.monotonic()``), ``None`` before one."""
        with self._lock:
            return self._command

    def latest_command(self) -> Command | None:
        """The newest command, ``None`` before one (its receive time: :meth:`newest`)."""
        got = self.newest()
        return got[0] if got is not None else None

    def wait_command(self, timeout: float) -> Command | None:
        """Waits up to ``timeout`` seconds for a command newer than the newest at the call;
        ``None`` if none arrived."""
        deadline = time.monotonic() + max(0.0, timeout)
        with self._lock:
            self._check_open()
            before = self._counts["commands_received"]
            while self._counts["commands_received"] == before:
                left = deadline - time.monotonic()
                if left <= 0 or self._closed:
                    return None
                self._lock.wait(left)
            return self._command[0] if self._command is not None else None

    def status(self) -> dict[str, Any] | None:
        """The node's newest status message (a JSON object, docs/node.md), ``None`` before one."""
        with self._lock:
            return None if self._status is None else dict(self._status)

    @property
    def counts(self) -> dict[str, int]:
        """Messages sent, received and ignored (another size, header or version; invalid JSON)."""
        with self._lock:
            return dict(self._counts)

    @property
    def connected(self) -> bool:
        """Whether a Zenoh peer (the node) is connected now."""
        return not self._closed and len(self._session.info.peers_zid()) > 0

    def close(self) -> None:
        """Closes the session (idempotent); pending :meth:`wait_command` calls return ``None``."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify_all()
        _OPEN.discard(self)
        for s in self._subs:
            s.undeclare()
        self._pub.undeclare()
        self._goal_pub.undeclare()
        self._session.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError("the client is closed")

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else ("connected" if self.connected else "connecting")
        return f"Client({self.endpoint!r}, prefix={self.prefix!r}, {state})"
