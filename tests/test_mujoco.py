"""MuJoCo as a plant (model §10) and the robot layer (model §12): calibration of the scene,
short closed loops on both pushers, the approach, limits, bad settings, video."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

import pushpy
from pushpy import laps, shipped
from pushpy import mujoco_plant as mp

MODELS = {k: shipped.model_path(k) for k in ("point", "line")}
SLIDER = pushpy.Slider()


# ---------------------------------------------------------------------------------------
# Calibration: measured on the scene, compared with model §1


@pytest.mark.parametrize("direction", [0.0, math.pi / 4, 2.0])
def test_breakaway_force_is_f_max(direction):
    ratio = mp.breakaway("force", direction=direction)
    assert abs(ratio - 1.0) <= 0.05, f"breakaway force {ratio:.4f} f_max at {direction} rad"


def test_breakaway_moment_is_m_max_and_follows_the_ring():
    assert abs(mp.breakaway("moment") - 1.0) <= 0.05
    # A ring 10 % wider carries 10 % more moment: the pressure mismatch knob works.
    assert abs(mp.breakaway("moment", settings={"ring_scale": 1.1}) - 1.1) <= 0.05
    assert abs(mp.breakaway("moment", settings={"ring_scale": 0.9}) - 0.9) <= 0.05


def test_no_static_creep_under_half_f_max():
    assert mp.creep(0.5) < 1e-6
    # And it does slide above f_max (the measurement can fail).
    assert mp.creep(1.1, seconds=0.3) > 1e-3


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_servo_lag_on_a_straight_push(pusher):
    free = mp.servo_lag(pusher, push=False)
    assert abs(free["lag_m"]) < 1e-4 and free["velocity_error_mps"] < 1e-4
    loaded = mp.servo_lag(pusher, speed=0.05)
    # The servo holds the pushing force with a position lag F / kp (kp = m omega_n^2) and
    # tracks the velocity within 5 %; the slider is really being pushed (~f_max).
    kp = 0.1 * 150.0**2
    assert loaded["normal_force_n"] == pytest.approx(SLIDER.f_max, rel=0.15)
    assert loaded["lag_m"] == pytest.approx(loaded["normal_force_n"] / kp, rel=0.2)
    assert loaded["velocity_error_mps"] < 0.05 * 0.05
    assert loaded["penetration_m"] < 1.5e-3


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_p_and_gap_from_mujoco_state_match_the_geometry(pusher):
    robot = pushpy.Robot("fom", pusher, robot_settings={"tip_radius": 0.005})
    for p, gap, theta in [(0.01, 0.0, 0.3), (-0.02, 0.004, -1.0), (0.0, 0.02, 2.5)]:
        s_pose, p_pose = mp.start_poses(pusher, (0.1, -0.2, theta, p), gap=gap, tip_radius=0.005)
        plant = mp.MujocoPlant(pusher, s_pose, p_pose)
        p_true, gap_true = plant.geometry()
        assert p_true == pytest.approx(p, abs=2e-4)
        assert gap_true == pytest.approx(gap, abs=2e-4)
        slider, pusher_pose = plant.measure()
        out = robot.step(0.0, slider, pusher_pose)
        assert out["p"] == pytest.approx(p_true, abs=1e-9)
        assert out["gap"] == pytest.approx(min(plant.gaps()), abs=1e-9)
        robot.reset()


# ---------------------------------------------------------------------------------------
# Settings


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"ring_radius": -0.01}, "ring_radius"),
        ({"ring_scale": 1.5}, "inside the slider"),
        ({"ring_sclae": 1.0}, "unknown mujoco setting"),
        ({"servo_omega": 900.0}, "stability bound"),
        ({"servo_omega": 150.0, "timestep": 0.005}, "stability bound"),
        ({"pusher_mass": 0.0}, "pusher_mass"),
        ({"mu_p": float("nan")}, "mu_p"),
    ],
)
def test_bad_mujoco_settings_are_refused_before_the_run(settings, match, tmp_path):
    cfg = laps.LapsConfig(pusher="point", controller="fom", plant="mujoco", duration=1.0, mujoco=settings,
                          out=str(tmp_path / "out"), progress=False)  # fmt: skip
    with pytest.raises(pushpy.SettingsError, match=match):
        laps.resolve(cfg)
    assert not (tmp_path / "out").exists()


def test_builtin_plant_refuses_mujoco_only_options(tmp_path):
    with pytest.raises(ValueError, match="--plant mujoco"):
        laps.resolve(laps.LapsConfig(pusher="point", mujoco={"ring_scale": 1.0}, out=str(tmp_path)))


def test_bad_robot_settings_are_refused():
    with pytest.raises(pushpy.SettingsError, match="speed_limit"):
        pushpy.Robot("fom", "point", robot_settings={"speed_limit": -1.0})
    with pytest.raises(pushpy.SettingsError):
        pushpy.Robot("fom", "point", robot_settings={"sped_limit": 0.1})


# ---------------------------------------------------------------------------------------
# The robot layer: measurements never raise


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_any_finite_measurement_gives_a_command(pusher):
    robot = pushpy.Robot("fom", pusher)
    slider = np.array([0.0, 0.0, 0.3])
    c, s = math.cos(0.3), math.sin(0.3)

    def world(bx, by):
        return np.array([c * bx - s * by, s * bx + c * by, 0.3])

    cases = {
        "off the face": world(-0.046, 0.08),
        "behind the slider": world(0.09, 0.0),
        "far away": np.array([3.0, -4.0, 1.0]),
        "beside": world(0.0, -0.07),
        "inside": world(-0.01, 0.0),
    }
    for name, pose in cases.items():
        robot.reset()
        out = robot.step(1.0, slider, pose)
        assert out["phase"] == "approach", name
        assert np.all(np.isfinite(out["command"])), name
        assert np.hypot(*out["command"][:2]) <= 0.2 + 1e-12
    # A state off the face is an approach too, not an InputError.
    out = robot.step_state(1.0, np.array([0.0, 0.0, 0.0, 0.2]))
    assert out["phase"] == "approach"
    # NaN: the last command is held, then ramped down; nothing raises.
    out = robot.step(1.0, np.array([np.nan, 0.0, 0.0]), slider)
    assert out["phase"] == "bad_measurement"
    with pytest.raises(pushpy.InputError, match="shape"):
        robot.step(1.0, np.zeros(2), slider)


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_a_run_that_starts_separated_reaches_contact_and_tracks(pusher):
    sim = pushpy.Sim("fom", pusher, duration=6.0, rate=50.0, pusher_start_gap=0.02, start_offset=(0, 0.005, 0.0, 0))
    sim.advance(6.0)
    tr = sim.trace()
    phase = np.asarray(tr["phase"])
    assert phase[0] == 1, "the run must start approaching"
    first_contact = int(np.argmax(phase == 0))
    assert 0 < first_contact < 100, f"contact after {first_contact} steps"
    assert np.all(phase[first_contact + 5 :] == 0)
    pos, _ = laps.errors(tr)
    assert pos[-1] < 0.004
    assert np.all(np.asarray(tr["fallback"]) != 2)


def test_limits_hold_on_every_command_of_a_large_start_offset():
    accel, speed, rate = 2.0, 0.2, 250.0
    sim = pushpy.Sim("fom", "line", duration=3.0, rate=rate, start_offset=(0.0, 0.05, 0.4, 0.0), pusher_start_gap=0.03,
                     robot_settings={"accel_limit": accel, "speed_limit": speed, "turn_rate_limit": 0.5})  # fmt: skip
    sim.advance(3.0)
    tr = sim.trace()
    cmd = np.asarray(tr["command"])
    assert np.all(np.hypot(cmd[:, 0], cmd[:, 1]) <= speed + 1e-12)
    dv = np.hypot(*np.diff(np.vstack([np.zeros(3), cmd])[:, :2], axis=0).T)
    assert np.all(dv <= accel / rate * (1 + 1e-9))
    assert np.all(np.abs(cmd[:, 2]) <= 0.5 + 1e-12)
    assert np.any(np.asarray(tr["limited"]) > 0), "a limit must have acted (the test can fail)"


# ---------------------------------------------------------------------------------------
# Closed loop on MuJoCo


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_short_mujoco_closed_loop_tracks(pusher, tmp_path):
    model = MODELS[pusher]
    assert model.is_file(), f"{model} is shipped with the repository"
    cfg = laps.LapsConfig(pusher=pusher, controller="learned", model=str(model), plant="mujoco", duration=10.0,
                          out=str(tmp_path / "out"), progress=False)  # fmt: skip
    trace, m, paths = laps.run(cfg)
    phase = np.asarray(trace["phase"])
    assert phase[0] == 1 and np.any(phase == 0), "starts 2 cm away, approaches, makes contact"
    pos, _ = laps.errors(trace)
    assert m["fallback_safe_stop"] == 0
    assert pos[-1] < 0.006, f"error after 10 s {1e3 * pos[-1]:.2f} mm"
    assert m["separated_share"] < 0.1
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert doc["config"]["plant"] == "mujoco"
    with open(paths["run.mcap"], "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["pushpy"]["plant"] == "mujoco"


def test_trace_format_is_the_same_on_both_plants():
    a = pushpy.Sim("fom", "point", duration=0.2, rate=50.0)
    a.advance(1.0)
    r = laps.resolve(laps.LapsConfig(pusher="point", controller="fom", plant="mujoco", duration=0.2, rate=50.0,
                                     out="unused", progress=False))  # fmt: skip
    b, engine = laps.make_sim(r)
    b.advance(1.0)
    ta, tb = a.trace(), b.trace()
    assert set(ta) == set(tb)
    for k in ta:
        if k != "push_rows":
            assert np.asarray(ta[k]).shape == np.asarray(tb[k]).shape, k
    assert a.plant_name == "builtin" and b.plant_name == "mujoco"


def test_pushes_on_mujoco_move_the_slider_not_the_pusher():
    s_pose, p_pose = mp.start_poses("point", (0.0, 0.0, 0.0, 0.0), gap=0.0)
    plant = mp.MujocoPlant("point", s_pose, p_pose)
    before_s, before_p, _ = plant.truth()
    plant.push(0.0, 0.015, 0.1)
    after_s, after_p, gap = plant.truth()
    assert after_s[1] - before_s[1] == pytest.approx(0.015, abs=1e-6)
    assert after_s[2] - before_s[2] == pytest.approx(0.1, abs=1e-6)
    np.testing.assert_allclose(after_p, before_p)
    assert gap >= -1e-9, "a push that would penetrate is resolved away from the pusher"


def test_video_of_a_mujoco_run(tmp_path):
    # In a child process: Mesa's EGL (llvmpipe) loaded into this one makes a later torch
    # training segfault (both bring their own LLVM).
    video = tmp_path / "run.mp4"
    argv = ["laps", "--plant", "mujoco", "--controller", "fom", "--duration", "0.5", "--rate", "50",
            "--video", str(video), "--out", str(tmp_path / "out"), "--quiet", "--no-mcap"]  # fmt: skip
    done = subprocess.run([sys.executable, "-m", "pushpy.cli", *argv], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert video.is_file() and video.stat().st_size > 1000
    assert video.read_bytes()[4:8] == b"ftyp"
    assert not list(tmp_path.glob(".run.mp4.*")), "no temporary left behind"
