"""Figures: track overlays, errors over time, mode timelines, histograms.

matplotlib runs headless (Agg); every function writes one PNG atomically and returns its path.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig: plt.Figure, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, dpi=130, bbox_inches="tight", format="png")
    plt.close(fig)
    os.replace(tmp, path)
    return path


def slider_outline(pose: Sequence[float] | np.ndarray, a: float, b: float) -> np.ndarray:
    """Corners (5 x 2, closed) of the slider rectangle at world pose ``[x, y, theta]``."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    corners = np.array([[-a / 2, -b / 2], [a / 2, -b / 2], [a / 2, b / 2], [-a / 2, b / 2], [-a / 2, -b / 2]])
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def track_overlay(
    path: str | os.PathLike[str],
    desired: np.ndarray,
    actual: np.ndarray,
    *,
    title: str,
    slider_size: tuple[float, float] = (0.09, 0.09),
    pusher: np.ndarray | None = None,
    snapshots: int = 12,
    outline: np.ndarray | None = None,
) -> Path:
    """Desired vs actual slider path (rows ``[x, y, theta, ...]``), with slider outlines: the
    rectangle ``slider_size``, or ``outline`` (``(k, 2)`` body-frame points, e.g.
    ``Slider.outline()`` of a disk)."""
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(desired[:, 0], desired[:, 1], "k--", lw=1.2, label="desired")
    ax.plot(actual[:, 0], actual[:, 1], "C0", lw=1.0, label="actual")
    if pusher is not None:
        ax.plot(pusher[:, 0], pusher[:, 1], "C3", lw=0.6, alpha=0.6, label="pusher")
    idx = np.linspace(0, len(actual) - 1, snapshots).astype(int)
    for i in idx:
        if outline is None:
            o = slider_outline(actual[i, :3], *slider_size)
        else:
            x, y, th = actual[i, :3]
            c, s = np.cos(th), np.sin(th)
            pts = np.vstack([outline, outline[:1]])
            o = pts @ np.array([[c, s], [-s, c]]) + [x, y]
            # A mark from the centre to the nominal contact point shows the disk's turn.
            ax.plot([x, x - c * outline[:, 0].max()], [y, y - s * outline[:, 0].max()], "C0", lw=0.6, alpha=0.5)
        ax.plot(o[:, 0], o[:, 1], "C0", lw=0.6, alpha=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def error_vs_time(
    path: str | os.PathLike[str],
    t: np.ndarray,
    pos_err: np.ndarray,
    ang_err: np.ndarray,
    *,
    title: str,
    pushes: Sequence[float] = (),
) -> Path:
    """Position error [mm] and orientation error [deg] over time."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a1.plot(t, 1e3 * pos_err, "C0", lw=0.8)
    a1.set_ylabel("position error [mm]")
    a1.set_yscale("log")
    a2.plot(t, np.degrees(ang_err), "C1", lw=0.8)
    a2.set_ylabel("orientation error [deg]")
    a2.set_xlabel("t [s]")
    for tp in pushes:
        for a in (a1, a2):
            a.axvline(tp, color="C3", lw=0.8, ls=":")
    a1.set_title(title)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return _save(fig, path)


def mode_timeline(path: str | os.PathLike[str], t: np.ndarray, modes: np.ndarray, *, title: str) -> Path:
    """First-segment mode (0 stick, 1 slide left, 2 slide right) over time."""
    fig, ax = plt.subplots(figsize=(8, 2.2))
    ax.step(t, modes, where="post", lw=0.8)
    ax.set_yticks([0, 1, 2], ["stick", "slide L", "slide R"])
    ax.set_xlabel("t [s]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def histogram(path: str | os.PathLike[str], values_us: np.ndarray, *, title: str, xlabel: str) -> Path:
    """Histogram (log-count) of per-step compute times in microseconds."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.hist(values_us, bins=80, color="C2")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def bars(path: str | os.PathLike[str], labels: Sequence[str], values: Sequence[float], *, title: str, ylabel: str) -> Path:
    """A bar chart (e.g. per-segment accuracy)."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(labels, values, color="C0")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_ylim(0, 1.0 if max(values, default=0) <= 1.0 else None)
    for i, v in enumerate(values):
        ax.text(i, v, f"{v:.3f}", ha="center", va="bottom", fontsize=8)
    return _save(fig, path)


def mode_maps(
    path: str | os.PathLike[str],
    ex_mm: np.ndarray,
    ey_mm: np.ndarray,
    exact: np.ndarray,
    learned: np.ndarray | None,
    *,
    title: str,
) -> Path:
    """First-segment mode over an error grid: exact search and (if given) the classifier."""
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["#4c72b0", "#dd8452", "#55a868"])
    panels = [("exact search (MIQP)", exact)] + ([("classifier", learned)] if learned is not None else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.6), squeeze=False)
    for i, (ax, (name, grid)) in enumerate(zip(axes[0], panels, strict=True)):
        im = ax.pcolormesh(ex_mm, ey_mm, grid, cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
        ax.set_title(name)
        ax.set_xlabel("e_x [mm]")
        if i == 0:  # the panels share their axes; a second label would overlap the first panel
            ax.set_ylabel("e_y [mm]")
        ax.set_aspect("equal")
    cb = fig.colorbar(im, ax=axes[0].tolist(), ticks=[0, 1, 2])
    cb.ax.set_yticklabels(["stick", "slide left", "slide right"])
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def coverage_over_time(path: str | os.PathLike[str], coverage: Sequence[Sequence[float]], success: Sequence[bool], *,
                       period: float, steps: int, threshold: float, title: str) -> Path:  # fmt: skip
    """Goal coverage over episode time: every episode (thin; blue success, red failure), the
    median over episodes (an ended episode holds its last value) and the fraction succeeded."""
    fig, ax = plt.subplots(figsize=(7, 4))
    grid = np.full((len(coverage), steps), np.nan)
    for i, (cov, ok) in enumerate(zip(coverage, success, strict=True)):
        c = np.asarray(cov, dtype=float)[:steps]
        grid[i, : len(c)] = c
        if len(c):
            grid[i, len(c) :] = c[-1]
        ax.plot(period * np.arange(1, len(c) + 1), c, lw=0.4, alpha=0.25, color="tab:blue" if ok else "tab:red")
    t = period * np.arange(1, steps + 1)
    if len(coverage):
        ax.plot(t, np.nanmedian(grid, axis=0), color="k", lw=1.8, label="median over episodes")
        ax.plot(t, np.mean(grid > threshold, axis=0), color="tab:green", lw=1.5, label="fraction succeeded")
    ax.axhline(threshold, color="grey", ls="--", lw=0.8)
    ax.set_xlabel("episode time [s]")
    ax.set_ylabel("coverage of the goal")
    ax.set_ylim(0, 1.02)
    ax.set_xlim(0, period * steps)
    ax.legend(loc="lower right")
    ax.set_title(title)
    return _save(fig, path)
