"""The controller node across a process boundary (docs/node.md): ``pushpy serve`` (the Rust
``pushpy-node``) against ``pushpy robot-sim`` or a robot written in the test, on loopback.
Every process is started with a bounded wait and killed in a ``finally``.

The node binary is ``$PUSHPY_NODE`` or this tree's ``target/{release,debug}/pushpy-node``
(``make test`` builds the release one first).

The tests check the node, not the machine: the tracking runs measure the node's step on this
machine first (``pushpy-node --measure-step``) and run it at the fastest rate where the step's
p99 takes at most 40 % of a period (:func:`pushpy.node.serve.pick_rate`), then hold it to the
same bounds at whatever rate that is. Whether a machine keeps 250 Hz is the benchmark's
figure (``make bench-node``), not a test's.
"""

from __future__ import annotations

import base64
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from pushpy import PointPusher, Track
from pushpy.node import Client, Command, Measurement, zenoh_config
from pushpy.node.serve import find_node, node_config, pick_rate

pytestmark = pytest.mark.realtime


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pushpy.cli", *args]


class Proc:
    """A subprocess whose stdout lines are read on a thread (nothing blocks on a pipe)."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: list[str] = []
        self.err: list[str] = []
        self._ready = threading.Event()
        self._readers = [
            threading.Thread(target=self._read, args=(self.p.stdout, self.lines, True), daemon=True),
            threading.Thread(target=self._read, args=(self.p.stderr, self.err, False), daemon=True),
        ]
        for th in self._readers:
            th.start()

    def _read(self, f: Any, into: list[str], watch: bool) -> None:
        for line in f:
            into.append(line.rstrip("\n"))
            if watch and '"event":"ready"' in line.replace(" ", ""):
                self._ready.set()

    def ready(self, timeout: float = 30.0) -> dict[str, Any]:
        if not self._ready.wait(timeout):
            raise AssertionError(f"no ready line in {timeout} s: {self.lines} {self.err}")
        return next(json.loads(x) for x in self.lines if '"ready"' in x)

    def wait(self, timeout: float) -> int:
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.p.args[:4]} did not stop in {timeout} s: {self.err[-5:]}") from None

    def kill(self) -> None:
        """Kills it if it still runs, and closes its pipes."""
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(10)
        for th in self._readers:
            th.join(5)
        for f in (self.p.stdout, self.p.stderr):
            if f is not None:
                f.close()


@pytest.fixture(scope="module")
def node_env() -> dict[str, str]:
    node = find_node()  # raises, naming how to build it, when missing
    return {**os.environ, "PUSHPY_NODE": str(node)}


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    try:
        yield started
    finally:
        for p in started:
            p.kill()


#: The share of deadlines a node at the rate :func:`pick_rate` chose may miss.
MAX_MISSES = 0.01

_RATES: dict[str, tuple[float, dict[str, Any]]] = {}


def rate_for(pusher: str) -> float:
    """The rate this machine keeps for the learned controller with ``pusher`` (measured once)."""
    if pusher not in _RATES:
        _RATES[pusher] = pick_rate(node_config(pusher=pusher, foxglove=None))
        print(pusher, "rate", _RATES[pusher])
    return _RATES[pusher][0]


def robot_sim_timeout(rate: float) -> str:
    """robot-sim's command watchdog for a node at ``rate``: its 20 ms default, or 3 periods."""
    return repr(max(0.02, 3.0 / rate))


def check_period(s: dict[str, Any], rate: float, duration: float) -> None:
    """A node at ``rate`` kept it over a run of ``duration`` s of track time (its summary ``s``)."""
    assert s["rate"] == rate, s["rate"]
    assert s["steps"] >= 0.95 * rate * duration, (rate, s["steps"])
    assert s["deadline_misses"] <= MAX_MISSES * s["steps"], (rate, s["deadline_misses"], s["steps"], s["step_ms"])


def serve(procs: list[Proc], env: dict[str, str], port: int, *args: str) -> tuple[Proc, dict[str, Any]]:
    p = Proc(cli("serve", "--listen", f"tcp/127.0.0.1:{port}", "--foxglove", "127.0.0.1:0", *args), env)
    procs.append(p)
    return p, p.ready()


