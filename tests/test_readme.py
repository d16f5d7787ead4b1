"""The README runs: every Python block of README.md, and the docs' quickstart blocks, executed
as a reader would paste them (with the few names they leave to the reader filled in); every
``pushpy ...`` line of the README's shell blocks parses with the CLI's own parser.

Left out, and why: the docs' 7-lap ``laps.run(... plant="mujoco")`` blocks (the same call
as the README's, 7 laps on MuJoCo: ``tests/test_mujoco.py`` runs that path on short laps)
and docs/node.md's robot loop (``while True`` around the reader's own mocap and arm).
"""

from __future__ import annotations

import math
import re
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pushpy
from pushpy import cli

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)

#: (file, index of the Python block in that file): the docs' quickstarts that run here.
DOC_BLOCKS = [
    ("docs/robot.md", 0), ("docs/robot.md", 1), ("docs/exact-search.md", 0), ("docs/datasets.md", 0),
    ("docs/experiments.md", 1), ("docs/shapes.md", 0), ("docs/goals.md", 0),
    ("docs/goals.md", 1),
]  # fmt: skip


def blocks(path: str, lang: str) -> list[str]:
    return [code for kind, code in FENCE.findall((ROOT / path).read_text()) if kind == lang]


def reader_names() -> dict[str, Any]:
    """What the blocks leave to the reader: a time, a state and the poses a robot measures
    (the slider at the 8-track's start, the point pusher touching its face), a track."""
    track = pushpy.Track.eight()
    x = np.asarray(track.nominal(0.0, pushpy.PointPusher())[0], dtype=float)
    theta = float(x[2])
    back = -0.045
    pusher = (x[0] + back * math.cos(theta) - x[3] * math.sin(theta),
              x[1] + back * math.sin(theta) + x[3] * math.cos(theta), theta)  # fmt: skip
    from pushpy import shipped

    return {"pushpy": pushpy, "np": np, "track": track, "t": 0.0, "x": x, "slider_pose": (x[0], x[1], theta),
            "pusher_pose": pusher, "model_path": shipped.model_path("point")}  # fmt: skip


@pytest.mark.parametrize("index", range(len(blocks("README.md", "python"))))
def test_readme_python_block_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # the blocks that write results write them here
    code = blocks("README.md", "python")[index]
    exec(compile(code, f"README.md python block {index}", "exec"), reader_names())


@pytest.mark.parametrize(("path", "index"), DOC_BLOCKS)
def test_docs_quickstart_runs(path: str, index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = blocks(path, "python")[index]
    exec(compile(code, f"{path} python block {index}", "exec"), reader_names())


def test_readme_has_python_blocks_and_no_link_outside_the_repository() -> None:
    text = (ROOT / "README.md").read_text()
    assert len(blocks("README.md", "python")) >= 3
    for target in re.findall(r"\]\(([^)#]+)", text):
        if not target.startswith(("http://", "https://")):
            assert (ROOT / target).exists(), f"README links {target}, which is not in the repository"
            assert (ROOT / target).resolve().is_relative_to(ROOT), target


def test_readme_cli_lines_parse() -> None:
    lines = [ln.split("#")[0].strip() for code in blocks("README.md", "bash") for ln in code.splitlines()]
    commands = [shlex.split(ln.split("&&")[-1].rstrip(" &")) for ln in lines if re.match(r"^(make node && )?pushpy ", ln)]
    assert len(commands) >= 5, commands
    parser = cli.build_parser()
    for argv in commands:
        args = parser.parse_args(argv[1:])  # exits (SystemExit) on an unknown flag or value
        assert callable(args.func), argv
