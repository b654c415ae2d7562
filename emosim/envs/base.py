"""What both environments share: the humanoid's indices and proprioception, action sanitising, the renderer."""

from __future__ import annotations

import mujoco
import numpy as np

from emosim.constants import HUMANOID_KEYPOINT_SITES, HUMANOID_ROOT_BODY, HUMANOID_TOUCH_SENSORS
from emosim.errors import ConfigError

__all__ = ["fix_action", "PelvisCameraRenderer", "HumanoidEnvBase"]


def fix_action(action, size: int) -> tuple[np.ndarray, bool]:
    """(action as float64 in [-1, 1] with NaN -> 0, whether anything was fixed); a wrong shape raises."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (size,):
        raise ConfigError(f"action of shape {np.shape(action)}; expected ({size},)")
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

    def _proprioception_size(self) -> int:
        """Length of `_proprioception()`: 1 + 4 + nu + nv + 4."""
        return 1 + 4 + self.model.nu + self.model.nv + len(self._touch)

    def _diverged(self) -> bool:
        """Did the last step blow up (MuJoCo's bad-qacc warning, or non-finite qpos)?"""
        return self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.isfinite(self.data.qpos).all()
