"""Typed settings (``pushpy.settings``): the same validation, defaults and controllers as the
settings dicts they stand for."""

from __future__ import annotations

import ast
import copy
import dataclasses
import inspect
import math
import pickle
import types

import numpy as np
import pytest

import pushpy
from pushpy import _native
from pushpy.settings import (
    DEFAULT,
    EstimatorSettings,
    MpcSettings,
    OffsetFreeSettings,
    RobotSettings,
    SensingSettings,
)

PERIOD = 1 / 250
PUSHERS = {"point": pushpy.PointPusher, "line": pushpy.LinePusher}
# A plant unlike the model, so the offset-free estimate moves and the commands differ per step.
PLANTS = {name: cls(pushpy.Slider(pressure_scale=1.1), mu_p=0.2) for name, cls in PUSHERS.items()}


def _rust(cls, pusher: str = "point", **kw) -> dict:
    """The Rust defaults of a settings class, read from the entry point that uses them."""
    p = PUSHERS[pusher]()
    if cls is MpcSettings:
        return _native.Mpc(p, **kw).settings
    if cls is OffsetFreeSettings:
        return _native.Mpc(p, **kw).settings["offset_free"]
    if cls is EstimatorSettings:
        return _native.Estimator(p).settings
    if cls is RobotSettings:
        return _native.Robot("stick", p).settings
    return _native.sensing_settings(kw.get("case"))


CLASSES = [MpcSettings, OffsetFreeSettings, EstimatorSettings, RobotSettings, SensingSettings]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_rust_field_is_named_typed_and_documented(cls):
    names = [f.name for f in dataclasses.fields(cls)]
    assert sorted(names) == sorted(_rust(cls)), "the Python fields are the Rust struct's"
    assert all(f.default is DEFAULT for f in dataclasses.fields(cls)), "no default is written out in Python"
    # Each field is followed by its docstring (what it means, and its unit where it has one).
    body = next(n for n in ast.parse(inspect.getsource(cls)).body if isinstance(n, ast.ClassDef)).body
    docs = {}
    for a, b in zip(body, body[1:], strict=False):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            docs[a.target.id] = b.value.value  # type: ignore[union-attr]
    missing = [n for n in names if len(docs.get(n, "")) < 10]
    assert not missing, f"fields without a docstring: {missing}"


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_defaults_are_rusts(pusher):
    p = PUSHERS[pusher]()
    assert MpcSettings.default_for(pusher).to_dict() == _rust(MpcSettings, pusher)
    assert MpcSettings(pusher=pusher).to_dict() == _rust(MpcSettings, pusher)
    assert MpcSettings.paper(pusher).to_dict() == _native.Mpc(p, paper=True).settings
    assert OffsetFreeSettings.default_for(pusher).to_dict() == _rust(OffsetFreeSettings, pusher)
    assert EstimatorSettings.default_for(pusher).to_dict() == _rust(EstimatorSettings, pusher)
    assert RobotSettings().to_dict() == _native.Robot("stick", p).settings
    # The unset fields of a line pusher's settings are the line pusher's, not the point's.
    assert len(MpcSettings(pusher=pusher, max_iter=30).r) == p.nu
    assert MpcSettings().to_dict() == _rust(MpcSettings, "point")
    assert EstimatorSettings().to_dict() == _rust(EstimatorSettings, "point")


@pytest.mark.parametrize("case", ["ideal", "realistic", "noisy"])
def test_sensing_defaults_are_the_cases(case):
    s = SensingSettings(case=case)
    assert s.to_dict() == _native.sensing_settings(case)
    assert s.case == case and dict(s) == {"case": case}
    assert SensingSettings().case == "ideal" and dict(SensingSettings()) == {}
    assert SensingSettings(case=case, latency=0.02).to_dict() == _native.sensing_settings({"case": case, "latency": 0.02})


def test_a_typed_object_is_the_dict_of_the_keys_set():
    s = MpcSettings(max_iter=30, offset_free=OffsetFreeSettings(integral_gain=0.0))
    assert dict(s) == {"max_iter": 30, "offset_free": {"integral_gain": 0.0}}
    assert s.fields_set == {"max_iter", "offset_free"}
    assert s.max_iter == 30 and s.horizon == 35 and s.offset_free.integral_gain == 0.0
    # The pusher goes to a controller as its first argument, not in the settings dict.
    line = MpcSettings(pusher="line", max_iter=30)
    assert dict(line) == {"max_iter": 30} and line.pusher == "line"
    assert dict(MpcSettings.paper()) == {"paper": True}
    assert dict(EstimatorSettings()) == {}
    # Unset nested fields show the pusher's defaults, and stay unset in the dict.
    assert line.offset_free.time_constant == 0.3
    assert MpcSettings(pusher="line", offset_free={"integral_gain": 0.0}).offset_free.time_constant == 0.3


