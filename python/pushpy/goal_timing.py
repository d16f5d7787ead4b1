"""The goal planner's compute, both backends side by side in one run (model §15)::

    python -m pushpy.goal_timing [--episodes 5] [--searches 50]

For the T and the square of ``pushpy goal`` on the built-in plant: every control step's
``step`` call over closed-loop episodes (seeds ``0 ..``, the backends alternating per seed, so
a busy machine slows both alike), and the full search of a fresh planner (``plan`` from random
start poses and goals, the anytime refinement of later steps excluded). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence

import numpy as np

from pushpy.goal import BACKENDS, PushGeometry, Settings, make_pusher
from pushpy.goal_bench import SHAPES, GoalBenchmark, run_episode, slider_for


def _searches(shape: str, backend: str, n: int) -> list[float]:
    slider = slider_for(shape)
    geom = PushGeometry(np.asarray(slider.vertices), (0.0, 0.0), slider.c, 0.0, Settings(), mu=0.3)
    rng = np.random.default_rng(3)
    out = []
    for _ in range(n):
        goal = np.array([*rng.uniform(-0.15, 0.15, 2), rng.uniform(-math.pi, math.pi)])
        pose = np.array([*rng.uniform(-0.15, 0.15, 2), rng.uniform(-math.pi, math.pi)])
        pusher = make_pusher(geom, goal, 0.05, backend=backend)
        finger = pose[:2] + 0.2
        t0 = time.perf_counter()
        pusher.plan(pose, finger)
        out.append(time.perf_counter() - t0)
    return out


def main(argv: Sequence[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    ap.add_argument("--episodes", type=int, default=5, help="closed-loop episodes per shape and backend")
    ap.add_argument("--searches", type=int, default=50, help="full searches per shape and backend")
    args = ap.parse_args(argv)
    rows = [
        "| shape | backend | step p50 / p99 / max | full search p50 / p99 | success |",
        "|---|---|---|---|---|",
    ]
    for shape in SHAPES:
        steps: dict[str, list[float]] = {b: [] for b in BACKENDS}
        wins: dict[str, int] = {b: 0 for b in BACKENDS}
        for seed in range(args.episodes):
            for b in BACKENDS:
                rec = run_episode(seed, GoalBenchmark(plant="builtin", shape=shape, backend=b))
                steps[b] += rec["trace"]["compute_s"]
                wins[b] += bool(rec["success"])
        for b in BACKENDS:
            st = 1e3 * np.asarray(steps[b])
            se = 1e3 * np.asarray(_searches(shape, b, args.searches))
            rows.append(
                f"| {shape} | {b} | {np.percentile(st, 50):.2f} / {np.percentile(st, 99):.2f} / {st.max():.1f} ms | "
                f"{np.percentile(se, 50):.2f} / {np.percentile(se, 99):.2f} ms | {wins[b]} / {args.episodes} |"
            )
    table = "\n".join(rows) + "\n"
    print(table)
    return table


if __name__ == "__main__":
    main()
