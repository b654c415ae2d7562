"""`EmoSim/Track-v0`: imitate an emotion-conditioned reference motion on the humanoid."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from emosim.humanoid import finite_difference_qvel, interpolate_qpos

from emosim.constants import EMOTIONS, JOINT_INDEX
from emosim.envs.base import HumanoidEnvBase, fix_action
from emosim.errors import ConfigError
from emosim.sim.tracker import model_and_spec, reference_keypoints
from emosim.sim.balance.config import control_substeps

__all__ = ["RewardWeights", "TrackEnv", "resample_qpos"]

_END_EFFECTORS = tuple(JOINT_INDEX[n] for n in ("RightHand", "LeftHand", "RightToe", "LeftToe"))
_PELVIS = JOINT_INDEX["Pelvis"]


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the DeepMimic-style reward terms (Peng et al. 2018); they sum to the reward."""

    pose: float = 0.5
    velocity: float = 0.05
    end_effector: float = 0.15
    root: float = 0.1
    alive: float = 0.2


def resample_qpos(model, qpos: np.ndarray, fps: float, new_fps: float) -> np.ndarray:
    """Linear interpolation of a qpos sequence in time (free-joint quaternions renormalised)."""
    T = qpos.shape[0]
    t_new = np.arange(int(np.floor((T - 1) / fps * new_fps + 1e-9)) + 1) / new_fps
    return interpolate_qpos(model, qpos, np.clip(t_new * fps, 0, T - 1))


