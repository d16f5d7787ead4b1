"""What a run writes: ``metrics.json``, ``metrics.md``, four PNGs and ``run.mcap``, built in a
staging directory and moved into place file by file; reports of batches of runs."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pushpy import Sim, write_mcap
from pushpy._files import write_atomic
from pushpy.laps.config import Resolved, pusher_model
from pushpy.laps.metrics import errors, metrics_table


def write_text(path: Path, text: str) -> Path:
    """Writes ``text`` to ``path`` atomically (a temporary beside it, then ``os.replace``)."""
    return write_atomic(path, text)


def write_report(out_dir: Path, name: str, doc: Mapping[str, Any], table: str) -> dict[str, Path]:
    """Writes ``<name>.json`` and ``<name>.md`` (the table) into ``out_dir``, each atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return {
        "json": write_text(out_dir / f"{name}.json", json.dumps(doc, indent=2) + "\n"),
        "md": write_text(out_dir / f"{name}.md", table),
    }


def plant_note(doc: Mapping[str, Any]) -> str:
    """`` on mujoco`` for a report title (nothing for the built-in plant)."""
    plant = doc.get("plant", "builtin")
    return "" if plant == "builtin" else f" on {plant}"


def mpc_note(doc: Mapping[str, Any]) -> str:
    """The MPC overrides of a report title (nothing for the defaults)."""
    mpc = doc.get("mpc")
    return ", MPC settings " + json.dumps(mpc, separators=(",", ":")) if mpc else ""


def run_title(r: Resolved) -> str:
    """The title of a run's table and plots: pusher, slider, controller, rate, scenario, plant."""
    plant = "" if r.plant == "builtin" else f" on {r.plant}"
    shape = "" if r.slider == "square" else f" ({Path(r.slider).stem}" + ("" if r.face is None else f", face {r.face}") + ")"
    return f"{r.pusher} pusher{shape}, {r.controller} @ {r.rate:g} Hz, {r.scenario}{plant}{mpc_note({'mpc': r.mpc})}"


def write_outputs(r: Resolved, sim: Sim, trace: Mapping[str, Any], m: Mapping[str, Any]) -> dict[str, Path]:
    """Writes every output into ``r.out``: built in a staging directory, then moved into place."""
    from pushpy import plots  # matplotlib only when something is drawn

    r.out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=r.out))
    try:
        doc = {"config": r.as_json(), "metrics": dict(m)}
        names = [
            write_text(stage / "metrics.json", json.dumps(doc, indent=2) + "\n").name,
            write_text(stage / "metrics.md", metrics_table(m, title=run_title(r))).name,
        ]
        t = np.asarray(trace["t"])
        pos, ang = errors(trace)
        title = run_title(r)
        outline = pusher_model(r.pusher, r.slider, face=r.face).slider.outline(64)
        plural = "" if r.laps == 1 else "s"
        names.append(
            plots.track_overlay(
                stage / "track.png", np.asarray(trace["x_star"]), np.asarray(trace["x"]),
                pusher=np.asarray(trace["pusher"]), title=f"{title}: {m['steps']} steps, {r.laps:.3g} lap{plural}",
                outline=None if r.slider == "square" else np.asarray(outline),
            ).name
        )  # fmt: skip
        names.append(plots.error_vs_time(stage / "error.png", t, pos, ang, title=title, pushes=m["push_times_s"]).name)
        first = np.asarray(trace["schedule"])[:, 0].astype(float)
        first[first == 255] = np.nan  # safe stop: no schedule
        names.append(plots.mode_timeline(stage / "modes.png", t, first, title=f"{title}: first-segment mode").name)
        names.append(
            plots.histogram(
                stage / "compute.png",
                1e6 * np.asarray(trace["compute_time"]),
                title=f"{title}: compute time",
                xlabel="compute time per control step [µs]",
            ).name
        )
        if r.mcap:
            write_mcap(stage / "run.mcap", sim, scenario=r.scenario)
            names.append("run.mcap")
        paths = {}
        for name in names:
            os.replace(stage / name, r.out / name)
            paths[name] = r.out / name
        return paths
    finally:
        shutil.rmtree(stage, ignore_errors=True)
