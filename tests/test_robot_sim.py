"""``pushpy robot-sim`` and :class:`pushpy.node.Client` against a fake node.

The fake node (:class:`FakeNode`) is what ``pushpy-node`` is on the wire and no more: a Zenoh
peer that listens, answers each measurement with a command carrying its stamp, and goes
silent when told. It runs in the test process, or as a subprocess of this file
(``python tests/test_robot_sim.py PORT PREFIX``) where the test must kill it.

Every wait is bounded and every process is killed in a ``finally``. Run alone with ``-s`` to
see the measured numbers (watchdog reaction, round trip, reconnection).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from pushpy.node import Client, Command, Measurement, WireError, command_key, measurement_key, status_key

ROOT = Path(__file__).resolve().parents[1]
#: Pusher velocity the fake node commands [m/s]: into the face, along the slider's start heading.
PUSH = (0.02 * math.cos(0.1), 0.02 * math.sin(0.1), 0.0)
#: The fake node's control period [s] (the node's 250 Hz).
PERIOD = 0.004

pytestmark = pytest.mark.realtime


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> float:
    """Polls ``cond`` until true (returns the time it took) or fails after ``timeout``."""
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)
    return time.monotonic() - t0


class FakeNode:
    """A Zenoh peer listening on ``port`` that answers measurements (see the module docs).

    As the node, it publishes a command every control period (:data:`PERIOD`) carrying the
    newest measurement's stamp; unlike it, it also answers each measurement at once, so the
    round trip has no wait for the next period in it. ``received`` holds
    ``(time.monotonic() at receipt, Measurement)``, ``sent`` ``(time, Command)``; it stops
    publishing ``answer_for`` seconds after the first measurement (``None``: never). Without
    ``tick`` it only answers."""

    def __init__(self, port: int, prefix: str, *, answer_for: float | None = None, tick: bool = True) -> None:
        c = zenoh.Config()
        c.insert_json5("mode", '"peer"')
        c.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("scouting/delay", "0")
        self.session = zenoh.open(c)
        self.prefix = prefix
        self.pub = self.session.declare_publisher(command_key(prefix), express=True)
        self.raw = self.session.declare_publisher(command_key(prefix))  # for malformed payloads
        self.status_pub = self.session.declare_publisher(status_key(prefix))
        self.sub = self.session.declare_subscriber(measurement_key(prefix), zenoh.handlers.FifoChannel(1024))
        self.answer_for = answer_for
        self.received: list[tuple[float, Measurement]] = []
        self.sent: list[tuple[float, Command]] = []
        self.first: float | None = None
        self.answered = 0  # measurements answered at once
        self._newest = math.nan
        self._seq = 0
        self._lock = threading.Lock()
        self._closing = threading.Event()
        # Threads of our own, on a channel: zenoh's Python callbacks run on non-daemon threads.
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._serve, self._tick)[: 1 + tick]]
        for t in self._threads:
            t.start()

    @property
    def answering(self) -> bool:
        return self.answer_for is None or self.first is None or time.monotonic() - self.first < self.answer_for

    def _command(self, stamp: float) -> None:
        with self._lock:
            if not self.answering or self._closing.is_set():
                return
            self._seq += 1
            now = time.monotonic()
            track_time = 0.0 if self.first is None else now - self.first
            cmd = Command(seq=self._seq, stamp=stamp, sent=now, track_time=track_time, velocity=PUSH, phase=0)
            self.pub.put(cmd.encode())
            self.sent.append((now, cmd))

    def _serve(self) -> None:
        try:
            for sample in self.sub:
                t = time.monotonic()
                m = Measurement.decode(sample.payload.to_bytes())
                self.received.append((t, m))
                if self.first is None:
                    self.first = t
                self._newest = m.stamp
                if self.answering:
                    self.answered += 1
                    self._command(m.stamp)
        except Exception:  # noqa: BLE001 - the session closed under the channel
            return

    def _tick(self) -> None:
        next_t = time.monotonic()
        while not self._closing.is_set():
            next_t += PERIOD
            time.sleep(max(0.0, next_t - time.monotonic()))
            if self.first is not None:
                self._command(self._newest)

    def close(self) -> None:
        self._closing.set()
        with self._lock:
            self.sub.undeclare()
            self.session.close()
        for t in self._threads:
            t.join(timeout=5)


@contextmanager
def fake_node(port: int, prefix: str, **kw: Any) -> Iterator[FakeNode]:
    node = FakeNode(port, prefix, **kw)
    try:
        yield node
    finally:
        node.close()


@contextmanager
def process(args: list[str], **kw: Any) -> Iterator[subprocess.Popen]:
    """A subprocess that is always gone at the end: SIGKILL if it has not exited."""
    p = subprocess.Popen(args, cwd=ROOT, **kw)
    try:
        yield p
    finally:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)


def robot_sim(port: int, prefix: str, out: Path, *flags: str) -> list[str]:
    return [sys.executable, "-m", "pushpy.cli", "robot-sim", "--endpoint", f"tcp/127.0.0.1:{port}", "--prefix", prefix,
            "--out", str(out), *flags]  # fmt: skip


def test_robot_sim_camera_watchdog_and_sigterm(tmp_path: Path) -> None:
    """Frames at the camera's rate with its noise, loss and latency; the plant's watchdog stops
    the pusher within the timeout plus a plant step once the node goes silent; SIGTERM ends
    the run with its outputs written."""
    port, prefix = free_port(), f"t{uuid.uuid4().hex[:8]}"
    rate, noise, noise_theta, pusher_noise, latency, drop = 100.0, 0.002, 0.02, 0.001, 0.03, 0.1
    timeout, step = 0.02, 0.001
    flags = ["--duration", "0", "--camera-rate", str(rate), "--slider-noise", str(noise), "--slider-noise-theta",
             str(noise_theta), "--pusher-noise", str(pusher_noise), "--frame-latency", str(latency), "--drop-rate",
             str(drop), "--command-timeout", str(timeout), "--plant-step", str(step), "--seed", "3"]  # fmt: skip
    with (
        fake_node(port, prefix, answer_for=1.0) as node,
        process(robot_sim(port, prefix, tmp_path, *flags), stdout=subprocess.PIPE, text=True) as p,
    ):
        wait_for(lambda: node.first is not None, 30, "the first measurement")
        wait_for(lambda: not node.answering, 5, "the fake node to go silent")
        time.sleep(2.5)  # the plant at rest, frames of pure noise
        assert p.poll() is None, "robot-sim ended by itself (--duration 0 runs until a signal)"
        p.send_signal(signal.SIGTERM)
        stdout, _ = p.communicate(timeout=20)
    assert p.returncode == 0
    assert "robot-sim:" in stdout and "watchdog trips 1" in stdout
    rep = json.loads((tmp_path / "robot_sim.json").read_text())
    trace = dict(np.load(tmp_path / "trace.npz"))
    assert not list(tmp_path.glob("*.tmp"))

    # -- camera: rate, loss, latency, noise (model §13)
    t_recv = np.array([t for t, _ in node.received])
    stamps = np.array([m.stamp for _, m in node.received])
    seqs = [m.seq for _, m in node.received]
    assert seqs == list(range(len(seqs))), "the client counts seq from 0, +1 per message, in order"
    frames = rep["frames"]
    assert frames["published"] == len(node.received) == frames["sampled"] - frames["dropped"] - frames["unpublished"]
    # A loaded machine may fall past an instant or two (2 of 352 seen on a slow 2-core machine).
    assert frames["skipped"] <= max(2, 0.01 * frames["sampled"]), frames
    assert frames["unpublished"] <= round(latency * rate) + 1, frames
    gaps = np.diff(stamps)
    assert abs(np.median(gaps) - 1 / rate) < 1e-3, "frames every 1 / camera rate"
    assert abs(np.mean(np.round(gaps * rate)) - 1 / (1 - drop)) < 0.1, "lost frames leave gaps of whole periods"
    assert 0.05 < frames["dropped"] / frames["sampled"] < 0.16, frames
    delay = t_recv - stamps
    print(f"\nframe delay (sample to node) p50 {1e3 * np.median(delay):.2f} ms, max {1e3 * delay.max():.2f} ms")
    assert delay.min() >= latency and np.median(delay) < latency + 3e-3
    trip_at = rep["watchdog"]["trip_at_s"][0]
    rest = np.array([m.stamp for _, m in node.received]) > stamps[0] + trip_at + 0.2
    slider = np.array([m.slider for _, m in node.received])[rest]
    pusher = np.array([m.pusher for _, m in node.received])[rest]
    assert len(slider) > 150
    std = slider.std(axis=0)
    print(f"noise at rest over {len(slider)} frames: slider {1e3 * std[0]:.3f}, {1e3 * std[1]:.3f} mm, "
          f"{std[2]:.4f} rad; pusher {1e3 * pusher[:, 0].std():.3f} mm")  # fmt: skip
    np.testing.assert_allclose(std, [noise, noise, noise_theta], rtol=0.25)
    np.testing.assert_allclose(pusher[:, :2].std(axis=0), [pusher_noise] * 2, rtol=0.25)

    # -- watchdog: one trip, within the timeout plus a plant step (and scheduling slack)
    wd = rep["watchdog"]
    assert wd["trips"] == 1 and wd["timeout_s"] == timeout
    reaction = wd["reaction_s"][0]
    print(f"watchdog reaction {1e3 * reaction:.2f} ms after the last command's receipt (timeout "
          f"{1e3 * timeout:.0f} ms, plant step {1e3 * step:.0f} ms); loop lateness p50/p99 "
          f"{1e3 * rep['loop_lateness_s']['p50']:.3f}/{1e3 * rep['loop_lateness_s']['p99']:.3f} ms")  # fmt: skip
    assert timeout < reaction <= timeout + step + 0.005
    # the trace: the fake node's push is applied, then zero from the trip on, and the pusher stays put
    t = trace["time"]
    live = ~trace["watchdog"]
    assert live.sum() > 800 and np.allclose(trace["velocity"][live], PUSH)
    after = t >= trip_at
    assert trace["watchdog"][after].all() and np.all(trace["velocity"][after] == 0)
    moved = np.abs(trace["pusher"][after] - trace["pusher"][after][0]).max()
    assert moved < 1e-9, "the pusher moved after the watchdog stopped it"
    assert t[live].max() < trip_at and trip_at - t[live].max() <= step + 0.005

    # -- commands and round trips
    cmds = rep["commands"]
    # A loaded machine may lose a command or two on the way (2 of 341 seen on a slow 2-core machine).
    lost = len(node.sent) - cmds["received"]
    assert 0 <= lost <= max(2, 0.01 * len(node.sent)), (cmds, len(node.sent))
    assert cmds["ignored"] == 0 and cmds["per_phase"] == {"contact": cmds["received"]}
    rt = rep["round_trip_s"]
    print(f"round trip (measurement publish to its command's receipt, Python fake node) p50 {1e3 * rt['p50']:.3f} ms, "
          f"p99 {1e3 * rt['p99']:.3f} ms over {rt['n']}")  # fmt: skip
    assert node.answered - lost <= rt["n"] <= node.answered and 0 < rt["p50"] < 0.005
    assert rep["stamp_to_command_s"]["p50"] > latency
    assert rep["tracking"]["rows"] == int(live.sum())
    for key in ("time", "slider", "pusher", "velocity", "track_time", "command_age", "phase", "watchdog", "lateness"):
        assert len(trace[key]) == rep["steps"], key


def test_robot_sim_without_a_node_runs_its_duration(tmp_path: Path) -> None:
    """Nothing listening: the session opens anyway, the plant runs and publishes, the pusher
    waits at zero (no trip: no command ever came), and the run ends by itself."""
    port = free_port()
    with process(robot_sim(port, "nobody", tmp_path, "--duration", "0.5"), stdout=subprocess.PIPE, text=True) as p:
        stdout, _ = p.communicate(timeout=30)
    assert p.returncode == 0, stdout
    rep = json.loads((tmp_path / "robot_sim.json").read_text())
    assert rep["steps"] == 500 and rep["watchdog"]["trips"] == 0 and rep["watchdog"]["stopped_steps"] == 500
    # The ideal camera, 250 Hz: every instant is published but those a late loop step fell past
    # (skipped and counted; a busy machine can pause the loop for more than a frame interval).
    frames = rep["frames"]
    assert frames["published"] + frames["skipped"] == 125 and frames["skipped"] <= 12
    assert frames["sampled"] == frames["published"] and frames["dropped"] == frames["unpublished"] == 0
    assert rep["commands"]["received"] == 0 and rep["round_trip_s"]["n"] == 0 and rep["tracking"]["last_lap"] is None
    assert rep["settings"]["camera_rate"] == 250.0 and rep["settings"]["sensing"]["camera_rate"] == 0.0


def test_robot_sim_refuses_bad_settings(tmp_path: Path) -> None:
    from pushpy.cli import main

    assert main(["robot-sim", "--plant-step", "0", "--out", str(tmp_path)]) == 2
    assert main(["robot-sim", "--pusher", "line", "--slider", "disk", "--out", str(tmp_path)]) == 2
    assert main(["robot-sim", "--sensing", "blurry", "--out", str(tmp_path)]) == 2
    assert not list(tmp_path.iterdir())


def test_client_ignores_malformed_commands_and_reads_status() -> None:
    port, prefix = free_port(), f"t{uuid.uuid4().hex[:8]}"
    with fake_node(port, prefix, tick=False) as node, Client(f"tcp/127.0.0.1:{port}", prefix) as client:
        wait_for(lambda: client.connected, 10, "the client to connect")
        assert client.latest_command() is None and client.newest() is None and client.status() is None
        stamp = time.monotonic()
        # Until the subscription has reached the node, a measurement may find no subscriber.
        got: Command | None = None
        t0 = time.monotonic()
        while got is None and time.monotonic() - t0 < 10:
            m = client.publish_measurement(stamp, (0.0, 0.02, 0.1), (-0.05, 0.0, 0.0))
            got = client.wait_command(0.2)
        assert got is not None and got.stamp == stamp and got.velocity == PUSH
        newest = client.newest()
        assert newest is not None and newest[0] == got and 0 <= time.monotonic() - newest[1] < 10
        assert node.received[-1][1] == m
        before = client.counts
        for bad in (b"", b"\x00\x01\x00\x00" + bytes(84), Measurement(0, 0.0, (0, 0, 0), (0, 0, 0)).encode()):
            node.raw.put(bad)
        node.status_pub.put(b"not json")
        node.status_pub.put(json.dumps({"version": 1, "ignored": 3}).encode())
        wait_for(lambda: client.counts["commands_ignored"] == before["commands_ignored"] + 3, 5, "3 ignored commands")
        wait_for(lambda: client.status() is not None, 5, "a status")
        assert client.status() == {"version": 1, "ignored": 3} and client.counts["statuses_ignored"] == 1
        assert client.latest_command() == got
        with pytest.raises(WireError):  # the client's own decoder refused them, as it does this
            Command.decode(b"\x00\x01\x00\x00" + bytes(84))
        assert client.wait_command(0.05) is None
    assert not client.connected
    with pytest.raises(ValueError, match="closed"):
        client.publish_measurement(0.0, (0, 0, 0), (0, 0, 0))


def test_client_reconnects_to_a_restarted_node() -> None:
    """The client opens before the node is up, and a node killed with SIGKILL and started
    again is answering the same client within seconds, with no call of the client's."""
    port, prefix = free_port(), f"t{uuid.uuid4().hex[:8]}"
    node_cmd = [sys.executable, __file__, str(port), prefix]
    with Client(f"tcp/127.0.0.1:{port}", prefix) as client:
        stop = threading.Event()

        def publish() -> None:
            while not stop.is_set():
                client.publish_measurement(time.monotonic(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                time.sleep(0.01)

        pub = threading.Thread(target=publish, daemon=True)
        pub.start()
        try:
            times = []
            for attempt in range(2):
                with process(node_cmd) as node:
                    start = time.monotonic()
                    n0 = client.counts["commands_received"]
                    wait_for(lambda n0=n0: client.counts["commands_received"] > n0 + 5, 20, f"commands ({attempt})")
                    times.append(time.monotonic() - start)
                    assert client.connected
                    node.send_signal(signal.SIGKILL)
                    node.wait(timeout=10)
                wait_for(lambda: not client.connected, 5, "the client to see the node gone")
                n1 = client.counts["commands_received"]
                time.sleep(0.3)
                assert client.counts["commands_received"] == n1
            print(f"\nfirst commands {times[0]:.2f} s after the node's start (client opened first), "
                  f"{times[1]:.2f} s after its restart (process start included)")  # fmt: skip
            assert times[1] < 10
        finally:
            stop.set()
            pub.join(timeout=5)


def _serve_forever(port: int, prefix: str) -> None:
    node = FakeNode(port, prefix)
    try:
        while True:  # until killed
            time.sleep(1)
    finally:
        node.close()


if __name__ == "__main__":  # the fake node as a process: python tests/test_robot_sim.py PORT PREFIX
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    _serve_forever(int(sys.argv[1]), sys.argv[2])


def test_camera_counts_only_the_run_s_instants() -> None:
    """A last loop step that runs late past the end does not count the end instant as skipped:
    published + skipped is the run's frame count whatever the machine's pauses."""
    from pushpy.node.robot_sim import Camera

    sensing = {"latency": 0.0, "drop_rate": 0.0, "seed": 0, "slider_position_std": 0.0, "slider_angle_std": 0.0,
               "pusher_position_std": 0.0, "pusher_angle_std": 0.0}  # fmt: skip
    pose = np.zeros(3)
    for late in (0.0, 0.0003, 0.0041, 0.05):
        cam = Camera(sensing, 250.0, 0.5)
        for k in range(500):  # the plant's 1 kHz steps; the last one pauses for `late`
            now = k * 1e-3 + (late if k == 499 else 0.0)
            cam.sample(0.0, now, pose, pose)
        assert cam.sampled + cam.skipped == 125, (late, cam.sampled, cam.skipped)
    cam = Camera(sensing, 250.0, None)
    cam.sample(0.0, 1.0, pose, pose)
    assert (cam.sampled, cam.skipped) == (1, 250)
