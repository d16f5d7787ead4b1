"""Batches of runs: every controller on one scenario (:func:`compare`) and the mismatch sweep
(:func:`sweep`), each with its report."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pushpy.laps.config import CONTROLLERS, PLANTS, PUSHERS, SCENARIOS, SLIDERS, LapsConfig
from pushpy.laps.outputs import mpc_note, plant_note, write_report
from pushpy.laps.resolve import check_choice, check_number, resolve
from pushpy.laps.runner import run

#: The paper's bandwidths [Hz] (learned modes, MIQP).
PAPER_BANDWIDTH = {"point": {"learned": 250.0, "miqp-plain": 20.0}, "line": {"learned": 200.0, "miqp-plain": 15.0}}
#: The compared controllers: (label, controller, search); the exact search twice, real time
#: (warm, budgeted, at the learned rate) and the paper's (plain, at the MIQP rate).
COMPARED = (("learned", "learned", "realtime"), ("miqp", "miqp", "realtime"), ("miqp-plain", "miqp", "plain"),
            ("fom", "fom", "realtime"), ("stick", "stick", "realtime"))  # fmt: skip


def compare(
    pusher: str, scenario: str, *, laps: float | None = None, out: str | os.PathLike[str] | None = None,
    model: str | None = None, miqp_rate: float = 20.0, rate: float = 250.0, progress: bool = True,
    mpc: Mapping[str, Any] | None = None, plant: str = "builtin", mujoco: Mapping[str, Any] | None = None,
    robot: Mapping[str, Any] | None = None, slider: str = "square", allow_model_mismatch: bool = False,
    sensing: str | Mapping[str, Any] | None = None, compute_charge: str | float | None = "measured",
    estimator: bool | Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Path]]:  # fmt: skip
    """Runs every controller (:data:`COMPARED`) on one scenario, with compute charged (the
    measured time by default, so a row says whether its controller is real time); writes
    ``compare.json``, ``compare.md`` and a subdirectory of outputs per controller (without
    MCAP). Learned is skipped, with a note, when its weights file is missing."""
    pusher = check_choice("pusher", pusher, PUSHERS)
    scenario = check_choice("scenario", scenario, SCENARIOS)
    plant = check_choice("plant", plant, PLANTS)
    slider = check_choice("slider", slider, SLIDERS)
    suffix = "" if plant == "builtin" else f"-{plant}"
    shape = "" if slider == "square" else f"-{slider}"
    out_dir = Path(out) if out is not None else Path("out") / f"compare-{pusher}{shape}-{scenario}{suffix}"
    results: dict[str, Any] = {}
    notes: list[str] = []
    for label, ctrl, search in COMPARED:
        cfg = LapsConfig(pusher=pusher, controller=ctrl, model=model, laps=laps, scenario=scenario,
                         rate=miqp_rate if search == "plain" else rate, out=str(out_dir / label), mcap=False,
                         progress=progress, mpc=mpc, plant=plant, mujoco=mujoco, robot=robot,
                         slider=slider, allow_model_mismatch=allow_model_mismatch, sensing=sensing,
                         compute_charge=compute_charge, search=search, estimator=estimator)  # fmt: skip
        try:
            r = resolve(cfg)
        except FileNotFoundError as e:
            if ctrl == "fom" or ctrl == "stick":
                raise
            notes.append(f"{label} skipped: {e}")
            continue
        _, m, _ = run(r)
        results[label] = {"rate_hz": r.rate, "metrics": m}
        if m["compute_time_p99_ms"] > 1e3 / r.rate:
            notes.append(
                f"{label}: p99 compute {m['compute_time_p99_ms']:.1f} ms exceeds its {1e3 / r.rate:.1f} ms period, "
                "so this rate is not real time on this machine"
            )
    doc = {"pusher": pusher, "slider": slider, "scenario": scenario, "plant": plant,
           "paper_bandwidth_hz": PAPER_BANDWIDTH[pusher],
           "notes": notes, "mpc": dict(mpc) if mpc else None, "mujoco": dict(mujoco) if mujoco else None,
           "sensing": sensing, "compute_charge": compute_charge,
           "robot": dict(robot) if robot else None, "controllers": results}  # fmt: skip
    return doc, write_report(out_dir, "compare", doc, compare_table(doc))


def _share(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def compare_table(doc: Mapping[str, Any]) -> str:
    """The comparison as Markdown."""
    paper = doc["paper_bandwidth_hz"]
    first = next(iter(doc["controllers"].values()), None)
    window = first["metrics"]["window"] if first else "-"
    lines = [
        f"### {doc['pusher']} pusher, {doc['scenario']} scenario{plant_note(doc)} (errors over the {window}){mpc_note(doc)}",
        "",
        "| controller | rate [Hz] | mean [mm] | RMS [mm] | max [mm] | θ RMS [deg] | p50 / p99 compute [ms] "
        "| deadline misses | certified | paper bandwidth [Hz] | family / safe stop | recovery [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ctrl, res in doc["controllers"].items():
        m = res["metrics"]
        rec = ", ".join("never" if v is None else f"{v:.2f}" for v in m["recovery_times_s"]) or "-"
        p = paper.get(ctrl)
        lines.append(
            f"| {ctrl} | {res['rate_hz']:g} | {1e3 * m['position_error_mean_m']:.3f} "
            f"| {1e3 * m['position_error_rms_m']:.3f} "
            f"| {1e3 * m['position_error_max_m']:.3f} | {math.degrees(m['orientation_error_rms_rad']):.3f} "
            f"| {m['compute_time_p50_ms']:.3f} / {m['compute_time_p99_ms']:.3f} "
            f"| {m.get('deadline_misses', 0)} ({100 * m.get('deadline_misses', 0) / max(m['steps'], 1):.2f} %) "
            f"| {_share(m.get('certified_share'))} "
            f"| {'-' if p is None else f'{p:g}'} "
            f"| {m['fallback_family']} / {m['fallback_safe_stop']} | {rec} |"
        )
    lines.append("")
    lines.append(
        "Paper (Hogan, Romo Grau, Rodriguez, ICRA 2018): learned modes 250 Hz vs MIQP 20 Hz (point pusher), "
        "200 Hz vs 15 Hz (line pusher)."
    )
    charge = doc.get("compute_charge")
    lines.append(f"Compute charged: {'no' if charge is None else charge}.")
    lines += [f"\nNote: {n}" for n in doc["notes"]]
    return "\n".join(lines) + "\n"


#: The mismatch sweep of the issue's protocol: one plant or sensing change per row, applied
#: to the nominal start (label, config overrides).
SWEEP_CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("nominal plant", {}),
    ("plant mu_p 0.2", {"plant_mu_p": 0.2}),
    ("plant mu_p 0.4", {"plant_mu_p": 0.4}),
    ("plant c x0.9", {"plant_c": 0.9}),
    ("plant c x1.1", {"plant_c": 1.1}),
    ("pose noise 1 mm", {"noise": 0.001}),
    ("latency 1 period", {"latency_periods": 1.0}),
    ("sensing realistic", {"sensing": "realistic"}),
    ("sensing noisy", {"sensing": "noisy"}),
)
#: A sweep row passes when its last-lap mean error stays under this [m] and no safe stop.
SWEEP_TRACKING_LIMIT = 0.005


def sweep(
    pusher: str, controller: str = "learned", *, laps: float = 2.0, rate: float | None = None,
    model: str | None = None, out: str | os.PathLike[str] | None = None, progress: bool = True,
    mpc: Mapping[str, Any] | None = None, plant: str = "builtin", mujoco: Mapping[str, Any] | None = None,
    robot: Mapping[str, Any] | None = None, slider: str = "square", allow_model_mismatch: bool = False,
    sensing: str | Mapping[str, Any] | None = None, compute_charge: str | float | None = None,
    estimator: bool | Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Path]]:  # fmt: skip
    """Runs the mismatch sweep (:data:`SWEEP_CASES`) for one pusher and controller; writes
    ``sweep.json``, ``sweep.md`` and a subdirectory of outputs per case (without MCAP). On
    MuJoCo the ``c`` cases scale the support ring's radius (a pressure mismatch)."""
    pusher = check_choice("pusher", pusher, PUSHERS)
    controller = check_choice("controller", controller, CONTROLLERS)
    plant = check_choice("plant", plant, PLANTS)
    laps = check_number("laps", laps, positive=True)
    slider = check_choice("slider", slider, SLIDERS)
    suffix = "" if plant == "builtin" else f"-{plant}"
    shape = "" if slider == "square" else f"-{slider}"
    out_dir = Path(out) if out is not None else Path("out") / f"sweep-{pusher}{shape}-{controller}{suffix}"
    rows: list[dict[str, Any]] = []
    for i, (label, overrides) in enumerate(SWEEP_CASES):
        if plant == "mujoco":
            label = label.replace("plant c x", "support ring x")
        cfg = LapsConfig(pusher=pusher, controller=controller, model=model, laps=laps, rate=rate, scenario="nominal",
                         out=str(out_dir / f"case{i}"), mcap=False, progress=progress, mpc=mpc, plant=plant,
                         mujoco=mujoco, robot=robot, slider=slider, allow_model_mismatch=allow_model_mismatch,
                         **{"sensing": sensing, "compute_charge": compute_charge, "estimator": estimator,
                            **overrides})  # fmt: skip
        r = resolve(cfg)
        _, m, _ = run(r)
        tracking = m["position_error_mean_m"] <= SWEEP_TRACKING_LIMIT and m["fallback_safe_stop"] == 0
        rows.append({"case": label, "overrides": overrides, "rate_hz": r.rate, "tracking": tracking, "metrics": m})
    doc = {"pusher": pusher, "slider": slider, "controller": controller, "plant": plant, "laps": laps,
           "limit_m": SWEEP_TRACKING_LIMIT,
           "mpc": dict(mpc) if mpc else None, "mujoco": dict(mujoco) if mujoco else None,
           "robot": dict(robot) if robot else None, "sensing": sensing, "compute_charge": compute_charge,
           "rows": rows}  # fmt: skip
    return doc, write_report(out_dir, "sweep", doc, sweep_table(doc))


def sweep_table(doc: Mapping[str, Any]) -> str:
    """The sweep as Markdown."""
    lines = [
        f"### {doc['pusher']} pusher, {doc['controller']}{plant_note(doc)}: mismatch sweep ({doc['laps']:g} laps, "
        f"errors over the last lap){mpc_note(doc)}",
        "",
        "| case | mean [mm] | RMS [mm] | max [mm] | θ RMS [deg] | family / safe stop | tracking |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in doc["rows"]:
        m = row["metrics"]
        lines.append(
            f"| {row['case']} | {1e3 * m['position_error_mean_m']:.3f} | {1e3 * m['position_error_rms_m']:.3f} "
            f"| {1e3 * m['position_error_max_m']:.3f} | {math.degrees(m['orientation_error_rms_rad']):.3f} "
            f"| {m['fallback_family']} / {m['fallback_safe_stop']} | {'yes' if row['tracking'] else 'NO'} |"
        )
    lines.append("")
    lines.append(f"Tracking: last-lap mean position error <= {1e3 * doc['limit_m']:g} mm and no safe stop.")
    return "\n".join(lines) + "\n"
