"""`EmoSim/Express-v0`: move so that the RNNPB recogniser reads a target emotion in the motion."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from emosim.constants import EMOTIONS
from emosim.envs.base import HumanoidEnvBase, fix_action
from emosim.errors import ConfigError

__all__ = ["ExpressEnv", "ExpressWeights", "default_recognizer_model"]


@dataclasses.dataclass(frozen=True)
class ExpressWeights:
    """Weights of the Express-v0 reward terms; they sum to the reward."""

    pb: float = 0.6
    upright: float = 0.2
    alive: float = 0.2


def default_recognizer_model(behaviour: str = "stand", seed: int = 0):
    """An RNNPB trained (fast preset) on the synthetic clips of `behaviour`, cached on disk."""
    from emosim.data.synth import synth_clip
    from emosim.model.cached import train_cached
    from emosim.model import get_preset

    clips = [synth_clip(e, behaviour, take=k, seed=seed, duration_s=4.0) for e in EMOTIONS for k in (0, 1)]
    model, _ = train_cached(clips, get_preset("fast"), name=f"express_{behaviour}")
    return model


class ExpressEnv(HumanoidEnvBase, gym.Env):
    """Express an emotion: the reward is how close the RNNPB recogniser's PB of the
    agent's own recent motion comes to a target PB (a trained emotion or a midpoint).

    Each step the 26 keypoint sites of the humanoid are streamed into an
    `emosim.model.StreamingRecognizer` (the network's recognition mode, PB
    updated over a sliding window); no reference motion is given.

    Observation (float32): root height (1); root quaternion (4); hinge angles
    (40, rad); joint velocities (46); foot contacts (4); the target PB (P); the
    recognised PB (P); the recogniser's confidence (1). observation_space
    bounds the quaternion in [-1, 1], each hinge angle to its joint range
    widened by `JOINT_LIMIT_SLACK_RAD` (an angle beyond reads as the bound),
    contacts, PBs and the confidence to [0, 1]; height and velocities are unbounded.

    Action (Box(-1, 1, (40,))): PD targets around the standing pose, target =
    q_stand + action * action_scale * half range, clipped to the joint range.
    NaN / out-of-range actions are replaced / clipped (info["action_fixed"]);
    another shape, or not numbers, is a ConfigError naming the expected shape.

    Reward: pb exp(-|pb - pb_target|^2 / (2 sigma^2)) + upright (thorax up-axis
    dot world up, floored at 0) + alive; weighted terms in info["reward_*"], summing
    to the reward (in [0, 1]).

    Termination: the pelvis drops below `fall_height_ratio` of its starting height,
    or the physics diverges (info["termination_reason"]). Time limit: the
    TimeLimit wrapper of gymnasium.make (600 steps, 20 s).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        model: Any = None,
        target: str | np.ndarray = "joy",
        behaviour: str = "stand",
        action_scale: float = 0.3,
        sigma: float = 0.15,
        fall_height_ratio: float = 0.6,
        reward_weights: ExpressWeights = ExpressWeights(),
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ):
        from emosim.humanoid import load_model
        from emosim.model import StreamingRecognizer, load_checkpoint, pb_targets

        self._check_render_mode(render_mode)
        if model is None:
            model = default_recognizer_model(behaviour)
        elif isinstance(model, (str, bytes)) or hasattr(model, "__fspath__"):
            model, _ = load_checkpoint(model)
        if model.encoder.view != "full":
            raise ConfigError("Express-v0 needs a network trained on the 26-joint (full) view")
        self.net = model
        self._recognizer_cls = StreamingRecognizer
        named = dict(pb_targets(model, "trained") + pb_targets(model, "midpoints"))
        if isinstance(target, str):
            if target not in named:
                raise ConfigError(f"unknown target {target!r}; expected one of {', '.join(named)} or a PB vector")
            self.target_name, self.target_pb = target, named[target]
        else:
            self.target_pb = np.asarray(target, dtype=np.float64).ravel()
            self.target_name = "pb_" + "_".join(f"{v:.2f}" for v in self.target_pb)
            if (self.target_pb.shape != (model.net.pb_size,) or not np.isfinite(self.target_pb).all()
                    or (self.target_pb < 0).any() or (self.target_pb > 1).any()):
                raise ConfigError(f"target PB {target!r}: expected {model.net.pb_size} finite values in [0, 1]")
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self.action_scale, self.sigma = float(action_scale), float(sigma)
        self.fall_height_ratio, self.weights = float(fall_height_ratio), reward_weights

        self._setup_humanoid(load_model(), model.encoder.fps)
        self._stand = self.model.qpos0[self._act_qadr].copy()
        self._thorax = self.model.body("thorax").id
        P = self.target_pb.size
        nu = self.model.nu
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)
        low, high = self._proprioception_bounds()
        self._set_observation_space(np.concatenate([low, np.zeros(2 * P + 1)]),
                                    np.concatenate([high, np.ones(2 * P + 1)]))
        self._pb, self._conf, self._emotion = self.net.pb.mean(0), 0.0, None

    def _obs(self) -> np.ndarray:
        return self._bounded_obs(self._proprioception() + [self.target_pb, self._pb, [self._conf]])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Stand in the neutral pose (small random joint perturbation); restart the recogniser."""
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        noise = self.np_random.normal(0.0, 0.02, size=self._act_qadr.size)
        self.data.qpos[self._act_qadr] = np.clip(self._stand + noise, self._lo, self._hi)
        self.data.ctrl[:] = self.data.qpos[self._act_qadr]
        mujoco.mj_forward(self.model, self.data)
        self._start_height = float(self.data.xpos[self._pelvis, 2])
        self._recognizer = self._recognizer_cls(self.net)
        step = self._recognizer.push(self.data.site_xpos[self._sites])
        self._pb, self._conf, self._emotion = step.pb, step.confidence, step.emotion
        return self._obs(), {"target": self.target_name}

    def step(self, action):
        """One control period; the recogniser reads the new pose; returns the Gymnasium 5-tuple."""
        a, fixed = fix_action(action, self.model.nu)
        self.data.ctrl[:] = np.clip(self._stand + a * self.action_scale * self._half, self._lo, self._hi)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        terminated, reason = False, None
        if self._diverged():
            terminated, reason = True, "diverged"
            mujoco.mj_resetData(self.model, self.data)
            mujoco.mj_forward(self.model, self.data)
        else:
            step = self._recognizer.push(self.data.site_xpos[self._sites])
            self._pb, self._conf, self._emotion = step.pb, step.confidence, step.emotion
            if self.data.xpos[self._pelvis, 2] < self.fall_height_ratio * self._start_height:
                terminated, reason = True, "fell"
        w = self.weights
        dist = float(np.linalg.norm(self._pb - self.target_pb))
        upright = max(0.0, float(self.data.xmat[self._thorax, 8]))
        rewards = {
            "reward_pb": w.pb * float(np.exp(-dist**2 / (2 * self.sigma**2))),
            "reward_upright": w.upright * upright,
            "reward_alive": w.alive,
        }
        if terminated:
            rewards = {k: 0.0 for k in rewards}
        info = {**rewards, "action_fixed": fixed, "pb": self._pb.copy(), "pb_distance": dist,
                "recognised": self._emotion, "termination_reason": reason}
        return self._obs(), float(sum(rewards.values())), terminated, False, info
