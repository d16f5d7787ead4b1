"""The node measured side by side with ``Sim`` (``make bench-node``, docs/node.md).

For each plant and pusher: the node (``pushpy serve``, release build) against ``pushpy
robot-sim`` on loopback for N laps in real time, then ``Sim`` with the same sensing, the
latency the node measured (frame age at arrival plus the wait for the control tick) and the
compute charged as measured. One table: last-lap tracking error of each, the node's deadline
misses, period jitter, step time, measurement-to-command latency and allocations.

``--jitter`` measures the period jitter alone: the node against robot-sim on the built-in
plant with a busy process on every other core, without and with ``SCHED_FIFO``.

    python -m pushpy.node.bench --plant builtin mujoco --pusher point line --laps 2
    python -m pushpy.node.bench --jitter
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from pushpy import Track


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pushpy.cli", *args]


def node_run(
    plant: str, pusher: str, duration: float, out: Path, *, sensing: str = "ideal", realtime: bool = True,
    controller: str = "learned",
) -> tuple[dict[str, Any], dict[str, Any]]:  # fmt: skip
    """Node and robot-sim for ``duration`` s of track time; their summaries."""
    port = _free_port()
    out.mkdir(parents=True, exist_ok=True)
    node_args = ["serve", "--pusher", pusher, "--controller", controller, "--listen", f"tcp/127.0.0.1:{port}",
                 "--foxglove", "off", "--duration", str(duration), "--summary", str(out / "node.json")]  # fmt: skip
    if plant == "mujoco":
        node_args += ["--tip-radius", "0.005"]
    if not realtime:
        node_args.append("--no-realtime")
    # The estimator told the camera, as Sim's (MpcSettings::estimator_for_camera): the node's
    # own default assumes model §13's realistic camera, and Sim sees a camera even for `ideal`
    # (the transport's latency).
    from pushpy.laps.resolve import estimator_for, sensing_dict

    node_args += ["--estimator", json.dumps(estimator_for(sensing_dict(sensing), 250.0))]
    if sensing != "ideal":
        # A camera slower than the control rate: stale after 2.5 frame intervals (the default
        # adapts once frames arrive; stated here so the first ones do not trip it).
        node_args += ["--stale-after", "0.03"]
    node = subprocess.Popen(_cli(*node_args), stdout=subprocess.PIPE, text=True)
    try:
        assert node.stdout is not None
        ready = node.stdout.readline()
        if '"ready"' not in ready:
            raise RuntimeError(f"the node did not start: {ready!r}")
        sim = subprocess.run(
            _cli("robot-sim", "--plant", plant, "--pusher", pusher, "--endpoint", f"tcp/127.0.0.1:{port}",
                 "--duration", str(duration + 1.0), "--sensing", sensing, "--out", str(out / "rs")),
            capture_output=True, text=True, timeout=duration + 120,
        )  # fmt: skip
        if sim.returncode != 0:
            raise RuntimeError(f"robot-sim failed: {sim.stderr[-2000:]}")
        node.wait(60)
    finally:
        if node.poll() is None:
            node.kill()
            node.wait(10)
        if node.stdout is not None:
            node.stdout.close()
    return json.loads((out / "node.json").read_text()), json.loads((out / "rs" / "robot_sim.json").read_text())


def sim_run(
    plant: str, pusher: str, laps: float, sensing: str, latency: float, out: Path, controller: str = "learned"
) -> dict[str, Any]:
    """``Sim`` with the sensing case, ``latency`` added to its frames and compute charged."""
    from pushpy import laps as L
    from pushpy.laps.resolve import sensing_dict

    sens = sensing_dict(sensing)
    sens["latency"] = float(sens.get("latency", 0.0)) + latency
    if sensing == "ideal":
        sens["camera_rate"] = 250.0
    cfg = L.LapsConfig(pusher=pusher, plant=plant, laps=laps, sensing=sens, compute_charge="measured", controller=controller,
                       out=str(out), mcap=False, progress=False)  # fmt: skip
    _, m, _ = L.run(L.resolve(cfg))
    return m


def _ms(v: Any) -> str:
    return "-" if v is None else f"{v:.3f}"


def compare(
    plants: list[str], pushers: list[str], laps: float, sensing: str, out: Path, *, realtime: bool = True,
    reuse: bool = False, controller: str = "learned",
) -> list[dict[str, Any]]:  # fmt: skip
    lap = float(Track.eight().period or 0.0)
    rows = []
    for plant in plants:
        for pusher in pushers:
            d = out / f"{plant}-{pusher}-{controller}"
            if reuse and (d / "node.json").is_file() and (d / "rs" / "robot_sim.json").is_file():
                node = json.loads((d / "node.json").read_text())
                rs = json.loads((d / "rs" / "robot_sim.json").read_text())
            else:
                node, rs = node_run(plant, pusher, laps * lap, d, sensing=sensing, realtime=realtime,
                                    controller=controller)  # fmt: skip
            # What the node adds to a frame's age before its command leaves: the wait for the
            # tick and the hop (the compute Sim charges itself).
            wait = (node["arrival_to_sent_ms"]["p50"] or 0.0) - (node["step_ms"]["p50"] or 0.0)
            age = node["stamp_to_arrival_ms"]["p50"] or 0.0
            sens_latency = 0.0 if sensing == "ideal" else 0.010
            latency = max(0.0, 1e-3 * (age + wait) - sens_latency)
            m = sim_run(plant, pusher, laps, sensing, latency, d / "sim", controller)
            rows.append({
                "plant": plant, "pusher": pusher, "controller": controller, "laps": laps, "sensing": sensing,
                "certified_share": node["search"]["certified_share"], "sim_certified_share": m.get("certified_share"),
                "sim_deadline_misses": m.get("deadline_misses"),
                "node_mean_mm": 1e3 * rs["tracking"]["last_lap"]["mean_m"],
                "node_max_mm": 1e3 * rs["tracking"]["last_lap"]["max_m"],
                "sim_mean_mm": 1e3 * m["position_error_mean_m"],
                "sim_max_mm": 1e3 * m["position_error_max_m"],
                "sim_latency_ms": 1e3 * latency,
                "steps": node["steps"], "misses": node["deadline_misses"], "miss_share": node["miss_share"],
                "jitter_p99_ms": node["jitter_ms"]["p99"], "step_p50_ms": node["step_ms"]["p50"],
                "step_p99_ms": node["step_ms"]["p99"], "round_trip_p50_ms": 1e3 * rs["round_trip_s"]["p50"],
                "round_trip_p99_ms": 1e3 * rs["round_trip_s"]["p99"],
                "tick_to_sent_p99_ms": node["tick_to_sent_ms"]["p99"], "allocations": node["allocations"],
                "stale_events": node["stale_events"],
            })  # fmt: skip
    return rows


def _share(v: Any) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| plant | pusher | controller | node mean / max [mm] | Sim mean / max [mm] | node / Sim | misses | "
            "jitter p99 | step p50 / p99 | round trip p50 / p99 | tick->sent p99 | stale | "
            "certified node / Sim |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        ratio = r["node_mean_mm"] / r["sim_mean_mm"] if r["sim_mean_mm"] > 0 else float("nan")
        lines.append(
            f"| {r['plant']} | {r['pusher']} | {r['controller']} | {r['node_mean_mm']:.3f} / {r['node_max_mm']:.3f} | "
            f"{r['sim_mean_mm']:.3f} / {r['sim_max_mm']:.3f} | {ratio:.2f} | {r['misses']} of {r['steps']} "
            f"({100 * r['miss_share']:.2f} %) | {_ms(r['jitter_p99_ms'])} | {_ms(r['step_p50_ms'])} / "
            f"{_ms(r['step_p99_ms'])} | {r['round_trip_p50_ms']:.3f} / {r['round_trip_p99_ms']:.3f} | "
            f"{_ms(r['tick_to_sent_p99_ms'])} | {r['stale_events']} | {_share(r['certified_share'])} / "
            f"{_share(r['sim_certified_share'])} |"
        )
    return "\n".join(lines)


def jitter(out: Path, seconds: float = 20.0) -> list[dict[str, Any]]:
    """Period jitter with every other core busy, without and with SCHED_FIFO."""
    rows = []
    for realtime in (False, True):
        others = max(1, (os.cpu_count() or 2) - 1)
        busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(others)]
        try:
            node, _ = node_run("builtin", "point", seconds, out / f"jitter-{int(realtime)}", realtime=realtime)
        finally:
            for b in busy:
                b.kill()
                b.wait(10)
        rows.append({"sched_fifo": realtime, "refused": node["thread_settings_refused"], **node["jitter_ms"],
                     "misses": node["deadline_misses"], "steps": node["steps"]})  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--plant", nargs="+", default=["builtin", "mujoco"], choices=["builtin", "mujoco"])
    p.add_argument("--pusher", nargs="+", default=["point", "line"], choices=["point", "line"])
    p.add_argument("--laps", type=float, default=2.0)
    p.add_argument("--sensing", default="ideal", choices=["ideal", "realistic", "noisy"])
    p.add_argument("--controller", default="learned", choices=["learned", "miqp", "fom", "stick"])
    p.add_argument("--jitter", action="store_true", help="measure the period jitter with the other cores busy")
    p.add_argument("--no-realtime", dest="realtime", action="store_false",
                   help="run the node's control thread without SCHED_FIFO")  # fmt: skip
    p.add_argument("--reuse", action="store_true", help="take the node runs already in --out (re-run Sim only)")
    p.add_argument("--out", default=None, help="where the runs' files go (default: a temporary folder)")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out) if a.out else Path(tmp)
        t0 = time.monotonic()
        if a.jitter:
            for r in jitter(out):
                print(json.dumps(r))
        else:
            rows = compare(a.plant, a.pusher, a.laps, a.sensing, out, realtime=a.realtime, reuse=a.reuse,
                           controller=a.controller)  # fmt: skip
            print(table(rows))
            (out / "node_bench.json").write_text(json.dumps(rows, indent=2) + "\n")
        print(f"({time.monotonic() - t0:.0f} s; 2 shared cores: timings are noisy)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
