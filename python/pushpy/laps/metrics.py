"""Run metrics (model §9): pure functions of ``Sim.trace()``, and their Markdown table."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: Recovery: the position error must be back under this and stay so for RECOVERY_HOLD.
RECOVERY_THRESHOLD = 0.005
RECOVERY_HOLD = 0.5


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles in [-π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def errors(trace: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Per-row position error ``|(x, y) - (x*, y*)|`` [m] and wrapped orientation error [rad]."""
    x, xs = np.asarray(trace["x"]), np.asarray(trace["x_star"])
    return np.hypot(x[:, 0] - xs[:, 0], x[:, 1] - xs[:, 1]), wrap_angle(x[:, 2] - xs[:, 2])


def recovery_times(
    t: np.ndarray, pos_err: np.ndarray, push_rows: Sequence[int], *, threshold: float = RECOVERY_THRESHOLD,
    hold: float = RECOVERY_HOLD,
) -> list[float | None]:  # fmt: skip
    """Time from each push until the position error is under ``threshold`` and stays so for
    ``hold`` (or until the next push, if sooner); ``None`` if that is never observed."""
    n = len(t)
    bad = pos_err >= threshold
    # next_bad[i]: the first row >= i whose error is over the threshold (n if none).
    idx = np.where(bad, np.arange(n), n)
    next_bad = np.minimum.accumulate(idx[::-1])[::-1] if n else idx
    rows = sorted(int(r) for r in push_rows)
    out: list[float | None] = []
    for j, r in enumerate(rows):
        stop = rows[j + 1] if j + 1 < len(rows) else n  # rows of this push's interval: [r, stop)
        t_stop = t[stop] if stop < n else math.inf
        found = None
        i = r
        while i < stop:
            if bad[i]:
                i = int(np.argmax(~bad[i:stop])) + i if (~bad[i:stop]).any() else stop
                continue
            t_end = min(t[i] + hold, t_stop)
            end = int(np.searchsorted(t, t_end - 1e-12, side="left"))  # rows [i, end) must be good
            observed = t_end <= t[-1] + 1e-12 or t_stop < math.inf
            if next_bad[i] >= min(end, stop) and observed:
                found = float(t[i] - t[r])
                break
            i = int(next_bad[i])
        out.append(found)
    return out


def metrics(trace: Mapping[str, Any], period: float) -> dict[str, Any]:
    """Run metrics (model §9), a pure function of ``Sim.trace()`` and the lap period [s].

    Position and orientation errors are taken over the last lap; a run shorter than a lap
    uses its last quarter instead, and ``window`` says which.
    """
    t = np.asarray(trace["t"], dtype=float)
    n = len(t)
    if n == 0:
        raise ValueError("empty trace")
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    duration = n * dt if n > 1 else 0.0
    pos, ang = errors(trace)
    if duration >= period - 1e-9:
        window, start = "last lap", duration - period
    else:
        window, start = "last quarter of the run (shorter than a lap)", 0.75 * duration
    w = t >= start - 1e-9
    ct = np.asarray(trace["compute_time"], dtype=float)
    p50, p99, cmax = (float(v) for v in np.percentile(ct, [50, 99, 100]))
    fb = np.asarray(trace["fallback"])
    contact = np.asarray(trace["contact"])
    first = np.asarray(trace["schedule"])[:, 0]
    first = first[first != 255]
    push_rows = [int(r) for r in trace["push_rows"]]
    return {
        "window": window,
        "window_start_s": float(start),
        "position_error_rms_m": float(np.sqrt(np.mean(pos[w] ** 2))),
        "position_error_max_m": float(pos[w].max()),
        "position_error_mean_m": float(pos[w].mean()),
        "orientation_error_rms_rad": float(np.sqrt(np.mean(ang[w] ** 2))),
        "orientation_error_max_rad": float(np.abs(ang[w]).max()),
        "final_position_error_m": float(pos[-1]),
        "push_times_s": [float(t[r]) for r in push_rows],
        "recovery_times_s": recovery_times(t, pos, push_rows),
        "compute_time_p50_ms": 1e3 * p50,
        "compute_time_p99_ms": 1e3 * p99,
        "compute_time_max_ms": 1e3 * cmax,
        "bandwidth_hz": 1.0 / p99 if p99 > 0 else None,
        "fallback_family": int(np.sum(fb == 1)),
        "fallback_safe_stop": int(np.sum(fb == 2)),
        "stick_share": float(np.mean(contact == 0)),
        "separated_share": float(np.mean(contact == -1)),
        "approach_steps": int(np.sum(np.asarray(trace["phase"]) == 1)) if "phase" in trace else 0,
        "limited_share": float(np.mean(np.asarray(trace["limited"]) > 0)) if "limited" in trace else 0.0,
        "mode_switches": int(np.count_nonzero(np.diff(first))) if len(first) > 1 else 0,
        "deadline_misses": int(np.sum(np.asarray(trace["deadline"]) == 1)) if "deadline" in trace else 0,
        "steps_skipped_busy": int(np.sum(np.asarray(trace["deadline"]) == 2)) if "deadline" in trace else 0,
        "frame_age_mean_ms": _frame_age_ms(trace, t),
        **_search_metrics(trace),
        "steps": n,
        "duration_s": float(duration),
    }


