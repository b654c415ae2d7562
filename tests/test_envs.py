"""EmoSim/Track-v0 behaves as its docstring says (the API checks every env shares: test_envs_registry.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import emosim.envs  # noqa: F401  (registers the environments)
from emosim.envs import ArrayReference, TrackEnv
from emosim.errors import ConfigError


@pytest.fixture(scope="module")
def qpos0():
    from emosim.humanoid import load_model

    return load_model().qpos0.copy()


def _standing(qpos0, frames=240):
    return ArrayReference(np.tile(qpos0, (frames, 1)), 120.0, emotion="joy")


def _gliding(qpos0, frames=240, speed=1.5):
    q = np.tile(qpos0, (frames, 1))
    q[:, 0] += np.arange(frames) / 120.0 * speed
    return ArrayReference(q, 120.0)


def _env(ref, **kw):
    return TrackEnv(ref, **kw)


def test_observations_finite_in_space_and_reward_is_sum_of_terms(qpos0):
    env = _env(_standing(qpos0, 360))
    obs, _ = env.reset(seed=1, options={"phase": 0.0})
    assert env.observation_space.contains(obs)
    for _ in range(30):
        obs, reward, te, tr, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert len(terms) == 5 and reward == pytest.approx(sum(terms))
        assert 0.0 <= reward <= 1.0
        if te or tr:
            break
    # Zero offsets on a standing reference track it well.
    assert info["reward_pose"] > 0.4 and info["keypoint_error_m"] < 0.05


def test_emotion_code_in_observation(qpos0):
    env = _env(_standing(qpos0), pb=[0.25, 0.75])
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[-2:], [0.25, 0.75])
    env = _env(_standing(qpos0))
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[-5:], [1, 0, 0, 0, 0])  # joy one-hot


def test_bad_actions_are_fixed_not_raised(qpos0):
    env = _env(_standing(qpos0))
    env.reset(seed=0, options={"phase": 0.0})
    action = np.full(env.action_space.shape, np.nan, np.float32)
    obs, reward, te, tr, info = env.step(action)
    assert info["action_fixed"] and np.isfinite(obs).all() and np.isfinite(reward)
    obs, reward, te, tr, info = env.step(np.full(env.action_space.shape, 50.0, np.float32))
    assert info["action_fixed"] and np.isfinite(obs).all()
    with pytest.raises(ConfigError, match="expected \\(40,\\)"):
        env.step(np.zeros(3))


def test_falls_terminate_with_a_reason(qpos0):
    env = _env(_gliding(qpos0, 600))
    env.reset(seed=0, options={"phase": 0.0})
    for _ in range(200):
        _, reward, te, tr, info = env.step(np.zeros(env.action_space.shape, np.float32))
        if te or tr:
            break
    assert te and info["termination_reason"] in ("fell", "tracking_error") and reward == 0.0


def test_reference_end_truncates(qpos0):
    env = _env(_standing(qpos0, 60))
    env.reset(seed=0, options={"phase": 0.0})
    steps = 0
    while True:
        _, _, te, tr, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        steps += 1
        if te or tr:
            break
    assert tr and not te and steps == env.qpos_ref.shape[0] - 1


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_vector_envs(qpos0, kind):
    ref = _standing(qpos0, 240)
    fns = [lambda: TrackEnv(ref) for _ in range(2)]
    vec = gym.vector.SyncVectorEnv(fns) if kind == "sync" else gym.vector.AsyncVectorEnv(fns)
    try:
        obs, _ = vec.reset(seed=[0, 1])
        assert obs.shape == (2, vec.single_observation_space.shape[0])
        for _ in range(5):
            obs, rew, te, tr, _ = vec.step(np.zeros((2, 40), np.float32))
        assert np.isfinite(obs).all() and rew.shape == (2,)
    finally:
        vec.close()


@pytest.mark.slow
def test_balance_base_passes_the_checker_and_zero_action_is_the_controller_alone(qpos0):
    from emosim.sim import TrackConfig, track

    ref = _standing(qpos0, 240)
    env = TrackEnv(ref, base="balance")
    check_env(env)
    env.reset(seed=0, options={"phase": 0.0})
    qpos = [env.data.qpos.copy()]
    for _ in range(20):
        _, reward, te, tr, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert not te and info["qp_failures"] == 0 and reward > 0.9
        qpos.append(env.data.qpos.copy())
    # The same controller, the same physics, the same start: track(mode="balance") at the env's control times.
    roll = track(ref, TrackConfig(mode="balance"))
    frames = np.round(np.arange(21) * env.control_dt * ref.fps).astype(int)
    np.testing.assert_allclose(np.array(qpos)[:, :3], roll.qpos[frames, :3], atol=1e-6)
    # A residual does act: full torque on every joint drives the body off the reference.
    env.reset(seed=0, options={"phase": 0.0})
    for _ in range(10):
        _, _, te, _, info = env.step(np.ones(env.action_space.shape, np.float32))
        if te:
            break
    assert te or info["keypoint_error_m"] > 0.05
    with pytest.raises(ConfigError, match="base 'walk'"):
        TrackEnv(ref, base="walk")


def test_balance_base_refuses_a_control_rate_the_physics_cannot_keep(qpos0):
    from emosim.sim.balance import BalanceConfig

    with pytest.raises(ConfigError, match="control_hz = 1000: the physics steps at 500 Hz"):
        TrackEnv(_standing(qpos0, 60), base="balance", balance_config=BalanceConfig(control_hz=1000))
    env = TrackEnv(_standing(qpos0, 60), base="balance", balance_config=BalanceConfig(control_hz=250))
    assert env._substeps == 2