@pytest.mark.parametrize(
    "cls,d",
    [
        (MpcSettings, {"max_itr": 30}),
        (MpcSettings, {"max_iter": "thirty"}),
        (MpcSettings, {"step": math.nan}),
        (MpcSettings, {"horizon": 30}),
        (MpcSettings, {"offset_free": {"integral_gian": 1.0}}),
        (OffsetFreeSettings, {"time_constant": math.inf}),
        (EstimatorSettings, {"gate": math.nan}),
        (EstimatorSettings, {"gait": 1.0}),
        (EstimatorSettings, {"max_rejections": -1}),
        (RobotSettings, {"sped_limit": 0.1}),
        (RobotSettings, {"speed_limit": -1.0}),
        (RobotSettings, {"hold_steps": 1.5}),
        (SensingSettings, {"latency": math.nan}),
        (SensingSettings, {"drop_rate": 1.0}),
        (SensingSettings, {"lag": 0.01}),
    ],
)
def test_bad_settings_are_the_same_error_as_a_dict_and_typed(cls, d):
    def via_dict():
        if cls is MpcSettings:
            pushpy.Robot("stick", "point", mpc_settings=d)
        elif cls is OffsetFreeSettings:
            pushpy.Robot("stick", "point", mpc_settings={"offset_free": d})
        elif cls is EstimatorSettings:
            pushpy.Estimator(pushpy.PointPusher(), settings=d)
        elif cls is RobotSettings:
            pushpy.Robot("stick", "point", robot_settings=d)
        else:
            pushpy.Sim("stick", duration=0.01, sensing=d)

    with pytest.raises(pushpy.SettingsError) as want:
        via_dict()
    for typed in (lambda: cls.from_dict(d), lambda: cls(**d), lambda: cls().replace(**d)):
        with pytest.raises(pushpy.SettingsError) as got:
            typed()
        # The same parser's message (the Robot's MPC check names its part of the settings).
        assert str(got.value) == str(want.value) or str(got.value) in str(want.value), (got.value, want.value)


def _commands(pusher: str, typed: bool, steps: int = 100) -> np.ndarray:
    mpc = {"max_iter": 60, "mode_cost": [0.0, 0.2, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0], "offset_free": {"integral_gain": 0.8}}
    robot = {"accel_limit": 1e3, "speed_limit": 10.0, "approach_speed": 0.08}
    est = {"gate": 50.0, "position_noise": 2e-3}
    sensing = {"case": "realistic", "latency": 0.004, "seed": 3}
    if typed:
        mpc = MpcSettings(pusher=pusher, max_iter=60, mode_cost=(0.0, 0.2, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0),
                          offset_free=OffsetFreeSettings(integral_gain=0.8))  # fmt: skip
        robot = RobotSettings(accel_limit=1e3, speed_limit=10.0, approach_speed=0.08)
        est = EstimatorSettings(gate=50.0, position_noise=2e-3)  # the point's defaults, set on a line pusher too
        sensing = SensingSettings(case="realistic", latency=0.004, seed=3)
    sim = pushpy.Sim("fom", PUSHERS[pusher](), duration=steps * PERIOD, plant=PLANTS[pusher], mpc_settings=mpc,
                     robot_settings=robot, estimator=est, sensing=sensing)  # fmt: skip
    sim.advance(steps * PERIOD)
    return sim.trace()["command"]


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_dict_and_typed_give_the_same_sim(pusher):
    want, got = _commands(pusher, typed=False), _commands(pusher, typed=True)
    assert np.abs(want).max() > 1e-3, "the run pushed nothing"
    assert np.abs(got - want).max() <= 1e-12


