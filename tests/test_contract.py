"""One controller contract: every controller object's ``step`` does what ``Sim`` and ``Robot``
do with it (estimate, plan, remember the command); ``solve`` is the stateless plan for one
state. And the state estimator on what a robot measures (model §13)."""

from __future__ import annotations

import numpy as np
import pytest

import pushpy
from pushpy import shipped

PERIOD = 1 / 250


def _users_loop(ctrl, plant: pushpy.Plant, steps: int) -> np.ndarray:
    xs = []
    for k in range(steps):
        t = k * PERIOD
        x = plant.measure()
        r = ctrl.step(t, x)
        plant.step(r.command, PERIOD)
        xs.append(plant.state)
    return np.array(xs)


def _sim(controller: str, steps: int, **kw) -> np.ndarray:
    sim = pushpy.Sim(controller=controller, pusher=pushpy.PointPusher(), duration=steps * PERIOD, rate=250.0,
                     robot_settings={"accel_limit": 1e3, "speed_limit": 10.0}, **kw)  # fmt: skip
    sim.advance(steps * PERIOD)
    return sim


@pytest.mark.parametrize("estimator", [True, False], ids=["estimator", "observer"])
def test_learned_step_in_a_users_loop_equals_sim_step_for_step(estimator):
    steps = 500
    track = pushpy.Track.eight()
    model = shipped.model_path("point")
    x0 = np.asarray(track.nominal(0.0, pushpy.PointPusher())[0]) + np.array([0.0, 0.02, 0.1, 0.0])
    ctrl = pushpy.LearnedMpc(model, pushpy.PointPusher(), track, estimator=estimator)
    own = _users_loop(ctrl, pushpy.Plant(x0), steps)
    sim = _sim("learned", steps, model_path=model, estimator=estimator)
    tr = sim.trace()
    # Sim's row k is the state before step k's command; the user's loop records after it.
    err = np.abs(own[:-1, :3] - tr["x"][1:, :3]).max()
    assert err < 1e-7, f"user's loop and Sim differ by {err}"
    # The offset-free MPC ran in both: its disturbance estimate is the same, and not zero.
    assert np.abs(tr["disturbance"]).max() > 0


def test_the_default_estimator_follows_the_camera_and_the_settings():
    # Sim knows its camera: the observer with the ideal one, the estimator with any other.
    def has_estimate(**kw) -> bool:
        sim = pushpy.Sim(controller="fom", pusher=pushpy.PointPusher(), duration=0.1, **kw)
        sim.advance(0.1)
        return bool(np.isfinite(sim.trace()["estimate"]).any())

    assert not has_estimate()
    assert has_estimate(sensing="realistic")
    assert not has_estimate(sensing="realistic", mpc_settings={"paper": True})
    assert not has_estimate(sensing="noisy", estimator=False)
    assert has_estimate(estimator=True)
    # The built-in plant's own pose noise is a camera's noise too; its latency is not.
    assert has_estimate(pose_noise_std=(1e-3, 1e-3, 0.022))
    assert not has_estimate(latency=0.004)
    # So is MuJoCo's noise, which the runner tells the Sim (it does not see into the engine).
    from pushpy.laps.config import config_from
    from pushpy.laps.resolve import resolve

    r = resolve(config_from({"plant": "mujoco", "noise": 1e-3, "laps": 1}))
    assert isinstance(r.estimator, dict) and r.estimator["sigma_slider_pos"] == pytest.approx(1e-3)
    assert resolve(config_from({"plant": "mujoco", "noise": 1e-3, "mpc": {"paper": True}})).estimator is False
    assert resolve(config_from({"plant": "mujoco", "latency_periods": 1})).estimator is None
    # A controller object or a robot does not know its camera: the estimator, but for paper.
    track = pushpy.Track.eight()
    assert pushpy.Mpc(pushpy.PointPusher(), track).estimator_settings is not None
    assert pushpy.Mpc(pushpy.PointPusher(), track, paper=True).estimator_settings is None
    assert pushpy.Mpc(pushpy.PointPusher(), track, estimator=False).estimator_settings is None