def robot_sim(procs: list[Proc], env: dict[str, str], port: int, out: Path, *args: str) -> Proc:
    p = Proc(cli("robot-sim", "--endpoint", f"tcp/127.0.0.1:{port}", "--out", str(out), *args), env)
    procs.append(p)
    return p


# A slider at rest at the 8-track's start, the point pusher touching its face at p = 0.
_X0 = Track.eight().nominal(0.0, PointPusher())[0]
SLIDER = (float(_X0[0]), float(_X0[1]), float(_X0[2]))
PUSHER = (SLIDER[0] - 0.045 * math.cos(SLIDER[2]), SLIDER[1] - 0.045 * math.sin(SLIDER[2]), SLIDER[2])


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_loopback_tracks(pusher: str, node_env: dict[str, str], procs: list[Proc], tmp_path: Path) -> None:
    """10 s of the 8-track: node and robot-sim as separate processes, the built-in plant."""
    port = free_port()
    rate = rate_for(pusher)
    node, ready = serve(procs, node_env, port, "--pusher", pusher, "--duration", "10", "--rate", repr(rate),
                        "--summary", str(tmp_path / "node.json"), "--mcap", str(tmp_path / "view.mcap"))  # fmt: skip
    assert ready["rate"] == rate
    sim = robot_sim(procs, node_env, port, tmp_path / "rs", "--pusher", pusher, "--duration", "10.5",
                    "--command-timeout", robot_sim_timeout(rate))  # fmt: skip
    assert sim.wait(60) == 0, sim.err[-5:]
    assert node.wait(30) == 0, node.err[-5:]
    rs = json.loads((tmp_path / "rs" / "robot_sim.json").read_text())
    s = json.loads((tmp_path / "node.json").read_text())
    track = rs["tracking"]
    print(pusher, rate, "Hz, true error", track, "node",
          {k: s[k] for k in ("steps", "deadline_misses", "jitter_ms", "step_ms", "phases")})  # fmt: skip
    # It keeps its rate and tracks: the built-in plant in `Sim` gives 0.3-0.4 mm at 250 Hz;
    # real time adds the transport's latency and the camera's hold.
    check_period(s, rate, 10.0)
    assert track["last_lap"]["mean_m"] < 2e-3, track
    # Commands came every period: robot-sim's watchdog trips only when the node has finished.
    assert all(t > 9.0 for t in rs["watchdog"]["trip_at_s"]), rs["watchdog"]
    assert s["phases"]["stop"] == 0 and s["phases"]["contact"] > 6.0 * rate, s["phases"]
    assert s["measurements"]["used"] > 6.0 * rate
    # After the solvers' warm-up the step allocates only Clarabel's one per QP solve.
    a = s["allocations"]
    assert a["step"] <= a["qp_solves"] - 20 and a["warmup"] < 100, a
    # The live view's channels, in the MCAP file too (renamed into place when complete).
    assert not (tmp_path / "view.mcap.part").exists()
    with open(tmp_path / "view.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {summary.channels[k].topic: n for k, n in summary.statistics.channel_message_counts.items()}
    assert set(counts) == {"/scene", "/pushpy/state", "/pushpy/status"}, counts
    assert counts["/pushpy/state"] > 300 and counts["/pushpy/status"] >= 10, counts


def test_killed_node_stops_the_pusher_and_a_new_node_takes_over(
    node_env: dict[str, str], procs: list[Proc], tmp_path: Path
) -> None:
    port = free_port()
    rate = rate_for("point")
    node, _ = serve(procs, node_env, port, "--rate", repr(rate))
    sim = robot_sim(procs, node_env, port, tmp_path / "rs", "--duration", "7", "--command-timeout", robot_sim_timeout(rate))
    time.sleep(3.0)
    node.p.send_signal(signal.SIGKILL)
    node.wait(5)
    t_kill = time.monotonic()
    time.sleep(1.0)
    node2, _ = serve(procs, node_env, port, "--rate", repr(rate))
    assert sim.wait(60) == 0, sim.err[-5:]
    node2.p.send_signal(signal.SIGTERM)
    assert node2.wait(10) == 0
    rs = json.loads((tmp_path / "rs" / "robot_sim.json").read_text())
    wd = rs["watchdog"]
    assert wd["trips"] >= 1, wd
    # Stopped within the timeout plus a plant step (and scheduling slack on shared cores).
    assert wd["reaction_s"][0] <= wd["timeout_s"] + 0.001 + 0.01, wd
    trace = np.load(tmp_path / "rs" / "trace.npz")
    t = trace["time"] - trace["time"][0]
    live = trace["phase"] >= 0
    elapsed = time.monotonic() - t_kill
    # Commands again after the restart, in contact or approaching.
    after = live & (t > t[-1] - (elapsed - 1.5))
    assert after.sum() > 100, after.sum()


def measure_loop(c: Client, stop: threading.Event, rate: float = 250.0) -> None:
    nxt = time.monotonic()
    while not stop.is_set():
        nxt += 1.0 / rate
        time.sleep(max(0.0, nxt - time.monotonic()))
        c.publish_measurement(time.monotonic(), SLIDER, PUSHER)


def test_frozen_plant_node_ramps_down_and_stops_then_resumes(
    node_env: dict[str, str], procs: list[Proc], tmp_path: Path
) -> None:
    port = free_port()
    rate = rate_for("point")
    period = 1.0 / rate
    node, _ = serve(procs, node_env, port, "--controller", "stick", "--rate", repr(rate))
    commands: list[tuple[Command, float]] = []
    lock = threading.Lock()

    def on_command(cmd: Command, received: float) -> None:
        with lock:
            commands.append((cmd, received))

    with Client(f"tcp/127.0.0.1:{port}", on_command=on_command) as c:
        stop = threading.Event()
        th = threading.Thread(target=measure_loop, args=(c, stop), daemon=True)
        th.start()
        time.sleep(1.5)
        stop.set()
        th.join(2)
        t_last = time.monotonic()
        time.sleep(0.5)
        with lock:
            seen = list(commands)
        answered = [cmd for cmd, _ in seen if cmd.phase_name in ("contact", "approach")]
        assert len(answered) > 0.5 * rate, [cmd.phase_name for cmd, _ in seen[-5:]]
        last_stamp = max(cmd.stamp for cmd in answered)
        stale = [(cmd, r) for cmd, r in seen if r > t_last - 0.01 and cmd.phase_name in ("stale", "stopped")]
        assert stale, "the node never said the measurements were stale"
        first_stale = stale[0][0].sent - last_stamp
        zero = next(cmd for cmd, _ in stale if cmd.velocity == (0.0, 0.0, 0.0) and cmd.phase_name == "stopped")
        first_zero = zero.sent - last_stamp
        print(f"last measurement -> first stale command {1e3 * first_stale:.2f} ms, -> zero {1e3 * first_zero:.2f} ms")
        # Stops commanding the controller's velocity within 3 periods, zero one period later
        # (slack: this test's own publisher is a Python thread on shared cores).
        assert first_stale <= 3 * period + 0.008, first_stale
        assert first_zero <= 4 * period + 0.008, first_zero
        assert seen[-1][0].phase_name == "stopped" and seen[-1][0].velocity == (0.0, 0.0, 0.0)
        # The plant comes back: the node resumes by itself.
        stop.clear()
        th = threading.Thread(target=measure_loop, args=(c, stop), daemon=True)
        th.start()
        time.sleep(0.5)
        stop.set()
        th.join(2)
        with lock:
            tail = [cmd.phase_name for cmd, r in commands if r > time.monotonic() - 0.3]
        assert "contact" in tail or "approach" in tail, tail
        status = c.status()
        assert status is not None and status["stale_events"] >= 1 and status["acquisitions"] >= 2, status
        # The node's own clock: last arrival to the stale and the zero command.
        print("node: stale after", status["stale_reaction_max_ms"], "ms, zero after", status["stop_reaction_max_ms"], "ms")
        assert status["stale_reaction_max_ms"] <= 3e3 * period + 1.0, status
        assert status["stop_reaction_max_ms"] <= 4e3 * period + 1.0, status
    # And it said so, on stdout.
    events = [json.loads(x)["event"] for x in node.lines if x.startswith("{")]
    assert "stale" in events and events.count("acquired") >= 2, events


def raw_session(port: int) -> Any:
    import zenoh

    cfg = zenoh.Config()
    for k, v in zenoh_config(f"tcp/127.0.0.1:{port}").items():
        cfg.insert_json5(k, v)
    return zenoh.open(cfg)


def test_bad_messages_are_ignored_and_counted(node_env: dict[str, str], procs: list[Proc]) -> None:
    port = free_port()
    rate = rate_for("point")
    node, _ = serve(procs, node_env, port, "--controller", "stick", "--rate", repr(rate))
    with Client(f"tcp/127.0.0.1:{port}") as c:
        z = raw_session(port)
        try:
            pub = z.declare_publisher("pushpy/measurement")
            time.sleep(0.5)
            good = Measurement(seq=1, stamp=time.monotonic(), slider=SLIDER, pusher=PUSHER, flags=3).encode()
            pub.put(good)
            time.sleep(0.05)
            bad = [
                b"", b"\x00" * 3, good[:71], good + b"\x00",  # sizes
                b"\x01\x00\x00\x00" + good[4:],  # big-endian CDR header
                good[:4] + (2).to_bytes(4, "little") + good[8:],  # version 2
            ]  # fmt: skip
            for b in bad:
                pub.put(b)
            pub.put(good)  # a duplicate
            old = Measurement(seq=0, stamp=time.monotonic() - 0.1, slider=SLIDER, pusher=PUSHER, flags=3)
            pub.put(old.encode())  # out of order
            nan = Measurement(seq=2, stamp=time.monotonic(), slider=(math.nan, 0.0, 0.0), pusher=PUSHER, flags=3)
            pub.put(nan.encode())  # non-finite: the robot layer holds, then ramps down
            time.sleep(0.02)  # the node steps with it before a newer one replaces it
            for _ in range(50):  # one a period: the node uses each
                c.publish_measurement(time.monotonic(), SLIDER, PUSHER)
                time.sleep(1.0 / rate)
            time.sleep(1.2)
            status = c.status()
        finally:
            z.close()
    assert node.p.poll() is None, "the node died"
    assert status is not None
    m = status["measurements"]
    print(m)
    assert m["wrong_size"] == 4 and m["wrong_header"] == 1 and m["wrong_version"] == 1, m
    assert m["duplicates"] >= 1 and m["out_of_order"] >= 1, m
    assert status["phases"]["bad_measurement"] >= 1, status["phases"]
    assert m["used"] >= 40, m
    node.p.send_signal(signal.SIGINT)
    assert node.wait(10) == 0


def test_foxglove_client_decodes_the_live_channels(node_env: dict[str, str], procs: list[Proc]) -> None:
    import asyncio

    import websockets
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    port = free_port()
    _, ready = serve(procs, node_env, port, "--controller", "stick")
    fox = ready["foxglove_port"]

    # What the test waits for on each channel (bounded): a state with the controller's phase
    # (before the first measurement the node says "waiting") and a scene holding the slider.
    phases = ("contact", "approach", "stale", "stopped")

    async def listen() -> dict[str, Any]:
        async with websockets.connect(f"ws://127.0.0.1:{fox}", subprotocols=["foxglove.sdk.v1"]) as ws:
            channels: dict[str, dict[str, Any]] = {}
            deadline = time.monotonic() + 20
            while "/pushpy/state" not in channels or "/scene" not in channels:
                assert time.monotonic() < deadline, f"channels advertised: {sorted(channels)}"
                msg = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
                if isinstance(msg, str) and json.loads(msg).get("op") == "advertise":
                    channels.update({ch["topic"]: ch for ch in json.loads(msg)["channels"]})
            subs = {1: channels["/pushpy/state"], 2: channels["/scene"]}
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k, "channelId": ch["id"]} for k, ch in subs.items()]}))  # fmt: skip
            state: dict[str, Any] | None = None
            scene: bytes | None = None
            seen: list[str] = []
            while state is None or scene is None:
                assert time.monotonic() < deadline, f"state {state is not None}, scene {scene is not None}: {seen[-5:]}"
                data = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
                if not (isinstance(data, bytes) and data[0] == 1):
                    continue
                sub, payload = int.from_bytes(data[1:5], "little"), data[13:]
                if sub == 1:
                    doc = json.loads(payload)
                    seen.append(doc.get("phase"))
                    if doc.get("phase") in phases:
                        state = doc
                elif sub == 2 and b"slider" in payload and b"pusher" in payload:
                    scene = payload
            return {"state": state, "scene_raw": scene, "scene_channel": subs[2]}

    with Client(f"tcp/127.0.0.1:{port}") as c:
        stop = threading.Event()
        th = threading.Thread(target=measure_loop, args=(c, stop), daemon=True)
        th.start()
        try:
            got = asyncio.run(asyncio.wait_for(listen(), 30))
        finally:
            stop.set()
            th.join(2)
    state = got["state"]
    assert state["phase"] in phases, state
    assert set(state) >= {"t", "error_mm", "schedule", "command", "compute_ms", "misses", "jitter_ms"}
    ch = got["scene_channel"]
    assert ch["encoding"] == "protobuf" and ch["schemaName"] == "foxglove.SceneUpdate"
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    scene = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))()
    scene.ParseFromString(got["scene_raw"])
    ids = {e.id for e in scene.entities}
    assert "slider" in ids and "pusher" in ids, ids
    slider = next(e for e in scene.entities if e.id == "slider")
    assert abs(slider.cubes[0].pose.position.x - SLIDER[0]) < 1e-6