class TrackEnv(HumanoidEnvBase, gym.Env):
    """Track a reference motion (retargeted mocap or RNNPB output) with PD targets.

    The humanoid is assets/humanoid.xml (scaled to the reference's performer).
    One step is one control period of `frame_skip` physics steps (about 1/30 s);
    the reference is resampled to that rate.

    Observation (float32, shape (n,)): root height (1); root quaternion w x y z (4);
    hinge angles (40, rad); joint velocities (46); foot contacts (4: right foot,
    right toe, left foot, left toe; 1 if the touch sensor reads > 1 N); for each
    offset k in `lookahead` the reference k steps ahead: its hinge angles (40),
    its root position minus the current root position (3, m, world) and its
    root quaternion (4); the reference phase in [0, 1] (1); the emotion code
    (the PB vector given as `pb`, in [0, 1], else a one-hot of the reference's
    emotion over emosim.constants.EMOTIONS).
    observation_space bounds what is bounded: quaternions in [-1, 1], hinge
    angles in their joint range widened by `JOINT_LIMIT_SLACK_RAD` (MuJoCo's
    limits are soft; an angle beyond reads as the bound), or the reference's
    own span where that is wider; contacts, phase and code in [0, 1];
    heights, velocities and root offsets are unbounded, and so are the body's
    own hinge angles on base="balance" (its torques pass the soft limits by
    up to 0.6 rad at the default action scale).

    Action (Box(-1, 1, (40,))), by `base`:

    - base="pd" (default): PD target offsets from the next reference pose, scaled to
      each joint's range: target = q_ref + action * action_scale * half range,
      clipped to the range. The body has no balance of its own: walks fall.
    - base="balance": a torque residual on top of the balance controller
      (emosim.sim.balance), which drives a motor-actuated variant of the humanoid
      and keeps it walking by itself: tau = tau_controller + action * action_scale *
      force limit, clipped to the force range. A zero action is the controller alone,
      so an agent learns corrections (style, accuracy) instead of balance from scratch.

    NaN actions are replaced by 0 and out-of-range actions clipped;
    info["action_fixed"] says so. An action of another shape, or not numbers,
    is a ConfigError naming the expected shape.

    Reward: the weighted sum of pose exp(-2 |q - q_ref|^2), velocity
    exp(-0.1 |qd - qd_ref|^2), end-effector exp(-40 sum |p_e - p_e_ref|^2) (hands
    and toes relative to the pelvis), root exp(-10 |root - root_ref|^2) and an
    alive bonus; each weighted term is in info["reward_<name>"] and they add up to
    the reward, which lies in [0, 1].

    Termination: the pelvis drops below `fall_height_ratio` of the reference's,
    the mean keypoint error passes `max_keypoint_error_m`, or the physics
    diverges (info["termination_reason"]). Truncation: the reference runs out.
    Episodes start at a random phase of the reference (reference state
    initialisation) unless reset(options={"phase": p}) fixes it. The time limit
    comes from the TimeLimit wrapper of gymnasium.make.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        reference: Any = None,
        pb: np.ndarray | None = None,
        emotion: str | None = None,
        control_fps: float = 30.0,
        lookahead: tuple[int, ...] = (1, 3, 8),
        action_scale: float = 0.25,
        fall_height_ratio: float = 0.6,
        max_keypoint_error_m: float = 0.35,
        reward_weights: RewardWeights = RewardWeights(),
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        base: str = "pd",
        balance_config: Any = None,
    ):
        self._check_render_mode(render_mode)
        if base not in ("pd", "balance"):
            raise ConfigError(f"base {base!r}: expected 'pd' or 'balance'")
        self.base = base
        if reference is None:
            from emosim.envs.references import default_reference

            reference = default_reference()
        elif isinstance(reference, (str, bytes)) or hasattr(reference, "__fspath__"):
            from retarget import Reference

            reference = Reference.load(reference)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.lookahead = tuple(int(k) for k in lookahead)
        if not self.lookahead or min(self.lookahead) < 1:
            raise ConfigError(f"lookahead {lookahead!r}: expected positive step offsets")
        self.action_scale = float(action_scale)
        self.fall_height_ratio = float(fall_height_ratio)
        self.max_keypoint_error_m = float(max_keypoint_error_m)
        self.weights = reward_weights

        model, spec = model_and_spec(reference)
        qpos_ref = np.asarray(reference.qpos, dtype=np.float64)
        if base == "balance":
            from emosim.sim.balance import BalanceConfig, ControlReference, balance_model

            self.balance_config = balance_config if balance_config is not None else BalanceConfig()
            model = balance_model(spec)
            self._substeps = control_substeps(self.balance_config.control_hz, model.opt.timestep)  # refused here, not at a reset
            self._control_reference = ControlReference(model, qpos_ref, float(reference.fps),
                                                       getattr(reference, "contacts", None), self.balance_config)
            self._controller = None
        self._setup_humanoid(model, control_fps)
        self.qpos_ref = resample_qpos(self.model, qpos_ref, float(reference.fps), 1.0 / self.control_dt)
        if self.qpos_ref.shape[0] < 3:
            raise ConfigError(f"reference too short: {qpos_ref.shape[0]} frames; need at least 3 control steps")
        self.qvel_ref = finite_difference_qvel(self.model, self.qpos_ref, 1.0 / self.control_dt)
        self.kp_ref = reference_keypoints(self.model, self.qpos_ref)

        if pb is not None:
            self.code = np.asarray(pb, dtype=np.float64).ravel()
        else:
            emotion = emotion or getattr(reference, "emotion", None)
            self.code = np.array([1.0 if e == emotion else 0.0 for e in EMOTIONS])
        if not (np.isfinite(self.code).all() and (self.code >= 0).all() and (self.code <= 1).all()):
            raise ConfigError(f"pb {pb!r}: expected finite numbers in [0, 1] (a PB vector)")

        nu = self.model.nu
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)
        # Joint angles, the body's and the reference's, lie in the joint ranges (+ slack) or the reference's own
        # span: the body starts each episode in a reference pose, even one past the limits.
        ref_q = self.qpos_ref[:, self._act_qadr]
        low, high = self._proprioception_bounds()
        joints = slice(5, 5 + nu)
        low[joints], high[joints] = np.minimum(low[joints], ref_q.min(0)), np.maximum(high[joints], ref_q.max(0))
        ref_lo = np.concatenate([low[joints], np.full(3, -np.inf), -np.ones(4)])
        ref_hi = np.concatenate([high[joints], np.full(3, np.inf), np.ones(4)])
        if base == "balance":  # torque residuals on joints with light damping pass the soft limits far (0.6 rad)
            low[joints], high[joints] = -np.inf, np.inf
        k = len(self.lookahead)
        self._set_observation_space(
            np.concatenate([low, np.tile(ref_lo, k), [0.0], np.zeros(self.code.size)]),
            np.concatenate([high, np.tile(ref_hi, k), [1.0], np.ones(self.code.size)]))
        self._t = 0

    # ----------------------------------------------------------------- helpers
    def _ref_index(self, offset: int = 0) -> int:
        return min(self._t + offset, self.qpos_ref.shape[0] - 1)

    def _obs(self) -> np.ndarray:
        d = self.data
        parts = self._proprioception()
        for k in self.lookahead:
            ref = self.qpos_ref[self._ref_index(k)]
            parts += [ref[self._act_qadr], ref[:3] - d.qpos[:3], ref[3:7]]
        parts += [np.array([self._ref_index() / (self.qpos_ref.shape[0] - 1)]), self.code]
        return self._bounded_obs(parts)

    def _rewards(self) -> dict[str, float]:
        d, t = self.data, self._ref_index()
        q_err = d.qpos[self._act_qadr] - self.qpos_ref[t, self._act_qadr]
        v_err = d.qvel[self._act_dof] - self.qvel_ref[t, self._act_dof]
        kp = d.site_xpos[self._sites]
        ee = kp[list(_END_EFFECTORS)] - kp[_PELVIS]
        ee_ref = self.kp_ref[t, list(_END_EFFECTORS)] - self.kp_ref[t, _PELVIS]
        root_err = d.qpos[:3] - self.qpos_ref[t, :3]
        w = self.weights
        return {
            "reward_pose": w.pose * float(np.exp(-2.0 * np.sum(q_err**2))),
            "reward_velocity": w.velocity * float(np.exp(-0.1 * np.sum(v_err**2))),
            "reward_end_effector": w.end_effector * float(np.exp(-40.0 * np.sum((ee - ee_ref) ** 2))),
            "reward_root": w.root * float(np.exp(-10.0 * np.sum(root_err**2))),
            "reward_alive": w.alive,
        }

    # --------------------------------------------------------------------- API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start at a random (or the given options["phase"]) frame of the reference, in its state."""
        super().reset(seed=seed)
        last_start = max(self.qpos_ref.shape[0] - 2, 0)
        if options and "phase" in options:
            phase = float(options["phase"])
            if not 0.0 <= phase <= 1.0:
                raise ConfigError(f"options['phase'] {phase}: expected a value in [0, 1]")
            self._t = int(round(phase * last_start))
        else:
            self._t = int(self.np_random.integers(0, last_start + 1))
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.qpos_ref[self._t]
        self.data.qvel[:] = self.qvel_ref[self._t]
        if self.base == "balance":
            from emosim.sim.balance import BalanceController

            self.data.qvel[:] = self._control_reference.qvel[self._control_reference.frame(self._t * self.control_dt)]
            self._controller = BalanceController(self.model, self._control_reference, self.balance_config)
            self.data.ctrl[:] = 0.0
        else:
            self.data.ctrl[:] = self.qpos_ref[self._t, self._act_qadr]
        mujoco.mj_forward(self.model, self.data)
        return self._obs(), {"frame": self._t}

    def _step_balance(self, a: np.ndarray) -> None:
        """One control period of the balance controller with the agent's torque residual added."""
        m, d = self.model, self.data
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        residual = a * self.action_scale * np.maximum(np.abs(lo), np.abs(hi))
        t0 = self._t * self.control_dt
        for k in range(self.frame_skip):
            mujoco.mj_step1(m, d)
            if k % self._substeps == 0:
                tau = self._controller.compute(d, t0 + k * m.opt.timestep)
            d.ctrl[:] = np.clip(tau + residual, lo, hi)
            mujoco.mj_step2(m, d)

    def step(self, action):
        """Apply the action for one control period; returns (obs, reward, terminated, truncated, info)."""
        a, fixed = fix_action(action, self.model.nu)
        info: dict[str, Any] = {"action_fixed": fixed}
        if self.base == "balance":
            self._step_balance(a)
            info["qp_failures"] = self._controller.qp_failures
        else:
            target = self.qpos_ref[self._ref_index(1), self._act_qadr] + a * self.action_scale * self._half
            self.data.ctrl[:] = np.clip(target, self._lo, self._hi)
            mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._t += 1
        terminated, reason = False, None
        if self._diverged():
            terminated, reason = True, "diverged"
            mujoco.mj_resetData(self.model, self.data)
            self.data.qpos[:] = self.qpos_ref[self._ref_index()]
            mujoco.mj_forward(self.model, self.data)
        rewards = self._rewards()
        t = self._ref_index()
        kp_err = float(np.linalg.norm(self.data.site_xpos[self._sites] - self.kp_ref[t], axis=1).mean())
        if not terminated and self.data.xpos[self._pelvis, 2] < self.fall_height_ratio * self.qpos_ref[t, 2]:
            terminated, reason = True, "fell"
        elif not terminated and kp_err > self.max_keypoint_error_m:
            terminated, reason = True, "tracking_error"
        if terminated:
            rewards = {k: 0.0 for k in rewards}
        reward = float(sum(rewards.values()))
        truncated = not terminated and self._t >= self.qpos_ref.shape[0] - 1
        info.update(rewards)
        info.update({"frame": self._t, "keypoint_error_m": kp_err, "termination_reason": reason})
        return self._obs(), reward, terminated, truncated, info