def _search_metrics(trace: Mapping[str, Any]) -> dict[str, Any]:
    """The exact search's certificates: share of its steps proven optimal, largest gap."""
    if "certified" not in trace:
        return {"search_steps": 0, "certified_share": None, "search_gap_max": None}
    cert = np.asarray(trace["certified"])
    searched = cert != 255
    gaps = np.asarray(trace["search_gap"], dtype=float)[searched]
    return {
        "search_steps": int(searched.sum()),
        "certified_share": float(np.mean(cert[searched] == 1)) if searched.any() else None,
        "search_gap_max": float(gaps.max()) if len(gaps) else None,
    }


def _frame_age_ms(trace: Mapping[str, Any], t: np.ndarray) -> float | None:
    """Mean age of the frame the controller had [ms] (model §13), ``None`` without one."""
    if "frame_time" not in trace:
        return None
    age = t - np.asarray(trace["frame_time"], dtype=float)
    age = age[np.isfinite(age)]
    return float(1e3 * age.mean()) if len(age) else None


def metrics_table(m: Mapping[str, Any], *, title: str | None = None) -> str:
    """The metrics as a Markdown table."""

    def ms(v: float) -> str:
        return f"{v:.3f}"

    rec = ", ".join("never" if r is None else f"{r:.2f}" for r in m["recovery_times_s"]) or "no pushes"
    cmax = f"{m['compute_time_max_ms']:.3f}"
    rows = [
        ("window", f"{m['window']} (from {m['window_start_s']:.1f} s)"),
        ("position error RMS [mm]", ms(1e3 * m["position_error_rms_m"])),
        ("position error mean [mm]", ms(1e3 * m["position_error_mean_m"])),
        ("position error max [mm]", ms(1e3 * m["position_error_max_m"])),
        ("orientation error RMS [deg]", ms(math.degrees(m["orientation_error_rms_rad"]))),
        ("final position error [mm]", ms(1e3 * m["final_position_error_m"])),
        ("recovery after pushes [s]", rec),
        ("compute p50 / p99 / max [ms]", f"{m['compute_time_p50_ms']:.3f} / {m['compute_time_p99_ms']:.3f} / {cmax}"),
        ("bandwidth 1/p99 [Hz]", f"{m['bandwidth_hz']:.0f}"),
        ("fallbacks: family / safe stop", f"{m['fallback_family']} / {m['fallback_safe_stop']}"),
        ("steps sticking", f"{100 * m['stick_share']:.1f} %"),
        ("steps separated", f"{100 * m['separated_share']:.1f} %"),
        (
            "steps approaching / commands limited",
            f"{m.get('approach_steps', 0)} / {100 * m.get('limited_share', 0.0):.1f} %",
        ),
        ("mode switches (first segment)", str(m["mode_switches"])),
        (
            "exact search: certified / largest gap",
            "-"
            if not m.get("search_steps")
            else f"{100 * m['certified_share']:.1f} % of {m['search_steps']} / {m['search_gap_max']:.2e}",
        ),
        (
            "deadline misses / steps skipped busy",
            f"{m.get('deadline_misses', 0)} / {m.get('steps_skipped_busy', 0)}",
        ),
        ("steps / simulated time", f"{m['steps']} / {m['duration_s']:.1f} s"),
    ]
    if m.get("model_mismatch"):
        rows.append(("model mismatch (allowed)", "; ".join(m["model_mismatch"])))
    lines = [f"### {title}", ""] if title else []
    lines += ["| metric | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines) + "\n"
