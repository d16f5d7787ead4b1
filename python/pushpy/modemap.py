"""The paper's "clusters" figure: the first-segment mode over a grid of body-frame errors.

At a time ``t`` on the track, states ``x = x*(t) ⊕ (e_x, e_y, e_theta, e_p)`` with
``e_theta = 5 deg`` and ``e_p = 0`` (model §7 body frame; on the disk ``e_phi = 0``) over a
grid of ``(e_x, e_y)``; the first segment's mode from the exact search and from the
classifier, side by side.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

import pushpy
from pushpy import plots

MODE_NAMES = ("stick", "slide left", "slide right")


def grid_states(pusher: Any, t: float, extent: float, n: int, etheta: float, ep: float) -> tuple[np.ndarray, np.ndarray]:
    """World states over an ``n x n`` grid of body-frame errors in ``[-extent, extent]^2``."""
    track = pushpy.Track.eight()
    xs, _ = track.nominal(t, pusher)
    ex, ey = np.meshgrid(np.linspace(-extent, extent, n), np.linspace(-extent, extent, n))
    c, s = np.cos(xs[2]), np.sin(xs[2])
    states = np.zeros((n * n, 4))
    states[:, 0] = xs[0] + c * ex.ravel() - s * ey.ravel()
    states[:, 1] = xs[1] + s * ex.ravel() + c * ey.ravel()
    states[:, 2] = np.angle(np.exp(1j * (xs[2] + etheta)))
    states[:, 3] = xs[3] + ep
    return np.stack([ex, ey]), states


def modemap(
    pusher: str,
    model_path: str | os.PathLike[str] | None,
    out: str | os.PathLike[str],
    *,
    t: float | None = None,
    extent: float = 0.03,
    n: int = 25,
    etheta_deg: float = 5.0,
    slider: str = "square",
) -> dict[str, Any]:
    """Computes both maps and writes ``modemap_<pusher>.png`` (``modemap_point-disk.png`` on
    the disk); returns agreement figures."""
    name = pusher if slider == "square" else f"{pusher}-{slider}"
    pusher_obj = pushpy.make_pusher(pusher, slider)
    track = pushpy.Track.eight()
    period = track.period
    assert period is not None  # the 8-track is periodic
    t = 0.75 * period if t is None else t
    (ex, ey), states = grid_states(pusher_obj, t, extent, n, np.radians(etheta_deg), 0.0)
    hyb = pushpy.HybridMpc(pusher_obj, track)
    ts = np.full(len(states), t)
    lab = hyb.label_batch(ts, states)
    exact = lab["labels"][:, 0].astype(float)
    exact[lab["labels"][:, 0] == 255] = np.nan
    learned = None
    if model_path is not None and Path(model_path).exists():
        lm = pushpy.LearnedMpc(str(model_path), pusher_obj, track)
        learned = np.array([int(lm.predict(t, x)[0]) for x in states], dtype=float)
    out = Path(out)
    path = plots.mode_maps(
        out / f"modemap_{name}.png",
        1e3 * ex,
        1e3 * ey,
        exact.reshape(n, n),
        None if learned is None else learned.reshape(n, n),
        title=f"{name} pusher, first-segment mode at t = {t:.2f} s, e_theta = {etheta_deg:g} deg, "
        + ("e_phi = 0" if slider == "disk" else "e_p = 0"),
    )
    res: dict[str, Any] = {"png": str(path), "t": t, "grid": n, "extent_m": extent}
    if learned is not None:
        ok = ~np.isnan(exact)
        res["agreement"] = float((learned[ok] == exact[ok]).mean())
    return res
