"""Sliders and pushers by name, as the command line and the dataset take them."""

from __future__ import annotations

from pushpy._native import LinePusher, PointPusher, Slider

#: The named sliders: the paper's square (model §1) and disk (model §11), and the T of
#: Push-T (model §14), a polygon pushed on a face (0 by default).
SLIDERS = ("square", "disk", "tee")


def make_slider(name: str = "square", face: int | None = None) -> Slider:
    """The paper's square (model §1) or disk (model §11), or the tee (model §14) pushed on
    ``face`` (default 0, the bar's long edge). Only a polygon takes a face."""
    if name == "tee":
        return Slider.tee(0 if face is None else int(face))
    if face is not None:
        raise ValueError(f"the {name} has one pushed face; only a polygon slider (tee, an outline file) takes a face")
    if name == "square":
        return Slider.square()
    if name == "disk":
        return Slider.disk()
    raise ValueError(f"unknown slider {name!r}: use one of {', '.join(SLIDERS)}")


def make_pusher(kind: str = "point", slider: str = "square", **params: float) -> PointPusher | LinePusher:
    """The paper's ``kind`` pusher (``"point"`` or ``"line"``) on the named slider; ``params``
    override the pusher's (``mu_p``, ``line_width``, ``radius``). The disk takes the point
    pusher only."""
    s = make_slider(slider)
    if kind == "point":
        return PointPusher(slider=s, **params)
    if kind == "line":
        if slider == "disk":
            raise ValueError("the line pusher needs a flat face: use a square or a polygon")
        return LinePusher(slider=s, **params)
    raise ValueError(f"unknown pusher {kind!r}: use 'point' or 'line'")


def slider_name(slider: Slider) -> str:
    """The name a slider's shipped models go by (``Slider.model_name``): ``square``, ``disk``,
    ``tee-face<k>`` for the T of model §14 on face ``k``, ``polygon`` for any other outline
    (none is shipped)."""
    return slider.model_name


def mirror_symmetric(slider: Slider) -> bool:
    """Whether the dataset's and the classifier's mirror symmetry (model §7: the world
    mirrored about the path's tangent) holds: the slider is its own mirror image about the line
    through its centre along the pushed face's normal, the face mapped onto itself. The square,
    the disk and the tee on face 0 are; the tee on a stem's side (faces 3, 5) is not."""
    return bool(slider.mirror_symmetric)
