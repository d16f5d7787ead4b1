"""Offscreen video of a MuJoCo run, piped to ffmpeg."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pushpy._extras import MissingExtraError, ffmpeg_exe, require


class VideoRecorder:
    """Renders frames offscreen and pipes them to ffmpeg; the file appears atomically."""

    def __init__(self, plant: Any, path: Path, *, fps: int, speedup: float, size: tuple[int, int]) -> None:
        mujoco = require("mujoco", "mujoco", "the MuJoCo video")

        exe = ffmpeg_exe()
        if exe is None:
            raise MissingExtraError(
                "--video needs ffmpeg: the 'mujoco' extra brings one (pip install 'pushpy[mujoco]'), "
                "or apt-get install ffmpeg"
            )
        if not (fps > 0 and speedup > 0):
            raise ValueError("fps and speedup must be > 0")
        self.path = path
        self.interval = speedup / fps
        self.next_t = 0.0
        self.w, self.h = size
        self.renderer = mujoco.Renderer(plant.model, self.h, self.w)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 0.55
        self.camera.elevation = -60.0
        self.camera.azimuth = 90.0
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mp4", dir=path.parent)
        os.close(fd)
        self.tmp = Path(tmp)
        self.proc = subprocess.Popen(
            [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.w}x{self.h}", "-r",
             str(fps), "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart",
             str(self.tmp)],
            stdin=subprocess.PIPE,
        )  # fmt: skip
        self.frames = 0

    def maybe_capture(self, plant: Any) -> None:
        if plant.time + 1e-9 < self.next_t:
            return
        self.next_t += self.interval
        sx, sy, _ = plant.slider_pose()
        self.camera.lookat[:] = (sx, sy, 0.0)
        self.renderer.update_scene(plant.data, self.camera)
        frame = self.renderer.render()
        assert self.proc.stdin is not None
        self.proc.stdin.write(np.ascontiguousarray(frame).tobytes())
        self.frames += 1

    def abort(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.renderer.close()
        self.tmp.unlink(missing_ok=True)

    def finish(self) -> Path:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        code = self.proc.wait()
        self.renderer.close()
        if code != 0 or self.frames == 0:
            self.tmp.unlink(missing_ok=True)
            raise RuntimeError(f"ffmpeg failed (exit {code}, {self.frames} frames)")
        os.chmod(self.tmp, 0o644)
        os.replace(self.tmp, self.path)
        return self.path
