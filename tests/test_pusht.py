"""The Push-T adapter on the unmodified gym-pusht environment (the 'pusht' extra)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pushpy import SettingsError
from pushpy.pusht import AgentModel, PushTPolicy
from pushpy.pusht_bench import benchmark, make_env, run_episode


def test_policy_reads_the_environment_s_definition() -> None:
    env = make_env()
    env.reset(seed=0)
    pol = PushTPolicy.from_env(env)
    g = pol.geometry
    u = env.unwrapped
    assert g.area == pytest.approx(120 * 30 + 30 * 90)
    assert np.allclose(g.centre, tuple(u.block.center_of_gravity))
    assert g.c2 == pytest.approx(u.block.moment / u.block.mass)
    assert g.radius == 15.0
    assert np.allclose(pol.goal, u.goal_pose)
    assert pol.workspace == (7.0, 7.0, 504.0, 504.0)
    env.close()


def test_agent_model_is_the_environment_s_pd_loop() -> None:
    """The policy's model of the agent predicts the environment's agent to 1e-9 px."""
    env = make_env()
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    m = AgentModel(u.k_p, u.k_v, u.dt, 10)
    p, v = obs[:2].astype(float), np.zeros(2)
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(50, 450, 2)
        p_pred, v = m.predict(p, v, a)
        obs, *_ = env.step(a)
        assert np.allclose(obs[:2], p_pred, atol=1e-9)
        assert np.allclose(np.asarray(u.agent.velocity), v, atol=1e-9)
        p = obs[:2].astype(float)
    env.close()


@pytest.mark.parametrize("seed", range(5))
def test_adapter_solves_push_t(seed: int) -> None:
    """The policy, built from one environment, acts on the state observations of another
    (seeded alike): success within the episode, transits that leave the T where it was."""
    probe = make_env()
    obs, _ = probe.reset(seed=seed)
    policy = PushTPolicy.from_env(probe)
    probe.close()
    env = make_env()
    obs, info = env.reset(seed=seed)
    policy.reset(obs)
    phases = []
    touched = []
    success = False
    for k in range(300):
        action = policy(obs)
        assert action.shape == (2,) and np.all((action >= 0) & (action <= 512))
        phase = policy.last.phase
        before = obs[2:5].copy()
        obs, _, terminated, truncated, info = env.step(action)
        # A transit (past the step that leaves the face) does not move the T.
        if phase == "transit" and phases and phases[-1] == "transit" and k > 10:
            touched.append(float(np.abs(obs[2:5] - before).max()))
        phases.append(phase)
        if info["is_success"]:
            success = True
            break
    env.close()
    assert success, f"seed {seed}: coverage {info['coverage']:.3f} after {k + 1} steps"
    assert max(touched, default=0.0) < 0.05, touched
    assert "push" in phases and "transit" in phases


def test_a_start_that_needs_face_changes() -> None:
    """The T at the goal's place but upside down: the goal is reached through at least two
    changes of face."""
    rec = None
    env = make_env()
    obs, _ = env.reset(seed=0, options={"reset_to_state": [100.0, 100.0, 256.0, 256.0, math.pi / 4 + math.pi]})
    policy = PushTPolicy.from_env(env)
    policy.reset(obs)
    transits, last = 0, ""
    for _ in range(300):
        obs, _, _, _, info = env.step(policy(obs))
        ph = policy.last.phase
        transits += ph == "transit" and last != "transit"
        last = ph
        if info["is_success"]:
            rec = True
            break
    env.close()
    assert rec, f"coverage {info['coverage']:.3f}"
    assert transits >= 2


def test_bad_observations_are_refused() -> None:
    env = make_env()
    obs, _ = env.reset(seed=0)
    policy = PushTPolicy.from_env(env)
    policy.reset(obs)
    with pytest.raises(SettingsError, match="5 finite"):
        policy(np.array([1.0, 2.0, 3.0]))
    with pytest.raises(SettingsError, match="5 finite"):
        policy(np.array([1.0, 2.0, math.nan, 4.0, 5.0]))
    with pytest.raises(SettingsError, match="unknown key"):
        PushTPolicy.from_env(env, {"speed": 3})
    env.close()


def test_benchmark_writes_its_table(tmp_path: Path) -> None:
    rep = benchmark(2, first_seed=10, out=tmp_path, executor="serial", videos=1, progress=False)
    s = rep["summary"]
    assert s["episodes"] == 2 and 0.0 <= s["success_rate"] <= 1.0
    on_disk = json.loads((tmp_path / "pusht.json").read_text())
    assert on_disk["summary"]["success_rate"] == s["success_rate"]
    assert [e["seed"] for e in on_disk["episodes"]] == [10, 11]
    assert (tmp_path / "coverage.png").stat().st_size > 0
    assert "success rate" in (tmp_path / "pusht.md").read_text()
    videos = sorted(tmp_path.glob("pusht_seed*.mp4"))
    assert len(videos) == 1 + len(s["failed_seeds"]) and videos[0].stat().st_size > 0
    assert not list(tmp_path.glob("*.tmp*"))
    with pytest.raises(SettingsError, match="episodes"):
        benchmark(0, out=tmp_path)
    with pytest.raises(SettingsError, match="unknown key"):
        benchmark(1, out=tmp_path, settings={"nope": 1})


def test_an_episode_record_is_the_environment_s_verdict() -> None:
    rec = run_episode(4)
    env = make_env()
    obs, _ = env.reset(seed=4)
    policy = PushTPolicy.from_env(env)
    policy.reset(obs)
    for _k in range(rec["steps"]):
        obs, _, _, _, info = env.step(policy(obs))
    env.close()
    assert bool(info["is_success"]) == rec["success"]
    assert info["coverage"] == pytest.approx(rec["coverage"][-1])


def test_pool_ray_and_serial_give_the_same_episodes(tmp_path: Path) -> None:
    """The executor changes where episodes run, not what they are: the same seeds, each
    episode's verdict the same. (Not bit for bit: NumPy's reductions may round the last bit
    differently at another memory alignment, and a near tie of two plans can then go the
    other way, changing an episode's steps but not, in practice, its verdict.)"""
    runs = {ex: benchmark(2, first_seed=20, executor=ex, workers=2, progress=False) for ex in ("serial", "pool", "ray")}
    ref = runs["serial"]["episodes"]
    assert all(e["success"] for e in ref)
    for ex in ("pool", "ray"):
        eps = runs[ex]["episodes"]
        assert [e["seed"] for e in eps] == [20, 21], ex
        assert [e["success"] for e in eps] == [e["success"] for e in ref], ex
        assert runs[ex]["summary"]["executor"] == ex
