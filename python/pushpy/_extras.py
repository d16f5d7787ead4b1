"""Optional dependencies: a missing one fails with a message naming the extra that installs it."""

from __future__ import annotations

import importlib
import shutil
from types import ModuleType

from pushpy._native import PushError


class MissingExtraError(PushError):
    """An optional package is not installed; the message names the ``pushpy[extra]`` to install."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Imports ``module`` or raises :class:`MissingExtraError`, e.g. ``require("mujoco", "mujoco",
    "the MuJoCo plant")``: "the MuJoCo plant needs the 'mujoco' extra: pip install 'pushpy[mujoco]'"."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        if e.name is not None and e.name != module and not module.startswith(e.name + "."):
            raise  # the package is there but one of its own imports failed: not a missing extra
        msg = f"{what} needs the {extra!r} extra (no module named {module!r}): pip install 'pushpy[{extra}]'"
        raise MissingExtraError(msg) from None


def ffmpeg_exe() -> str | None:
    """An ffmpeg binary: imageio-ffmpeg's (the 'mujoco' extra), else the system's, else None."""
    try:
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:  # noqa: BLE001 - any failure means "not available"
        return shutil.which("ffmpeg")
