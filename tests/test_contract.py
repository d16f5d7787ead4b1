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
    a = mpc.solve(0.0, x0, "00000000")
    b = mpc.solve(0.0, x0, "00000000")
    assert np.array_equal(a.command, b.command)
    # A user's loop on a plant with another mu_p teaches the observer a disturbance;
    # solve plans with it but changes nothing.
    learned = pushpy.LearnedMpc(shipped.model_path("point"), pushpy.PointPusher(), track)
    _users_loop(learned, pushpy.Plant(x0, pushpy.PointPusher(mu_p=0.2)), 750)
    d = learned.disturbance.copy()
    assert np.abs(d).max() > 0
    x = np.asarray(track.nominal(3.0, pushpy.PointPusher())[0])
    first, second = learned.solve(3.0, x).command, learned.solve(3.0, x).command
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
