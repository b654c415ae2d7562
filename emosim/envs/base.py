"""What both environments share: the humanoid's indices and proprioception, action sanitising, the renderer."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from emosim.constants import HUMANOID_KEYPOINT_SITES, HUMANOID_ROOT_BODY, HUMANOID_TOUCH_SENSORS
from emosim.errors import ConfigError

__all__ = ["fix_action", "PelvisCameraRenderer", "HumanoidEnvBase", "JOINT_LIMIT_SLACK_RAD"]

# MuJoCo's joint limits are soft: a joint pushed hard passes its range a little (up to 0.06 rad measured under
# random full-scale PD actions on Track-v0). The observation bound of a joint angle is its range widened by this;
# beyond it the observation is clipped (HumanoidEnvBase._bounded_obs).
JOINT_LIMIT_SLACK_RAD = 0.35


def fix_action(action, size: int) -> tuple[np.ndarray, bool]:
    """(action as float64 in [-1, 1] with NaN -> 0, whether anything was fixed).

    One check for every environment, as Gymnasium's spaces do it: the action
    must be numbers (a float, int or unsigned array, list or tensor) of shape
    exactly (size,); anything else (a (20, 2) array, strings, None, objects)
    is a ConfigError that names the expected shape. Non-finite and
    out-of-range values are repaired instead, since a learning agent produces them.
    """
    expected = f"expected ({size},) numbers in [-1, 1] (the action_space)"
    try:
        a = np.asarray(action)
    except (ValueError, TypeError):  # ragged nesting
        raise ConfigError(f"action {type(action).__name__} that is not an array; {expected}") from None
    if a.dtype.kind not in "fiu":
        raise ConfigError(f"action of dtype {a.dtype} (shape {a.shape}); {expected}")
    if a.shape != (size,):
        raise ConfigError(f"action of shape {a.shape}; {expected}")
    a = a.astype(np.float64)
    bad = ~np.isfinite(a) | (np.abs(a) > 1.0)
    if bad.any():
        a = np.clip(np.nan_to_num(a, nan=0.0, posinf=1.0, neginf=-1.0), -1.0, 1.0)
    return a, bool(bad.any())


class PelvisCameraRenderer:
    """Mixin for envs with `model`, `data`, `_pelvis`, `render_mode`, `width`, `height`:
    rgb_array frames from a free camera that follows the pelvis, opened lazily, closed by close()."""

    _renderer = None

    def render(self):
        """An RGB frame (height, width, 3) uint8, or None unless render_mode == "rgb_array"."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
            self._camera = mujoco.MjvCamera()
            self._camera.distance, self._camera.azimuth, self._camera.elevation = 3.6, 120.0, -12.0
        self._camera.lookat[:] = self.data.xpos[self._pelvis]
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render().copy()

    def close(self):
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class HumanoidEnvBase(PelvisCameraRenderer):
    """Mixin for the humanoid environments: model setup, proprioception and the divergence check.

    A subclass sets `metadata` (with "render_modes") and calls `_check_render_mode`
    and `_setup_humanoid` from its __init__.
    """

    def _check_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode {render_mode!r}; expected one of {', '.join(self.metadata['render_modes'])} or None")

    def _setup_humanoid(self, model: mujoco.MjModel, control_fps: float) -> None:
        """Model, data, control period, actuator joints and their ranges, keypoint / touch / pelvis ids."""
        self.model = model
        self.data = mujoco.MjData(model)
        dt = model.opt.timestep
        self.frame_skip = max(1, int(round(1.0 / (control_fps * dt))))
        self.control_dt = self.frame_skip * dt
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.control_dt))}
        joints = model.actuator_trnid[:, 0]
        self._act_qadr = model.jnt_qposadr[joints]
        self._act_dof = model.jnt_dofadr[joints]
        self._lo, self._hi = model.jnt_range[joints, 0], model.jnt_range[joints, 1]
        self._half = 0.5 * (self._hi - self._lo)
        self._sites = np.array([model.site(n).id for n in HUMANOID_KEYPOINT_SITES])
        self._touch = np.array([model.sensor_adr[model.sensor(n).id] for n in HUMANOID_TOUCH_SENSORS])
        self._pelvis = model.body(HUMANOID_ROOT_BODY).id

    def _proprioception(self) -> list[np.ndarray]:
        """Pelvis height, pelvis quaternion, actuated joint angles, qvel, and the four foot contacts (0/1)."""
        d = self.data
        return [d.qpos[2:3], d.qpos[3:7], d.qpos[self._act_qadr], d.qvel,
                (d.sensordata[self._touch] > 1.0).astype(np.float64)]

    def _proprioception_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of `_proprioception()`: height unbounded, quaternion in [-1, 1], each joint angle its
        range +- JOINT_LIMIT_SLACK_RAD (unbounded for a joint without limits), qvel unbounded, contacts in [0, 1]."""
        m = self.model
        limited = m.jnt_limited[m.actuator_trnid[:, 0]].astype(bool)
        q_lo = np.where(limited, self._lo - JOINT_LIMIT_SLACK_RAD, -np.inf)
        q_hi = np.where(limited, self._hi + JOINT_LIMIT_SLACK_RAD, np.inf)
        n_touch = len(self._touch)
        low = np.concatenate([[-np.inf], -np.ones(4), q_lo, np.full(m.nv, -np.inf), np.zeros(n_touch)])
        high = np.concatenate([[np.inf], np.ones(4), q_hi, np.full(m.nv, np.inf), np.ones(n_touch)])
        return low, high

    def _set_observation_space(self, low: np.ndarray, high: np.ndarray) -> None:
        """observation_space = Box(low, high) in float32; `_bounded_obs` keeps observations inside it."""
        self.observation_space = gym.spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32),
                                                dtype=np.float32)

    def _bounded_obs(self, parts: list) -> np.ndarray:
        """The float32 observation from its parts, inside observation_space.

        Only a joint angle can fall outside (every other bounded part holds by
        construction): past its range by more than JOINT_LIMIT_SLACK_RAD, which
        the position servos did not reach in any test (at most 0.06 rad); it
        reads as the bound then. (Track-v0's base="balance" leaves the body's
        angles unbounded instead: its torques pass the limits far.)
        """
        space = self.observation_space
        return np.clip(np.concatenate(parts).astype(np.float32), space.low, space.high)

    def _diverged(self) -> bool:
        """Did the last step blow up (MuJoCo's bad-qacc warning, or non-finite qpos)?"""
        return self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.isfinite(self.data.qpos).all()
