"""Goal poses on pushpy's own plants (model §15): the built-in plant's contact log, face
changes, MuJoCo, bad settings."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pushpy import Plant, PointPusher, SettingsError
from pushpy.goal import GoalPusher, PushGeometry, face_changes
from pushpy.goal_bench import GoalBenchmark, benchmark, run_episode, slider_for


@pytest.mark.parametrize(("shape", "seed"), [("tee", 1), ("tee", 2), ("square", 1)])
def test_builtin_plant_reaches_the_goal_and_transits_touch_nothing(shape: str, seed: int) -> None:
    """Success inside 2 mm and 2 degrees with the finger stopped; the plant's contact log is
    empty on every transit step (past the step that leaves a face)."""
    rec = run_episode(seed, GoalBenchmark(plant="builtin", shape=shape))
    assert rec["success"], rec["cause"]
    assert rec["final_position_error"] <= 0.002 and rec["final_angle_error"] <= math.radians(2)
    tr = rec["trace"]
    phases, contact = tr["phase"], tr["contact"]
    touched = [k for k in range(1, len(phases)) if phases[k] == "transit" and phases[k - 1] == "transit" and contact[k]]
    assert touched == [], touched
    assert any(contact) and face_changes(phases) >= 1  # these seeds change faces


def test_an_upside_down_start_needs_face_changes() -> None:
    """The T at the goal's place turned by pi, friction 0.3 at the finger: done through at
    least two changes of face."""
    slider = slider_for("tee")
    plant = Plant([0.0, 0.0, math.pi, 0.0], PointPusher(slider=slider, mu_p=0.3))
    geom = PushGeometry(np.asarray(slider.vertices), (0.0, 0.0), slider.c, 0.0, mu=0.3)
    pusher = GoalPusher(geom, (0.0, 0.0, 0.0), 0.05, tolerance=0.0004)
    phases = []
    for _ in range(1200):
        ref = pusher.step(plant.slider_pose, plant.pusher_pose[:2])
        phases.append(ref.phase)
        if ref.phase == "done":
            break
        v = (ref.position - plant.pusher_pose[:2]) / 0.05
        plant.step([v[0], v[1], 0.0], 0.05)
    assert phases[-1] == "done"
    pose = plant.slider_pose
    assert math.hypot(pose[0], pose[1]) < 0.002 and abs(math.remainder(pose[2], 2 * math.pi)) < math.radians(2)
    assert face_changes(phases) >= 2


def test_mujoco_reaches_the_goal() -> None:
    rec = run_episode(0, GoalBenchmark(plant="mujoco", shape="tee"))
    assert rec["success"], (rec["cause"], rec["final_position_error"], rec["final_angle_error"])


def test_benchmark_writes_its_table(tmp_path: Path) -> None:
    rep = benchmark([GoalBenchmark(plant="builtin", shape="square")], 2, out=tmp_path, workers=1, progress=False)
    s = rep["tasks"][0]["summary"]
    assert s["episodes"] == 2 and s["success_rate"] == 1.0
    assert "| builtin | square | 2 | 100.0 %" in (tmp_path / "goal.md").read_text()
    assert (tmp_path / "goal.json").stat().st_size > 0


def test_bad_tasks_are_refused() -> None:
    with pytest.raises(SettingsError, match="plant"):
        run_episode(0, GoalBenchmark(plant="gazebo"))
    with pytest.raises(SettingsError, match="shape"):
        run_episode(0, GoalBenchmark(shape="star"))
    with pytest.raises(SettingsError, match="e_pos"):
        run_episode(0, GoalBenchmark(e_pos=-1.0))
    with pytest.raises(SettingsError, match="unknown key"):
        run_episode(0, GoalBenchmark(planner={"speed": 1.0}))
    with pytest.raises(SettingsError, match="noise"):
        run_episode(0, GoalBenchmark(noise=(-0.001, 0.0)))
    with pytest.raises(SettingsError, match="episodes"):
        benchmark([GoalBenchmark()], 0)
    with pytest.raises(SettingsError, match="push tracker"):
        run_episode(0, GoalBenchmark(push_tracker="pid"))
    with pytest.raises(SettingsError, match="backend='rust'"):
        run_episode(0, GoalBenchmark(push_tracker="mpc", backend="python"))
    with pytest.raises(SettingsError, match="backend='rust'"):
        run_episode(0, GoalBenchmark(driver="robot", backend="python"))
    with pytest.raises(SettingsError, match="driver"):
        run_episode(0, GoalBenchmark(driver="ros"))


@pytest.mark.parametrize(("shape", "seed"), [("tee", 3), ("square", 2)])  # seeds with pushes inside the cone
def test_pushes_tracked_by_the_mpc_reach_the_goal(shape: str, seed: int) -> None:
    """``push_tracker="mpc"``: the robot layer's sticking MPC drives the pushes it can; the
    episode succeeds and its transits touch nothing, as with the planner's reference."""
    rec = run_episode(seed, GoalBenchmark(plant="builtin", shape=shape, push_tracker="mpc"))
    assert rec["success"], rec["cause"]
    tr = rec["trace"]
    phases, contact = tr["phase"], tr["contact"]
    touched = [k for k in range(1, len(phases)) if phases[k] == "transit" and phases[k - 1] == "transit" and contact[k]]
    assert touched == [], touched
    assert sum(tr["mpc"]) > 0, "the MPC drove no step"