def test_bad_configurations_fail_with_a_message(node_env: dict[str, str]) -> None:
    node = node_env["PUSHPY_NODE"]
    for doc, want in [
        ({"rate": -1}, "rate"),
        ({"bogus": 1}, "bogus"),
        ({"controller": {"kind": "learned", "model_path": "/nonexistent.safetensors"}}, "nonexistent"),
        ({"controller": {"kind": "fom", "mpc": {"horizon": 0}}}, "horizon"),
        ({"watchdog": {"stale_after": -1}}, "stale_after"),
    ]:
        r = subprocess.run([node, "--config-json", json.dumps(doc), "--check"], capture_output=True, text=True,
                           timeout=30)  # fmt: skip
        assert r.returncode != 0 and want in r.stderr, (doc, r.returncode, r.stderr)
    r = subprocess.run([node, "--config-json", json.dumps({"controller": {"kind": "fom"}}), "--check"],
                       capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 0 and "checked" in r.stdout, r.stderr
    # Every controller kind, both pushers, the disk: built before any loop runs.
    for args in (["--pusher", "line", "--controller", "miqp"], ["--pusher", "line", "--controller", "learned"],
                 ["--slider", "disk", "--controller", "learned"], ["--controller", "miqp", "--model", "none"],
                 ["--controller", "fom", "--estimator", "on"], ["--controller", "stick"]):  # fmt: skip
        doc = json.loads(subprocess.run(cli("serve", *args, "--print-config"), capture_output=True, text=True,
                                        timeout=60, check=True).stdout)  # fmt: skip
        r = subprocess.run([node, "--config-json", json.dumps(doc), "--check"], capture_output=True, text=True,
                           timeout=60)  # fmt: skip
        assert r.returncode == 0 and "checked" in r.stdout, (args, r.stderr)
    r = subprocess.run(cli("serve", "--rate", "-5", "--print-config"), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "rate" in r.stderr, r.stderr
    r = subprocess.run(cli("serve", "--model", "/nonexistent.safetensors", "--print-config"), capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert r.returncode != 0 and "nonexistent" in r.stderr


def test_a_restarted_plant_is_picked_up(node_env: dict[str, str], procs: list[Proc], tmp_path: Path) -> None:
    """The plant process is killed mid-run and a new one starts from the start pose: the node
    goes stale, stops, then re-acquires the track's origin and pushes the new run."""
    port = free_port()
    rate = rate_for("point")
    timeout = robot_sim_timeout(rate)
    node, _ = serve(procs, node_env, port, "--rate", repr(rate), "--summary", str(tmp_path / "node.json"))
    first = robot_sim(procs, node_env, port, tmp_path / "a", "--duration", "20", "--command-timeout", timeout)
    time.sleep(3.5)
    first.p.send_signal(signal.SIGKILL)
    first.wait(10)
    time.sleep(0.5)
    # 8 s: the start's 2 cm offset has settled in the last quarter at every rate pick_rate chooses.
    second = robot_sim(procs, node_env, port, tmp_path / "b", "--duration", "8", "--command-timeout", timeout)
    assert second.wait(60) == 0, second.err[-5:]
    node.p.send_signal(signal.SIGTERM)
    assert node.wait(10) == 0
    s = json.loads((tmp_path / "node.json").read_text())
    assert s["acquisitions"] >= 2 and s["stale_events"] >= 1, s
    b = json.loads((tmp_path / "b" / "robot_sim.json").read_text())
    print(b["commands"], b["tracking"])
    assert b["commands"]["per_phase"].get("contact", 0) > 5.0 * rate, b["commands"]
    assert s["deadline_misses"] <= MAX_MISSES * s["steps"], (rate, s["deadline_misses"], s["steps"], s["step_ms"])
    assert b["tracking"]["last_lap"]["mean_m"] < 2e-3, b["tracking"]


def test_a_goal_over_the_transport_pushes_the_tee(node_env: dict[str, str], procs: list[Proc], tmp_path: Path) -> None:
    """``pushpy robot-sim --goal``: the node switches to the goal task (transit, push); a goal
    outside the workspace is refused with its reason and changes nothing. The verdict counts
    phases and answers, not time."""
    port = free_port()
    node, _ = serve(procs, node_env, port, "--slider", "tee", "--controller", "stick", "--rate", "100",
                    "--no-realtime", "--duration", "6", "--summary", str(tmp_path / "node.json"),
                    "--mcap", str(tmp_path / "view.mcap"))  # fmt: skip
    with Client(f"tcp/127.0.0.1:{port}") as c:
        reply = c.request_goal((2.0, 0.0, 0.0), timeout=10.0)
    assert reply is not None and not reply["accepted"], reply
    assert "outside the workspace" in reply["reason"], reply
    sim = robot_sim(procs, node_env, port, tmp_path / "rs", "--slider", "tee", "--duration", "4",
                    "--goal", "0.05", "0.05", "0.0", "--goal-tolerance", "0.004", "0.05")  # fmt: skip
    assert sim.wait(60) == 0, sim.err[-5:]
    assert node.wait(30) == 0, node.err[-5:]
    rs = json.loads((tmp_path / "rs" / "robot_sim.json").read_text())
    s = json.loads((tmp_path / "node.json").read_text())
    print("goal", rs["goal"], "phases", rs["commands"]["per_phase"], "node", s["goal"])
    assert rs["goal"]["reply"]["accepted"], rs["goal"]
    per_phase = rs["commands"]["per_phase"]
    assert per_phase.get("transit", 0) + per_phase.get("push", 0) > 0, per_phase
    # Once the goal's phases begin, the track's do not come back.
    phase = np.load(tmp_path / "rs" / "trace.npz")["phase"]
    first = int(np.argmax(phase >= 7))
    assert not np.isin(phase[first:], (0, 1)).any(), per_phase
    assert s["task"] == "goal" and s["goal"]["pose"] == [0.05, 0.05, 0.0], s["goal"]
    assert s["goal"]["tolerance"] == [0.004, 0.05] and s["goal"]["phase"] in ("transit", "push", "done"), s["goal"]
    assert s["goal"]["accepted"] == 1 and s["goal"]["rejected"] == 1, s["goal"]
    # The planner ran on its thread beside the loop, and the loop followed its replies.
    assert s["goal"]["planner"] == "thread" and s["goal"]["planner_calls"] > 10, s["goal"]
    # The goal's steps allocate nothing of their own (the planner ran some 80 times on its
    # thread): Clarabel's one allocation a solve, of the push MPC's QPs, and the warm-up's.
    a = s["allocations"]
    assert a["step"] <= max(0, a["qp_solves"] - 20) and a["warmup"] < 100, a
    events = [json.loads(x) for x in node.lines if '"goal"' in x and x.startswith("{")]
    assert [e["accepted"] for e in events if e.get("event") == "goal"] == [False, True], events
    # The live view drew the goal, its plan and the transit path.
    with open(tmp_path / "view.mcap", "rb") as f:
        scenes = [m.data for _, _, m in make_reader(f).iter_messages(topics=["/scene"])]
    for entity in (b"goal_plan", b"goal_path"):
        assert any(entity in d for d in scenes), f"no {entity!r} in {len(scenes)} /scene messages"
