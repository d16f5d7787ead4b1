"""Where the closed loop goes: the classifier on the states its own closed loop visits.

The validation set of model §7 is Gaussian around the nominal; a controller in closed loop
lives in a much smaller neighbourhood (sub-centimetre, pusher near ``p*``), and with the
offset-free MPC it plans with a disturbance estimate ``d`` that the labels of the dataset
(made at ``d = 0``) never saw. This module runs the learned controller (default settings:
offset-free on), takes the measured states and estimates of the steps in contact, and labels
them with the exact search twice -- at ``d = 0`` (as the dataset) and with the recorded
``d`` (what the controller's QP actually plans with) -- to report:

* first-segment and whole-schedule accuracy of the classifier against both labels,
* the cost regret of its schedule, ``(J(pred) - J(label)) / |J(label)|`` with ``d``,
* how often ``d`` changes the optimal schedule (first segment / any segment).

``python -m trainer.onpolicy --pusher point --plant mujoco --scenario perturbed``; the
results go to ``out/onpolicy/<name>.json``. Nothing here needs torch.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

import pushpy
from pushpy import laps


def collect(
    pusher: str, slider: str, plant: str, scenario: str, *, model: str | None = None, laps_n: float | None = None,
    stride: int = 25, mujoco: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:  # fmt: skip
    """Closed-loop states of the learned controller: every ``stride``-th step in contact
    (times, measured states, disturbance estimates)."""
    cfg = laps.LapsConfig(pusher=pusher, slider=slider, controller="learned", model=model, scenario=scenario,
                          plant=plant, laps=laps_n, progress=False, mcap=False, mujoco=mujoco)  # fmt: skip
    r = laps.resolve(cfg)
    sim = laps.simulate(r)
    tr = sim.trace()
    x = np.asarray(tr["x_meas"], dtype=float)
    ok = (np.asarray(tr["phase"]) == 0) & np.isfinite(x).all(axis=1)
    idx = np.flatnonzero(ok)[::stride]
    return {
        "t": np.asarray(tr["t"], dtype=float)[idx],
        "x": x[idx],
        "d": np.asarray(tr["disturbance"], dtype=float)[idx],
        "model": np.array(r.model),
    }


def evaluate(model: str, pusher: str, slider: str, states: dict[str, np.ndarray]) -> dict[str, Any]:
    """Accuracy and regret of ``model`` on ``states`` (see the module docs)."""
    obj = pushpy.make_pusher(pusher, slider)
    track = pushpy.Track.eight()
    hyb = pushpy.HybridMpc(obj, track)
    t, x, d = states["t"], states["x"], states["d"]
    lab0 = hyb.label_batch(t, x)
    labd = hyb.label_batch(t, x, disturbances=d)
    lm = pushpy.LearnedMpc(model, obj, track)
    pred = np.array([[int(c) for c in lm.predict(float(ti), xi)] for ti, xi in zip(t, x, strict=False)], dtype=np.uint8)
    mpc = pushpy.Mpc(obj, track)
    ok = (labd["labels"][:, 0] != 255) & (lab0["labels"][:, 0] != 255)
    regrets, infeasible = [], 0
    for i in np.flatnonzero(ok):
        res = mpc.solve_qp(float(t[i]), x[i], "".join(str(int(m)) for m in pred[i]), disturbance=d[i])
        if not np.isfinite(res["objective"]):
            infeasible += 1
            continue
        ref = float(labd["objective"][i])
        regrets.append((res["objective"] - ref) / max(abs(ref), 1e-12))
    reg = np.asarray(regrets) if regrets else np.zeros(1)
    l0, ld = lab0["labels"][ok], labd["labels"][ok]
    p = pred[ok]
    return {
        "n": int(ok.sum()),
        "first_segment_accuracy": float((p[:, 0] == ld[:, 0]).mean()),
        "schedule_accuracy": float((p == ld).all(axis=1).mean()),
        "first_segment_accuracy_vs_d0_labels": float((p[:, 0] == l0[:, 0]).mean()),
        "regret_median": float(np.median(reg)),
        "regret_p95": float(np.percentile(reg, 95)),
        "regret_max": float(reg.max()),
        "regret_infeasible": infeasible,
        "d_changes_first_segment": float((l0[:, 0] != ld[:, 0]).mean()),
        "d_changes_schedule": float((l0 != ld).any(axis=1).mean()),
        "sticking_first_segment": float((ld[:, 0] == 0).mean()),
        "d_abs_mean": [float(v) for v in np.abs(d[ok]).mean(axis=0)],
    }


def run(
    pusher: str, slider: str, plant: str, scenario: str, *, model: str | None = None, laps_n: float | None = None,
    stride: int = 25, out: str | os.PathLike[str] = "out/onpolicy",
) -> dict[str, Any]:  # fmt: skip
    """Collects, evaluates and writes ``<out>/<name>.json`` atomically; returns the result."""
    states = collect(pusher, slider, plant, scenario, model=model, laps_n=laps_n, stride=stride)
    model_path = str(states["model"])
    res = {"pusher": pusher, "slider": slider, "plant": plant, "scenario": scenario, "model": model_path,
           "stride": stride, **evaluate(model_path, pusher, slider, states)}  # fmt: skip
    name = f"{pusher}{'' if slider == 'square' else '-' + slider}-{plant}-{scenario}"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{name}.json.tmp"
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    os.replace(tmp, out / f"{name}.json")
    return res


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown summary of :func:`run` results."""
    lines = [
        "| pusher | plant | scenario | states | first seg. acc. | schedule acc. | regret median / p95 | "
        "d changes 1st seg. / schedule |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        name = r["pusher"] if r["slider"] == "square" else f"{r['pusher']} ({r['slider']})"
        lines.append(
            f"| {name} | {r['plant']} | {r['scenario']} | {r['n']} | {100 * r['first_segment_accuracy']:.1f} % "
            f"| {100 * r['schedule_accuracy']:.1f} % | {100 * r['regret_median']:.2f} / {100 * r['regret_p95']:.2f} % "
            f"| {100 * r['d_changes_first_segment']:.1f} / {100 * r['d_changes_schedule']:.1f} % |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m trainer.onpolicy", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pusher", choices=["point", "line"], default="point")
    ap.add_argument("--slider", choices=["square", "disk"], default="square")
    ap.add_argument("--plant", choices=["builtin", "mujoco"], default="builtin")
    ap.add_argument("--scenario", choices=["nominal", "perturbed"], default="nominal")
    ap.add_argument("--model", default=None)
    ap.add_argument("--laps", type=float, default=None, help="default: 2 nominal, 1 perturbed")
    ap.add_argument("--stride", type=int, default=25)
    ap.add_argument("--out", default="out/onpolicy")
    a = ap.parse_args(argv)
    n = a.laps if a.laps is not None else (1.0 if a.scenario == "perturbed" else 2.0)
    res = run(a.pusher, a.slider, a.plant, a.scenario, model=a.model, laps_n=n, stride=a.stride, out=a.out)
    print(table([res]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
