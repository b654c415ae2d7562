"""EmoSim/Express-v0: Gymnasium API, rewards from the streaming RNNPB recogniser."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import emosim.envs  # noqa: F401
from emosim.envs import ExpressEnv
from emosim.errors import ConfigError


def test_check_env_and_registration(tiny_net):
    env = gym.make("EmoSim/Express-v0", model=tiny_net, target="sadness", render_mode="rgb_array", width=48, height=32)
    assert env.spec.max_episode_steps == 600
    check_env(env.unwrapped)
    env.reset(seed=0)
    assert env.render().shape == (32, 48, 3)
    env.close()


def test_reward_terms_sum_and_pb_observed(tiny_net):
    env = ExpressEnv(tiny_net, target="joy+sadness")
    obs, info = env.reset(seed=2)
    assert info["target"] == "joy+sadness"
    np.testing.assert_allclose(obs[-5:-3], env.target_pb, rtol=1e-6)
    for _ in range(10):
        obs, reward, te, tr, info = env.step(np.zeros(40, np.float32))
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms)) and 0.0 <= reward <= 1.0
        assert np.isfinite(obs).all() and env.observation_space.contains(obs)
        np.testing.assert_allclose(obs[-3:-1], info["pb"], rtol=1e-6)
    assert not te and info["recognised"] in ("joy", "sadness", "fear")
    # The pb term rewards closeness: at the target PB itself it would be maximal.
    assert info["reward_pb"] <= env.weights.pb


def test_same_seed_same_rollout(tiny_net):
    def run():
        env = ExpressEnv(tiny_net, target="fear")
        env.reset(seed=5)
        env.action_space.seed(5)
        return [env.step(env.action_space.sample())[1] for _ in range(8)]

    assert run() == run()


def test_bad_target_and_actions(tiny_net):
    with pytest.raises(ConfigError, match="unknown target 'anger'"):
        ExpressEnv(tiny_net, target="anger")
    with pytest.raises(ConfigError, match="expected 2 finite values"):
        ExpressEnv(tiny_net, target=[0.1, 0.2, 0.3])
    env = ExpressEnv(tiny_net, target=[0.3, 0.7])
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.full(40, np.nan))
    assert info["action_fixed"] and np.isfinite(reward)


def test_falling_terminates(tiny_net):
    env = ExpressEnv(tiny_net, target="joy", action_scale=1.0)
    env.reset(seed=0)
    action = np.ones(40, np.float32)  # every joint to its upper limit: the body folds and falls
    for _ in range(200):
        _, reward, te, _, info = env.step(action)
        if te:
            break
    assert te and info["termination_reason"] == "fell" and reward == 0.0
