"""A goal pose behind ``Robot`` and ``Sim`` (model §15, docs/goals.md): ``Sim(task=goal)`` reaches
the goal on the built-in plant without touching the slider in transit, and ``Robot(task=goal)``
in a user's loop over the built-in ``Plant`` gives ``Sim``'s commands, as a track's controller
does (tests/test_contract.py)."""

from __future__ import annotations

import numpy as np
import pytest

import pushpy

RATE = 250.0
TRANSIT, PUSH, DONE = 7, 8, 9
SQUARE = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]]


def _pusher(slider: pushpy.Slider) -> pushpy.PointPusher:
    return pushpy.PointPusher(slider=slider, mu_p=0.3)


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize(
    ("slider", "goal", "start", "finger"),
    [
        (pushpy.Slider.tee(), (0.0, 0.0, 0.0), (0.08, -0.05, np.pi), None),  # touching face 0
        (pushpy.Slider.polygon(SQUARE), (0.05, 0.02, 0.3), (-0.08, 0.1, 0.3 + 3.0), (0.1, 0.2)),
    ],
    ids=["tee", "square"],
)
def test_sim_reaches_a_goal_through_face_changes_without_touching_in_transit(slider, goal, start, finger):
    task = pushpy.GoalTask(goal=goal, tolerance=(0.002, 0.035))
    sim = pushpy.Sim(pusher=_pusher(slider), task=task, start_pose=start, pusher_start=finger, duration=40.0)
    sim.advance(40.0)
    tr = sim.trace()
    k = tr["goal_reached"]
    assert k == len(tr["t"]) - 1, "the run ends at the goal"
    x = tr["x"][k]
    assert np.hypot(x[0] - goal[0], x[1] - goal[1]) <= 0.002 and abs(_wrap(x[2] - goal[2])) <= 0.035
    assert np.array_equal(tr["x_star"][k, :3], goal)
    ph, contact = tr["phase"], tr["contact"]
    assert set(ph.tolist()) == {TRANSIT, PUSH, DONE}
    changes = int(np.sum((ph[:-1] == PUSH) & (ph[1:] == TRANSIT)))
    assert changes >= 2, f"{changes} face changes"
    # Once a transit row is separated, the transit's later rows touch nothing.
    after = (ph[1:] == TRANSIT) & (ph[:-1] == TRANSIT) & (contact[:-1] == -1)
    assert not np.any(contact[1:][after] != -1)
    assert np.all(np.hypot(tr["command"][:, 0], tr["command"][:, 1]) <= 0.2 + 1e-12)


def test_robot_in_a_users_loop_gives_sims_commands():
    slider = pushpy.Slider.tee()
    pusher = _pusher(slider)
    task = {"goal": [0.0, 0.0, 0.0], "tolerance": [0.002, 0.035]}
    start = np.array([0.08, -0.05, np.pi, 0.0])
    plant = pushpy.Plant(start, pusher)
    finger = plant.pusher_pose[:2].copy()
    sim = pushpy.Sim(pusher=pusher, task=task, start_pose=start[:3], pusher_start=finger, duration=30.0, rate=RATE)
    sim.advance(30.0)
    tr = sim.trace()
    robot = pushpy.Robot("stick", pusher, task=task, rate=RATE)
    assert robot.task["goal"]["goal"] == [0.0, 0.0, 0.0]
    commands, phases = [], []
    for k in range(len(tr["t"])):
        out = robot.step(k / RATE, plant.slider_pose, plant.pusher_pose)
        commands.append(out.command)
        phases.append(out.phase)
        if out.goal["reached"]:
            break
        plant.step(out.command, 1 / RATE)
    assert len(commands) == len(tr["t"]), "the loop reaches the goal at Sim's row"
    err = np.abs(np.array(commands) - tr["command"]).max()
    assert err < 1e-9, f"the user's loop and Sim differ by {err}"
    assert phases[-1] == "done" and out.goal["error"][0] <= 0.002
    assert set(phases) == {"transit", "push", "done"}


def test_bad_goals_are_refused_and_a_nan_measurement_holds_then_stops():
    tee = _pusher(pushpy.Slider.tee())
    ws = (-0.2, -0.2, 0.2, 0.2)
    for goal in [(0.5, 0.0, 0.0), (-0.18, 0.0, 0.0)]:  # outside; the T's bar through the wall
        with pytest.raises(pushpy.SettingsError, match="outside the workspace"):
            pushpy.Robot("stick", tee, task=pushpy.GoalTask(goal=goal, workspace=ws))
    with pytest.raises(pushpy.SettingsError, match="gaol"):
        pushpy.Robot("stick", tee, task={"gaol": [0, 0, 0]})
    with pytest.raises(pushpy.SettingsError, match="polygon"):
        pushpy.Sim(task={"goal": [0, 0, 0]}, start_pose=(0.1, 0, 0))
    robot = pushpy.Robot("stick", tee, task={"goal": [0.1, 0.0, 0.0]})
    out = robot.step(0.0, (0.0, 0.0, 0.0), (-0.2, 0.1, 0.0))
    assert out.phase == "transit" and out.goal["planned"] and out.goal["plan"] is not None
    assert len(out.goal["path"]) >= 2
    out = robot.step(0.004, (np.nan, 0.0, 0.0), (-0.2, 0.1, 0.0))
    assert out.phase == "bad_measurement" and out.goal is None and np.linalg.norm(out.command) > 0
    for k in range(50):
        out = robot.step(0.008 + k / RATE, (np.nan, 0.0, 0.0), (-0.2, 0.1, 0.0))
    assert np.linalg.norm(out.command) == 0.0
