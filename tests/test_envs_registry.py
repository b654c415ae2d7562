"""Every registered EmoSim environment id passes the same checks (dm_control's suite_test.py, Gymnasium's check_env).

The ids come from Gymnasium's registry, so a new environment is covered as soon as it is
registered: its cheap constructor arguments go in ENV_KWARGS (a test fails until they do).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import emosim.envs  # noqa: F401  (registers the environments)

ENV_IDS = sorted(k for k in gym.registry if k.startswith("EmoSim/"))


def _standing_reference():
    from emosim.envs import ArrayReference
    from emosim.humanoid import load_model

    return ArrayReference(np.tile(load_model().qpos0, (240, 1)), 120.0, emotion="joy")


#: Per env id: small constructor arguments (fixtures by name are looked up from the test's request).
ENV_KWARGS = {
    "EmoSim/Track-v0": lambda request: {"reference": _standing_reference()},
    "EmoSim/Express-v0": lambda request: {"model": request.getfixturevalue("tiny_net"), "target": "sadness"},
}


def _make(env_id, request, **kw):
    return gym.make(env_id, **ENV_KWARGS[env_id](request), **kw)


def test_every_registered_env_has_test_arguments():
    assert ENV_IDS and set(ENV_IDS) == set(ENV_KWARGS)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_env_passes_check_env_and_renders(env_id, request):
    env = _make(env_id, request, render_mode="rgb_array", width=48, height=32)
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (32, 48, 3) and frame.dtype == np.uint8
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_env_has_a_time_limit(env_id, request):
    env = _make(env_id, request)
    assert env.spec.max_episode_steps and env.spec.max_episode_steps > 0
    assert isinstance(env, gym.wrappers.TimeLimit) or any(
        isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(env))
    env.close()


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_env_same_seed_same_rollout(env_id, request):
    def rollout(seed):
        env = _make(env_id, request)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(8):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, reward))
            if terminated or truncated:
                break
        env.close()
        return out

    a, b = rollout(3), rollout(3)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    c = rollout(4)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c)), "another seed gives another rollout"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_env_observations_are_finite_in_space_and_reward_is_the_sum_of_its_terms(env_id, request):
    env = _make(env_id, request)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert terms and reward == pytest.approx(sum(terms))
        if terminated or truncated:
            break
    env.close()
