"""The settings labels are made with, as they travel from a dataset to a model.

A *label settings* document is ``{"mpc": .., "slider": .., "pusher": ..}``: the full
effective ``MpcSettings`` of the exact search, the ``SliderParams`` and the ``PusherParams``,
each the serde JSON of the Rust type (read back from the bindings, never typed out here,
so a field added in Rust travels without changes in this file). A dataset's manifest holds
one under ``"settings"``; ``pushpy train`` copies it into the model's metadata
(``trainer.export``); a learned controller compares it with its own
(``pushcore::provenance``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: Named settings for :func:`preset`.
PRESETS = ("paper", "default")
PARTS = ("mpc", "slider", "pusher")


def make_pusher(
    kind: str,
    slider: Mapping[str, Any] | None = None,
    pusher: Mapping[str, Any] | None = None,
    *,
    base_slider: str = "square",
) -> Any:
    """A ``PointPusher`` / ``LinePusher`` of ``kind`` on the named slider (``square``,
    ``disk``: ``pushpy.make_slider``) with ``slider`` overriding its ``SliderParams`` fields
    (a full recorded document replaces them all); ``pusher`` holds ``PusherParams`` fields (a
    ``kind`` entry, as in a recorded document, must equal ``kind``)."""
    import pushpy

    params = dict(pusher or {})
    named = params.pop("kind", kind)
    if named != kind:
        raise ValueError(f"pusher parameters are for a {named!r} pusher, not {kind!r}")
    cls = pushpy.PointPusher if kind == "point" else pushpy.LinePusher
    base = pushpy.make_slider(base_slider).params
    return cls(pushpy.Slider(**{**base, **dict(slider or {})}), **params)


def mpc_kwargs(mpc: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of ``Mpc`` / ``HybridMpc`` / ``LearnedMpc`` for an ``MpcSettings``
    document (its ``pusher`` is given by the pusher argument instead)."""
    return {k: v for k, v in mpc.items() if k != "pusher"}


def of(hybrid: Any, pusher: Any) -> dict[str, Any]:
    """The label settings of a ``HybridMpc`` built on ``pusher``."""
    return {"mpc": hybrid.settings, "slider": pusher.slider.params, "pusher": pusher.params}


def build(
    kind: str,
    mpc: Mapping[str, Any] | None = None,
    slider: Mapping[str, Any] | None = None,
    pusher: Mapping[str, Any] | None = None,
    *,
    base_slider: str = "square",
) -> dict[str, Any]:
    """The full label settings of a labeller of ``kind`` with these overrides (each a partial
    document; ``mpc`` may hold ``"paper": true``) on the named slider. Invalid values raise
    ``SettingsError``."""
    import pushpy

    p = make_pusher(kind, slider, pusher, base_slider=base_slider)
    return of(pushpy.Mpc(p, pushpy.Track.eight(), **dict(mpc or {})), p)


def preset(kind: str, name: str, slider: str = "square") -> dict[str, Any]:
    """``paper``: model §5-6 settings (offset-free off), the paper's pusher on the named
    paper slider (``square``, model §1, or ``disk``, model §11). ``default``: the project's
    default settings (``paper`` with the offset-free observer on)."""
    if name not in PRESETS:
        raise ValueError(f"unknown settings preset {name!r} (choose from {', '.join(PRESETS)})")
    return build(kind, {"paper": True} if name == "paper" else None, base_slider=slider)


def validate(doc: Any, kind: str) -> dict[str, Any]:
    """Checks a label settings document for a ``kind`` pusher through the bindings (each part
    must parse as and validate for its Rust type) and returns it in full, as the Rust types
    write it (missing fields filled in)."""
    if not isinstance(doc, Mapping) or set(doc) != set(PARTS) or not all(isinstance(doc[k], Mapping) for k in PARTS):
        raise ValueError(f"label settings must be an object with the objects {', '.join(PARTS)}, got {doc!r}")
    mpc = dict(doc["mpc"])
    if mpc.get("pusher", "point") != kind:
        raise ValueError(f"label settings: mpc.pusher is {mpc.get('pusher', 'point')!r}, the pusher is {kind!r}")
    return build(kind, mpc_kwargs(mpc), doc["slider"], doc["pusher"])


def differences(old: Any, new: Any, path: str = "") -> list[str]:
    """``path: old, now new`` for every leaf where two JSON documents differ (arrays of equal
    length element by element)."""
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        out = []
        for k in list(old) + [k for k in new if k not in old]:
            p = f"{path}.{k}" if path else str(k)
            if k not in old or k not in new:
                out.append(f"{p}: {_show(old, k)} in the manifest, {_show(new, k)} now")
            else:
                out += differences(old[k], new[k], p)
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for i, (a, b) in enumerate(zip(old, new, strict=False)) for d in differences(a, b, f"{path}[{i}]")]
    if old != new:
        return [f"{path}: {_json(old)} in the manifest, {_json(new)} now"]
    return []


def _show(d: Mapping[str, Any], k: str) -> str:
    return _json(d[k]) if k in d else "(absent)"


def _json(v: Any) -> str:
    import json

    text = json.dumps(v, sort_keys=True)
    return text if len(text) <= 80 else text[:76] + " ..."
