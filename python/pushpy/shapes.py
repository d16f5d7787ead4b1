"""Polygon sliders from outline files, and what pushpy can run on them (``pushpy shape``).

An outline file (JSON, or TOML with Python 3.11+) describes one flat object (model §14)::

    {
      "vertices": [[-0.06, 0.0], [0.06, 0.0], [0.06, 0.03], [-0.06, 0.03]],
      "mass": 0.5,
      "mu_g": 0.35,
      "face": 0
    }

* ``vertices``: a simple polygon, counter-clockwise, in metres; or ``pieces``: convex
  counter-clockwise polygons whose union is the outline (the T is two rectangles);
* ``centre_of_mass`` (optional): in the vertices' frame; default the area centroid (uniform
  density); it must lie inside the outline;
* ``mass`` [kg], ``mu_g`` (slider-table friction), ``gravity``, ``pressure_scale``: as for
  :class:`pushpy.Slider` (the paper's square's values by default);
* ``c`` (optional): the limit surface's length ``m_max / f_max`` [m], replacing the
  uniform-pressure integral over the outline (a measured object, a known pressure);
* ``face`` (optional, default 0): the pushed face, the edge from vertex ``face`` to
  ``face + 1`` of the outline's own vertices (collinear vertices merged; ``pushpy shape``
  lists them).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pushpy._native import LinePusher, PointPusher, SettingsError, Slider

#: The keys an outline file may hold.
OUTLINE_KEYS = ("vertices", "pieces", "centre_of_mass", "mass", "mu_g", "gravity", "pressure_scale", "c", "face")


def read(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The document of an outline file (JSON, or TOML by its ``.toml`` suffix)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise OSError(f"outline file {p}: {e.strerror or e}") from None
    if p.suffix.lower() == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            raise SettingsError(f"outline file {p}: TOML needs Python 3.11 or later; give JSON") from None
        try:
            doc: Any = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SettingsError(f"outline file {p}: invalid TOML ({e})") from None
    else:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise SettingsError(f"outline file {p}: invalid JSON ({e})") from None
    if not isinstance(doc, dict):
        raise SettingsError(f"outline file {p}: expected an object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - set(OUTLINE_KEYS))
    if unknown:
        raise SettingsError(f"outline file {p}: unknown keys {unknown} (known: {', '.join(OUTLINE_KEYS)})")
    return doc


def from_document(doc: dict[str, Any], face: int | None = None, *, where: str = "outline") -> Slider:
    """The polygon slider of an outline document (module docs); ``face`` overrides the
    document's."""
    kw = {k: doc[k] for k in ("mass", "mu_g", "gravity", "pressure_scale", "c") if k in doc}
    f = int(doc.get("face", 0)) if face is None else int(face)
    try:
        return Slider.polygon(doc.get("vertices"), pieces=doc.get("pieces"), face=f,
                              centre_of_mass=doc.get("centre_of_mass"), **kw)  # fmt: skip
    except (SettingsError, TypeError, ValueError) as e:
        raise SettingsError(f"{where}: {e}") from None


def load(path: str | os.PathLike[str], face: int | None = None) -> Slider:
    """The polygon slider of an outline file (module docs), pushed on ``face`` (default: the
    file's, else 0)."""
    return from_document(read(path), face, where=f"outline file {path}")


def slider_of(name_or_path: str, face: int | None = None) -> Slider:
    """A slider by name (``square``, ``disk``, ``tee``) or from an outline file."""
    from pushpy.sliders import SLIDERS, make_slider

    if name_or_path in SLIDERS:
        return make_slider(name_or_path, face)
    if Path(name_or_path).suffix.lower() in (".json", ".toml") or Path(name_or_path).exists():
        return load(name_or_path, face)
    raise ValueError(f"unknown slider {name_or_path!r}: use one of {', '.join(SLIDERS)} or an outline file (.json, .toml)")


