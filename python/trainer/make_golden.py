"""Regenerates ``tests/fixtures/square_golden.json``: digests of deterministic square-slider
runs (every trace column except compute times), so that refactors which leave the maths
unchanged can be shown to leave the square's results bit for bit.

    .venv/bin/python -m trainer.make_golden
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import pushpy
from pushpy import shipped

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "tests" / "fixtures" / "square_golden.json"
SKIP = {"compute_time", "iterations"}


def cases() -> dict[str, dict]:
    """The runs: every controller kind, both pushers, a mismatched plant, pushes. The first
    ones run the observer (``estimator=False``; their digests go back to before the estimator
    existed), the ``-estimator`` ones the default for a camera (``MpcSettings::estimator_for_camera``)."""
    base = _observer_cases({"mu_p": 0.2})
    # The same runs, seen by a camera (the estimator's default): "name-estimator".
    cameras = {"point-learned": "realistic", "line-learned": "noisy", "point-miqp": "realistic"}
    return {
        **{name: {**c, "estimator": False} for name, c in base.items()},
        **{f"{name}-estimator": {**base[name], "sensing": cam} for name, cam in cameras.items()},
    }


def _observer_cases(mism: dict) -> dict[str, dict]:
    return {
        "point-learned": dict(
            controller="learned",
            pusher=pushpy.PointPusher(),
            model_path=shipped.model_path("point"),
            duration=3.0,
            pushes=[[1.0, 0.01, 0.0, 0.05]],
        ),
        "line-learned": dict(
            controller="learned",
            pusher=pushpy.LinePusher(),
            model_path=shipped.model_path("line"),
            duration=3.0,
            plant=pushpy.LinePusher(**mism),
        ),
        "point-fom-paper": dict(
            controller="fom",
            pusher=pushpy.PointPusher(),
            duration=2.0,
            mpc_settings={"paper": True},
            plant=pushpy.PointPusher(**mism),
        ),
        "line-stick": dict(controller="stick", pusher=pushpy.LinePusher(), duration=2.0),
        "point-miqp": dict(controller="miqp", pusher=pushpy.PointPusher(), duration=0.3, rate=20.0),
        "point-separated": dict(
            controller="learned",
            pusher=pushpy.PointPusher(),
            model_path=shipped.model_path("point"),
            duration=2.0,
            pusher_start_gap=0.02,
        ),
    }


def digest(case: dict) -> dict[str, str]:
    sim = pushpy.Sim(**case)
    sim.advance(case["duration"])
    out = {}
    for k, v in sorted(sim.trace().items()):
        if k in SKIP:
            continue
        a = np.ascontiguousarray(np.asarray(v))
        out[k] = hashlib.sha256(a.tobytes() + str(a.dtype).encode() + str(a.shape).encode()).hexdigest()[:16]
    return out


def main() -> int:
    res = {name: digest(c) for name, c in cases().items()}
    tmp = OUT.with_suffix(".tmp")
    tmp.write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    tmp.replace(OUT)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
