"""Sliders and pushers by name, as the command line and the dataset take them."""

from __future__ import annotations

from pushpy._native import LinePusher, PointPusher, Slider

SLIDERS = ("square", "disk")


def make_slider(name: str = "square") -> Slider:
    """The paper's square (model §1) or disk (model §11)."""
    if name == "square":
        return Slider.square()
    if name == "disk":
        return Slider.disk()
    raise ValueError(f"unknown slider {name!r}: use one of {', '.join(SLIDERS)}")


def make_pusher(kind: str = "point", slider: str = "square", **params: float) -> PointPusher | LinePusher:
    """The paper's ``kind`` pusher (``"point"`` or ``"line"``) on the named slider; ``params``
    override the pusher's (``mu_p``, ``line_width``). The disk takes the point pusher only."""
    s = make_slider(slider)
    if kind == "point":
        return PointPusher(slider=s, **params)
    if kind == "line":
        if slider != "square":
            raise ValueError("the line pusher needs a flat face: use slider='square'")
        return LinePusher(slider=s, **params)
    raise ValueError(f"unknown pusher {kind!r}: use 'point' or 'line'")


def slider_name(slider: Slider) -> str:
    """``"square"`` or ``"disk"`` for a slider of the paper's shapes (by shape)."""
    return "disk" if slider.shape == "disk" else "square"