def describe(slider: Slider, *, pusher_radius: float = 0.0, line_width: float = 0.03) -> dict[str, Any]:
    """What pushpy knows and can run for a slider: its outline, limit surface, every face
    (length, the point pusher's reach, whether the line pusher's bar fits) and the
    controllers that run now. The exact search (``miqp``) and the baselines (``fom``,
    ``stick``) run on any face a pusher reaches; ``learned`` needs a trained model (shipped,
    or ``pushpy train --shape``)."""
    from pushpy import shipped
    from pushpy.sliders import slider_name

    if slider.shape != "polygon":
        raise SettingsError("describe() takes a polygon slider (Slider.polygon, Slider.tee, an outline file)")
    faces = []
    for f in slider.faces(pusher_radius):
        row = {k: f[k] for k in ("index", "length", "normal", "p_min", "p_max", "reachable")}
        point: dict[str, Any] | None = None
        line: dict[str, Any] | None = None
        for cls, key in ((PointPusher, "point"), (LinePusher, "line")):
            kw: dict[str, float] = {"radius": pusher_radius}
            if cls is LinePusher:
                kw["line_width"] = line_width
            try:
                m = cls(slider.with_face(int(f["index"])), **kw)
            except SettingsError as e:
                reason = str(e)
                if key == "point":
                    point = {"ok": False, "why": reason}
                else:
                    line = {"ok": False, "why": reason}
                continue
            entry: dict[str, Any] = {"ok": True, "p_max": m.p_max, "model": _shipped(shipped, key, m.slider, slider_name)}
            if key == "point":
                point = entry
            else:
                line = entry
        row["point"], row["line"] = point, line
        faces.append(row)
    vertices = slider.vertices
    assert vertices is not None  # a polygon
    return {
        "vertices": vertices.tolist(),
        "pieces": len(slider.pieces),
        "area_m2": slider.area,
        "mass_kg": float(slider.params["mass"]),
        "mu_g": float(slider.params["mu_g"]),
        "c_m": slider.c,
        "f_max_N": slider.f_max,
        "m_max_Nm": slider.m_max,
        "face": slider.face,
        "faces": faces,
        "runs_now": ["miqp", "fom", "stick"],
    }


def _shipped(shipped: Any, pusher: str, slider: Slider, slider_name: Any) -> str | None:
    path = shipped.model_path(pusher, slider_name(slider))
    return str(path) if path.is_file() else None


def report(d: dict[str, Any]) -> str:
    """A human-readable table of :func:`describe`'s result."""
    lines = [
        f"outline: {len(d['vertices'])} vertices, {d['pieces']} convex piece(s), area {1e4 * d['area_m2']:.2f} cm², "
        f"mass {d['mass_kg']:g} kg, mu_g {d['mu_g']:g}",
        f"limit surface: c = {1e3 * d['c_m']:.2f} mm, f_max = {d['f_max_N']:.3f} N, m_max = {1e3 * d['m_max_Nm']:.2f} N mm",
        "",
        f"{'face':>4} {'length':>9} {'normal':>16} {'point: |p| <=':>14} {'line pusher':>12}  learned model",
    ]
    for f in d["faces"]:
        n = f"({f['normal'][0] + 0.0:+.2f}, {f['normal'][1] + 0.0:+.2f})"
        pt, ln = f["point"], f["line"]
        p = f"{1e3 * pt['p_max']:.1f} mm" if pt["ok"] else "unreachable"
        li = "fits" if ln["ok"] else "too short"
        models = [f"{k}: {Path(e['model']).name}" for k, e in (("point", pt), ("line", ln)) if e["ok"] and e["model"]]
        mark = "*" if f["index"] == d["face"] else " "
        lines.append(f"{f['index']:>3}{mark} {1e3 * f['length']:>6.1f} mm {n:>16} {p:>14} {li:>12}  "
                     f"{', '.join(models) if models else '-'}")  # fmt: skip
    lines += [
        "",
        "runs now on every reachable face: the exact search (--controller miqp) and the baselines (fom, stick)",
        "learned modes: a shipped model where listed, else `pushpy train --shape FILE --face K` (dataset + training)",
    ]
    return "\n".join(lines)
