"""The shipped models: package data in ``pushpy/models/`` (``pushpy train --out`` layout),
so an installed ``pushpy`` finds them from any folder. An explicit path always wins over
these defaults (``--model``, ``model=``)."""

from __future__ import annotations

from pathlib import Path

#: The folder of the shipped weights, reports and accuracy plots.
MODELS_DIR = Path(__file__).resolve().parent / "models"


def model_stem(pusher: str, slider: str = "square") -> str:
    """The file stem of a pusher and slider's model: ``point``, ``line``, ``point-disk``."""
    return pusher if slider == "square" else f"{pusher}-{slider}"


def model_path(pusher: str, slider: str = "square") -> Path:
    """The shipped weights of a pusher and slider (the file may be missing for a combination
    that was never trained)."""
    return MODELS_DIR / f"{model_stem(pusher, slider)}.safetensors"