@pytest.mark.parametrize("pusher", ["point", "line"])
def test_dict_and_typed_give_the_same_controllers(pusher):
    p, track = PUSHERS[pusher](), pushpy.Track.eight()
    x0 = np.asarray(track.nominal(0.0, p)[0]) + np.array([0.0, 0.01, 0.05, 0.0])
    d = {"max_iter": 60, "offset_free": {"time_constant": 0.5}}
    s = MpcSettings(pusher=pusher, max_iter=60, offset_free=OffsetFreeSettings(time_constant=0.5))
    e = {"gate": 40.0}
    runs = {}
    for name, settings, est in [("dict", d, e), ("typed", s, EstimatorSettings.default_for(pusher, gate=40.0))]:
        ctrl = pushpy.Mpc(p, track, estimator=est, **settings)
        robot = pushpy.Robot("fom", p, track, mpc_settings=settings, estimator=est, robot_settings=RobotSettings())
        plant, out = pushpy.Plant(x0, PLANTS[pusher]), []
        for k in range(60):
            x = plant.measure()
            r = ctrl.step(k * PERIOD, x, "family")
            out.append(np.concatenate([r.command, robot.step_state(k * PERIOD, x).command]))
            plant.step(r.command, PERIOD)
        runs[name] = (np.array(out), ctrl.settings, ctrl.estimator_settings, robot.settings)
    assert np.abs(runs["dict"][0] - runs["typed"][0]).max() <= 1e-12
    assert runs["dict"][1:] == runs["typed"][1:]
    # The getters stay dicts; the typed view reads them back exactly.
    assert MpcSettings.from_dict(runs["typed"][1]) == s
    assert EstimatorSettings.from_dict(runs["typed"][2]) == EstimatorSettings.default_for(pusher, gate=40.0)


def test_estimator_takes_typed_settings_and_any_mapping():
    p = pushpy.LinePusher()
    want = pushpy.Estimator(p, settings={"gate": 50.0}).settings
    assert pushpy.Estimator(p, settings=EstimatorSettings(gate=50.0)).settings == want
    assert pushpy.Estimator(p, settings=types.MappingProxyType({"gate": 50.0})).settings == want
    # The point pusher's values, given explicitly, are the point pusher's on any pusher.
    full = EstimatorSettings.from_dict(pushpy.Estimator(pushpy.PointPusher()).settings)
    assert pushpy.Estimator(p, settings=full).settings == pushpy.Estimator(pushpy.PointPusher()).settings


def test_round_trip_and_replace():
    for s in [
        MpcSettings(),
        MpcSettings.paper("line", horizon=36, segments=(2, 5, 5, 5, 5, 5, 5, 4)),
        MpcSettings(time_limit=0.01, family=("00000000", "11000000")),
        OffsetFreeSettings.default_for("line", enabled=False),
        EstimatorSettings(initial_disturbance_std=(1e-3, 1e-3, 1e-2, 1e-3)),
        RobotSettings(period=0.002, limit_in_mpc=True),
        SensingSettings(case="noisy", seed=11),
    ]:
        d = s.to_dict()
        assert type(s).from_dict(d) == s
        assert type(s).from_dict(d).to_dict() == d
        assert pickle.loads(pickle.dumps(s)) == s and dict(pickle.loads(pickle.dumps(s))) == dict(s)
        assert copy.deepcopy(s) == s and hash(copy.copy(s)) == hash(s)
    s = MpcSettings(max_iter=30)
    t = s.replace(max_iter=40, tol_feas=1e-9)
    assert (s.max_iter, t.max_iter, t.tol_feas, t.fields_set) == (30, 40, 1e-9, {"max_iter", "tol_feas"})
    assert MpcSettings.paper().replace(max_iter=20) == MpcSettings.from_dict({"paper": True, "max_iter": 20})
    assert not MpcSettings.paper().offset_free.enabled
    with pytest.raises(pushpy.SettingsError):
        s.replace(segments=(1, 1, 1, 1, 1, 1, 1, 1))  # no longer sums to the horizon
    assert SensingSettings(case="realistic").replace(seed=4).to_dict() == _native.sensing_settings(
        {"case": "realistic", "seed": 4}
    )


def test_settings_objects_are_immutable():
    s = RobotSettings(speed_limit=0.3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.speed_limit = 0.4  # type: ignore[misc]
    for mutate in (lambda: s.__setitem__("speed_limit", 0.4), lambda: s.update(speed_limit=0.4), s.clear,
                   lambda: s.pop("speed_limit"), lambda: s.setdefault("x", 1)):  # fmt: skip
        with pytest.raises(TypeError):
            mutate()
    assert dict(s) == {"speed_limit": 0.3}
    with pytest.raises(TypeError, match="paper"):
        MpcSettings(paper=True)  # type: ignore[call-arg]