def test_solve_is_stateless_and_step_remembers():
    track = pushpy.Track.eight()
    mpc = pushpy.Mpc(pushpy.PointPusher(), track)
    x0 = np.asarray(track.nominal(0.0, pushpy.PointPusher())[0]) + np.array([0.0, 0.003, 0.0, 0.0])
    a = mpc.plan(0.0, x0, "00000000")
    b = mpc.plan(0.0, x0, "00000000")
    assert np.array_equal(a.command, b.command)
    # A user's loop on a plant with another mu_p teaches the observer a disturbance;
    # solve plans with it but changes nothing.
    learned = pushpy.LearnedMpc(shipped.model_path("point"), pushpy.PointPusher(), track)
    _users_loop(learned, pushpy.Plant(x0, pushpy.PointPusher(mu_p=0.2)), 750)
    d = learned.disturbance.copy()
    assert np.abs(d).max() > 0
    x = np.asarray(track.nominal(3.0, pushpy.PointPusher())[0])
    first, second = learned.plan(3.0, x).command, learned.plan(3.0, x).command
    assert np.array_equal(first, second)
    assert np.array_equal(learned.disturbance, d)


@pytest.mark.parametrize("case", ["noisy", "realistic"])
def test_the_estimator_stays_active_under_noise_and_bounded(case):
    steps = 2500  # 10 s
    sim = _sim("fom", steps, sensing=case, estimator=True)
    tr = sim.trace()
    d = tr["disturbance"]
    late = d[steps // 2 :]
    assert np.abs(late).max() > 0, "the estimate switched itself off"
    assert np.abs(late[:, :2]).max() <= 0.02 + 1e-12 and np.abs(late[:, 2]).max() <= 0.2 + 1e-12
    assert np.isfinite(tr["nis"][steps // 2 :]).all()
    assert (tr["covariance"][steps // 2 :] > 0).all()
    # Beside it, the paper's controller on the same measurements (no estimate at all).
    paper = _sim("fom", steps, sensing=case, mpc_settings={"paper": True}).trace()
    assert np.abs(paper["disturbance"]).max() == 0
    err = np.hypot(*(tr["x"][-steps // 4 :, :2] - tr["x_star"][-steps // 4 :, :2]).T).mean()
    err_paper = np.hypot(*(paper["x"][-steps // 4 :, :2] - paper["x_star"][-steps // 4 :, :2]).T).mean()
    print(f"{case}: estimator {1e3 * err:.3f} mm, paper {1e3 * err_paper:.3f} mm")
    assert err < 0.005


def test_bad_estimator_settings_are_refused():
    with pytest.raises(pushpy.SettingsError):
        _sim("fom", 10, estimator={"sigma_slider_pos": -1.0})
    with pytest.raises(pushpy.SettingsError):
        _sim("fom", 10, estimator={"no_such_key": 1.0})
    with pytest.raises(pushpy.SettingsError):
        pushpy.LearnedMpc(shipped.model_path("point"), pushpy.PointPusher(), estimator="yes")


def _circle(sensing: str, estimator) -> dict:
    track = pushpy.Track.circle(radius=0.15, speed=0.05, ccw=True)
    plant = pushpy.PointPusher(pushpy.Slider(pressure_scale=1.1), mu_p=0.2)
    sim = pushpy.Sim("fom", "point", track=track, duration=20.0, rate=50.0, plant=plant,
                     start_offset=(0, 0.005, 0.0, 0), sensing=sensing, estimator=estimator)  # fmt: skip
    sim.advance(20.0)
    return sim.trace()


def test_the_estimate_under_noise_is_near_the_noiseless_one():
    # A constant model error (c x1.1, mu_p 0.2) on a circle; the steady
    # disturbance estimate with 1 mm / 0.022 rad of pose noise is within 30 % of the noiseless
    # one (the estimator told its camera's noise, as the runner does: pushpy.laps.resolve.estimator_for).
    from pushpy.laps.resolve import estimator_for

    steady = {}
    for case in ("ideal", "noisy"):
        tr = _circle(case, estimator_for({"case": case}, 50.0))
        t = np.asarray(tr["t"])
        steady[case] = np.asarray(tr["disturbance"])[t > 10.0].mean(axis=0)
    ref, noisy = steady["ideal"], steady["noisy"]
    print(f"steady d: noiseless {ref}, noisy {noisy}")
    big = np.abs(ref) > 0.2 * np.abs(ref).max()
    assert np.all(np.abs(noisy[big] - ref[big]) <= 0.3 * np.abs(ref[big]))


def test_robot_step_takes_the_frames_sample_time():
    """``Robot.step(..., t_sample=)`` as the Rust ``Robot::step_at``: ``t_sample = t`` is the
    default, a late frame is predicted forward by the state estimator, a bad one is refused."""
    track = pushpy.Track.eight()
    x0 = np.asarray(track.nominal(0.0, pushpy.PointPusher())[0]) + np.array([0.0, 0.005, 0.05, 0.0])
    plant = pushpy.Plant(x0)
    robots = [pushpy.Robot("learned", "point", track, rate=250.0, estimator=True) for _ in range(3)]
    late = []
    for k in range(100):
        t = k * PERIOD
        slider, pusher = plant.slider_pose, plant.pusher_pose
        a = robots[0].step(t, slider, pusher)
        b = robots[1].step(t, slider, pusher, t_sample=t)
        c = robots[2].step(t, slider, pusher, t_sample=t - 0.01)
        np.testing.assert_array_equal(a["command"], b["command"])
        late.append(np.max(np.abs(np.asarray(c["command"]) - np.asarray(a["command"]))))
        plant.step(a["command"], PERIOD)
    assert max(late) > 1e-6, "a frame 10 ms old was taken as new"
    for bad in (float("nan"), 1.0):
        with pytest.raises(pushpy.InputError, match="t_sample"):
            robots[0].step(0.5, slider, pusher, t_sample=bad)


# One controller behind every entry point: each controller kind, with the observer and with
# the state estimator, gives the same commands to 1e-9 from `Sim`, from `Robot`, from the
# Python controller's `step` and from the node (`pushpy-node --replay`, its own step without
# the transport), on the same measurements.
KINDS = ["learned", "miqp", "fom", "stick"]
LIMITLESS = {"accel_limit": 1e3, "speed_limit": 10.0}


def _controller(kind: str, estimator: bool):
    """The Python controller object of ``kind`` and how its ``step`` is called."""
    track = pushpy.Track.eight()
    if kind == "learned":
        c = pushpy.LearnedMpc(None, pushpy.PointPusher(), track, estimator=estimator)
        return lambda t, x: c.step(t, x)
    if kind == "miqp":
        h = pushpy.HybridMpc(pushpy.PointPusher(), track, estimator=estimator)
        return lambda t, x: h.step(t, x)
    m = pushpy.Mpc(pushpy.PointPusher(), track, estimator=estimator)
    source = {"fom": "family", "stick": "sticking"}[kind]
    return lambda t, x: m.step(t, x, source)


@pytest.mark.parametrize("estimator", [True, False], ids=["estimator", "observer"])
@pytest.mark.parametrize("kind", KINDS)
def test_every_entry_point_runs_the_same_controller(kind, estimator, tmp_path):
    import json
    import subprocess

    from pushpy.node.serve import find_node

    steps = 100
    # A plant unlike the model (c x1.1, mu_p 0.2), so the offset-free estimate moves; the
    # slider starts on the nominal, where the node acquires track time 0.
    plant = pushpy.PointPusher(pushpy.Slider(pressure_scale=1.1), mu_p=0.2)
    sim = pushpy.Sim(kind, "point", duration=steps * PERIOD, rate=250.0, start_offset=(0, 0, 0, 0), plant=plant,
                     robot_settings=LIMITLESS, estimator=estimator)  # fmt: skip
    sim.advance(steps * PERIOD)
    tr = sim.trace()
    n = len(tr["t"])
    assert n >= steps - 1
    # The frames the ideal camera gave the Sim: the slider's pose before each step, and the
    # pusher's (the trace records it after the step; before the first, where the plant put it).
    t, slider = tr["t"], tr["x"][:, :3]
    pusher = np.vstack([pushpy.Plant(tr["x"][0], plant).pusher_pose, tr["pusher"][:-1]])
    # The measured state of those frames: the pusher's coordinate along the face.
    c, s_ = np.cos(slider[:, 2]), np.sin(slider[:, 2])
    d = pusher[:, :2] - slider[:, :2]
    x_meas = np.column_stack([slider, -s_ * d[:, 0] + c * d[:, 1]])
    want = tr["command"]
    assert np.abs(want).max() > 1e-3, "the run pushed nothing"
    assert np.abs(tr["disturbance"]).max() > 0, "the offset-free estimate never moved"

    robot = pushpy.Robot(kind, "point", rate=250.0, robot_settings=LIMITLESS, estimator=estimator)
    from_robot = np.array([robot.step(t[k], slider[k], pusher[k])["command"] for k in range(n)])
    step = _controller(kind, estimator)
    from_step = np.array([step(t[k], x_meas[k]).command for k in range(n)])

    spec = {"kind": kind, "estimator": estimator}
    if kind == "learned":
        spec["model_path"] = str(shipped.model_path("point"))
    cfg = {"controller": spec, "robot": LIMITLESS, "rate": 250.0}
    lines = [json.dumps({"t": float(t[k]), "slider": slider[k].tolist(), "pusher": pusher[k].tolist()}) for k in range(n)]
    p = subprocess.run([str(find_node()), "--config-json", json.dumps(cfg), "--replay", "-"], input="\n".join(lines),
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    out = [json.loads(line) for line in p.stdout.splitlines()]
    assert [o["track_time"] for o in out] == pytest.approx(list(t), abs=1e-12)
    from_node = np.array([o["command"] for o in out])

    # A point pusher has no bar: the robot layer sends no turn rate, the MPC's command has the
    # slider's (compared on the velocity only).
    for name, got, cols in [("Robot", from_robot, 3), ("step", from_step, 2), ("node", from_node, 3)]:
        err = np.abs(got[:, :cols] - want[:, :cols]).max()
        assert err <= 1e-9, f"{kind} ({'estimator' if estimator else 'observer'}): {name} differs from Sim by {err}"


def test_the_old_names_warn_and_do_what_the_new_ones_do():
    track = pushpy.Track.eight()
    x = np.asarray(track.nominal(1.0, pushpy.PointPusher())[0]) + np.array([0.0, 0.003, 0.02, 0.0])
    mpc = pushpy.Mpc(pushpy.PointPusher(), track)
    for old, new in [(lambda: mpc.solve(1.0, x, "10000000"), lambda: mpc.plan(1.0, x, "10000000")),
                     (lambda: mpc.solve_family(1.0, x), lambda: mpc.plan(1.0, x, "family")),
                     (lambda: mpc.solve_sticking(1.0, x), lambda: mpc.plan(1.0, x, "sticking"))]:  # fmt: skip
        with pytest.warns(DeprecationWarning, match="use Mpc.plan"):
            a = old()
        np.testing.assert_array_equal(a.command, new().command)
    twins = [pushpy.Mpc(pushpy.PointPusher(), track) for _ in range(2)]
    with pytest.warns(DeprecationWarning, match="step"):
        a = twins[0].step_family(1.0, x)
    np.testing.assert_array_equal(a.command, twins[1].step(1.0, x, "family").command)
    hyb = pushpy.HybridMpc(pushpy.PointPusher(), track)
    with pytest.warns(DeprecationWarning, match="HybridMpc.search"):
        label, obj, stats = hyb.solve(1.0, x)
    r = hyb.search(1.0, x)
    assert (label, obj, stats["certified"]) == (r.schedule, r.objective, r.certified)
    learned = pushpy.LearnedMpc(None, pushpy.PointPusher(), track)
    with pytest.warns(DeprecationWarning, match="LearnedMpc.plan"):
        np.testing.assert_array_equal(learned.solve(1.0, x).command, learned.plan(1.0, x).command)


def test_a_schedule_source_is_an_argument_and_bad_ones_are_refused():
    mpc = pushpy.Mpc(pushpy.PointPusher())
    x = np.asarray(pushpy.Track.eight().nominal(1.0, pushpy.PointPusher())[0])
    assert mpc.plan(1.0, x, "sticking").schedule_used == "00000000"
    assert mpc.plan(1.0, x, [0] * 8).schedule_used == "00000000"
    for bad in ("families", "0000", [3] * 8, None):
        with pytest.raises(pushpy.InputError):
            mpc.plan(1.0, x, bad)
    with pytest.raises(pushpy.InputError, match="t_sample"):
        mpc.step(1.0, x, "sticking", t_sample=2.0)


def test_robot_and_plant_results_are_typed_with_a_mapping_view():
    track = pushpy.Track.eight()
    x0 = np.asarray(track.nominal(0.0, pushpy.PointPusher())[0])
    plant = pushpy.Plant(x0)
    robot = pushpy.Robot("fom", "point", track)
    out = robot.step(0.0, plant.slider_pose, plant.pusher_pose)
    assert isinstance(out, pushpy.RobotOutput)
    np.testing.assert_array_equal(out.command, out["command"])
    assert out.phase == out["phase"] == "contact" and set(out.keys()) == set(out.as_dict())
    assert out.get("no_such_field", 7) == 7 and "u0" in out and len(out) == len(list(out))
    with pytest.raises(KeyError):
        out["no_such_field"]
    info = plant.step(out.command, PERIOD)
    assert isinstance(info, pushpy.PlantStep)
    assert info.mode == info["mode"] and info.substeps == info["substeps"] >= 1
    assert dict(info.items()) == info.as_dict()
