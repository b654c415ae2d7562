"""What every registered EmoSim environment shares (emosim/envs/base.py): observations inside a bounded
observation_space, and one clear error for an action of the wrong shape or type."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import emosim.envs  # noqa: F401  (registers the environments)
from emosim.envs import ArrayReference
from emosim.errors import ConfigError

ENV_IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("EmoSim/"))


def _make(env_id: str, request, **kw):
    """The environment with small test arguments (the defaults train or retarget for minutes)."""
    if env_id.startswith("EmoSim/Track-"):
        from emosim.humanoid import load_model

        walk = np.tile(load_model().qpos0, (240, 1))
        walk[:, 0] += np.arange(240) / 120.0 * 1.0  # a glide: the body falls behind, joints work against limits
        kw.setdefault("reference", ArrayReference(walk, 120.0, emotion="joy"))
    elif env_id.startswith("EmoSim/Express-"):
        kw.setdefault("model", request.getfixturevalue("tiny_net"))
    else:
        pytest.fail(f"{env_id}: add its small test arguments to _make")
    return gym.make(env_id, **kw).unwrapped


def test_every_emosim_env_is_covered():
    assert {"EmoSim/Track-v0", "EmoSim/Express-v0"} <= set(ENV_IDS)


def _variants(env_id):
    return [{"base": "pd"}, {"base": "balance"}] if env_id.startswith("EmoSim/Track-") else [{}]


@pytest.mark.parametrize("env_id,kw", [(e, kw) for e in ENV_IDS for kw in _variants(e)],
                         ids=lambda v: v if isinstance(v, str) else ",".join(f"{k}={x}" for k, x in v.items()))
def test_observations_lie_inside_a_bounded_space(env_id, kw, request):
    env = _make(env_id, request, **kw)
    space = env.observation_space
    nu = env.model.nu
    joints = slice(5, 5 + nu)  # after root height and quaternion
    bounded = np.isfinite(space.low) & np.isfinite(space.high)
    # the space says something: quaternion, joint angles (the body's, or on base=balance the reference's),
    # contacts and the emotion code are bounded, joint angles within less than a turn
    assert bounded.sum() >= 4 + nu + 4
    assert bounded[joints].all() == (kw.get("base") != "balance")
    assert (space.high[bounded] - space.low[bounded] < 2 * np.pi).all()

    def check(obs):
        assert space.contains(obs), np.flatnonzero((obs < space.low) | (obs > space.high))
        q = env.data.qpos[env._act_qadr]  # the body itself, not only its (clipped) reading, stays inside
        assert ((q >= space.low[joints]) & (q <= space.high[joints])).all(), q - np.clip(q, space.low[joints], space.high[joints])

    obs, _ = env.reset(seed=0)
    check(obs)
    env.action_space.seed(0)
    steps = [env.action_space.sample() for _ in range(12)] + [np.ones(nu, np.float32)] * 6 + [-np.ones(nu, np.float32)] * 6
    for a in steps:  # random, then full-scale both ways: every joint driven into its limits
        obs, _, terminated, truncated, _ = env.step(a)
        check(obs)
        if terminated or truncated:
            obs, _ = env.reset()
            check(obs)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_actions_are_one_clear_error(env_id, request):
    env = _make(env_id, request)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    bad = [np.zeros((n // 2, 2)), np.zeros((1, n)), np.zeros(n + 1), np.float32(0.0), "0.5", ["a"] * n,
           [None] * n, None, np.zeros(n, complex), np.zeros(n, bool), [[0.0], [0.0, 0.0]]]
    for action in bad:
        with pytest.raises(ConfigError, match=rf"expected \({n},\) numbers in \[-1, 1\]"):
            env.step(action)
    _, _, _, _, info = env.step([0.0] * n)  # a list of numbers, or ints, is an action
    assert info["action_fixed"] is False
    _, _, _, _, info = env.step(np.zeros(n, np.int64))
    assert info["action_fixed"] is False
    env.close()
