"""`ControlReference`: what the balance controller tracks, precomputed once per reference.

The reference qpos is resampled (slow mocap), low-passed and differentiated, then every
quantity a task needs (centre of mass, pelvis / thorax / foot poses with their velocities
and accelerations, the contact schedule and the swing phases) is computed per frame by
forward kinematics, so a control step only interpolates.
"""

from __future__ import annotations

import mujoco
import numpy as np

from emosim.constants import HUMANOID_ROOT_BODY
from emosim.contact import true_runs
from emosim.errors import ShapeError
from emosim.humanoid import finite_difference_qvel
from emosim.sim.balance.config import BalanceConfig
from emosim.sim.balance.model import box_bottom_corners

__all__ = ["ControlReference", "FOOT_BODIES", "TRACKED_BODIES", "BOX_FOOT"]

#: The foot bodies (the boxes' parents carry the toes), right then left.
FOOT_BODIES: tuple[str, str] = ("right_foot", "left_foot")
#: Bodies whose reference pose the tasks read.
TRACKED_BODIES: tuple[str, ...] = (HUMANOID_ROOT_BODY, "thorax") + FOOT_BODIES
#: Which foot (0 right, 1 left) each of HUMANOID_FOOT_GEOMS belongs to.
BOX_FOOT: tuple[int, ...] = (0, 0, 1, 1)


def _resample(model: mujoco.MjModel, qpos: np.ndarray, fps: float, new_fps: float) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    T = qpos.shape[0]
    duration = (T - 1) / fps
    t_new = np.arange(int(np.floor(duration * new_fps + 1e-9)) + 1) / new_fps
    q = np.array(qpos)
    for t in range(1, T):  # one quaternion hemisphere, so the spline does not swing through -q
        if np.dot(q[t, 3:7], q[t - 1, 3:7]) < 0:
            q[t, 3:7] *= -1
    out = CubicSpline(np.arange(T) / fps, q, axis=0)(t_new) if T >= 3 else np.stack(
        [np.interp(t_new, np.arange(T) / fps, q[:, k]) for k in range(q.shape[1])], axis=1)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


def _lowpass(qpos: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    if cutoff_hz >= 0.45 * fps or qpos.shape[0] < 8:
        return np.array(qpos)
    b, a = butter(2, cutoff_hz / (0.5 * fps))
    q = np.array(qpos)
    for t in range(1, q.shape[0]):
        if np.dot(q[t, 3:7], q[t - 1, 3:7]) < 0:
            q[t, 3:7] *= -1
    out = filtfilt(b, a, q, axis=0, padtype="odd", padlen=min(3 * len(b) * 4, q.shape[0] - 1))
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


def _landing_frames(down: np.ndarray) -> np.ndarray:
    """(T,) for each frame of a run of False in `down` (a swing), the frame that run ends at (the
    touch-down: the first frame down again, T - 1 for a swing that lasts to the end); -1 where down."""
    out = np.full(down.shape[0], -1, dtype=int)
    for k, e in true_runs(~np.asarray(down, dtype=bool)):
        out[k:e] = min(e, down.shape[0] - 1)
    return out


def _runs_phase(down: np.ndarray) -> np.ndarray:
    """(T,) swing phase in (0, 1) over each run of False in `down`; NaN where down."""
    phase = np.full(down.shape[0], np.nan)
    for k, e in true_runs(~np.asarray(down, dtype=bool)):
        phase[k:e] = (np.arange(e - k) + 1.0) / (e - k + 1.0)
    return phase


class ControlReference:
    """A reference motion prepared for the balance controller.

    Args:
        model: the humanoid (any actuator type: only kinematics and masses are read).
        qpos: (T, nq) reference positions at `fps`.
        fps: frame rate, Hz.
        contacts: (T, 4) stance flags (right foot, right toe, left foot, left toe), as
            retarget.Reference.contacts; None: the schedule comes from the reference heights alone.
        config: cut-off, resampling and schedule thresholds.

    Attributes (per frame of the prepared rate `fps`, T frames):
        qpos, qvel, qacc: filtered reference and its derivatives (nq / nv wide).
        com, com_vel, com_acc: (T, 3) the centre of mass the controller tracks, world, m: the
            re-planned path (config.com_plan, emosim.sim.balance.complan) or the reference's own.
        com_reference: (T, 3) the reference's own centre of mass.
        angmom: (T, 3) the reference's angular momentum about its centre of mass, kg m^2/s.
        pos, quat, lin, ang, lin_acc, ang_acc: dicts over TRACKED_BODIES of (T, 3) / (T, 4) body
            origin, orientation (w x y z), linear and angular velocity and acceleration, world.
        box_low: (T, 4) height of each foot box's lowest corner, m.
        corner_height: (T, 4, 4) height of each box's four bottom corners, m.
        corner_xy: (T, 4, 4, 2) their horizontal positions, world, m.
        stance: (T, 4) the controller's schedule: a box may carry weight...
        corner_down: (T, 4, 4) ... through those of its corners the reference keeps within
            release_height_m of the floor (the heel corners of a foot rolling onto its toes
            are released while its front corners still push).
        swing_phase: (T, 2) phase in (0, 1) of each foot's swing (NaN while the foot is down).
        landing_frame: (T, 2) the frame each foot's swing ends at (its touch-down; -1 while down).
    """

    def __init__(self, model: mujoco.MjModel, qpos: np.ndarray, fps: float, contacts: np.ndarray | None = None,
                 config: BalanceConfig = BalanceConfig()):
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.ndim != 2 or qpos.shape[1] != model.nq or qpos.shape[0] < 2:
            raise ShapeError("reference qpos", f"(T >= 2, {model.nq})", qpos.shape)
        T0, fps0 = qpos.shape[0], float(fps)
        if contacts is not None:
            contacts = np.asarray(contacts, dtype=bool)
            if contacts.shape != (T0, 4):
                raise ShapeError("reference contacts", f"({T0}, 4)", contacts.shape)
        if fps0 < config.resample_hz:
            qpos = _resample(model, qpos, fps0, config.resample_hz)
            fps = config.resample_hz
        self.fps = float(fps)
        self.qpos = _lowpass(qpos, self.fps, config.cutoff_hz)
        T = self.T = self.qpos.shape[0]
        self.duration_s = (T - 1) / self.fps
        self.qvel = finite_difference_qvel(model, self.qpos, self.fps)
        self.qacc = np.gradient(self.qvel, 1.0 / self.fps, axis=0)

        data = mujoco.MjData(model)
        ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in TRACKED_BODIES}
        self.body_ids = ids
        geoms, corners = box_bottom_corners(model)
        self.pos = {n: np.zeros((T, 3)) for n in ids}
        self.quat = {n: np.zeros((T, 4)) for n in ids}
        self.lin = {n: np.zeros((T, 3)) for n in ids}
        self.ang = {n: np.zeros((T, 3)) for n in ids}
        self.com = np.zeros((T, 3))
        self.angmom = np.zeros((T, 3))
        self.corner_height = np.zeros((T, 4, 4))
        self.corner_xy = np.zeros((T, 4, 4, 2))
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        for t in range(T):
            data.qpos[:] = self.qpos[t]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            self.com[t] = data.subtree_com[ids[HUMANOID_ROOT_BODY]]
            data.qvel[:] = self.qvel[t]
            mujoco.mj_comVel(model, data)
            mujoco.mj_subtreeVel(model, data)
            self.angmom[t] = data.subtree_angmom[ids[HUMANOID_ROOT_BODY]]
            for n, b in ids.items():
                self.pos[n][t] = data.xpos[b]
                self.quat[n][t] = data.xquat[b]
                mujoco.mj_jacBody(model, data, jacp, jacr, b)
                self.lin[n][t] = jacp @ self.qvel[t]
                self.ang[n][t] = jacr @ self.qvel[t]
            rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
            world = data.geom_xpos[geoms][:, None] + np.einsum("gij,gcj->gci", rot, corners)  # (4, 4, 3)
            self.corner_height[t], self.corner_xy[t] = world[..., 2], world[..., :2]
        self.box_low = self.corner_height.min(axis=2)
        for n in ids:  # one hemisphere per body: interpolation never crosses -q
            q = self.quat[n]
            flip = np.cumprod(np.where(np.einsum("ij,ij->i", q[1:], q[:-1]) < 0, -1.0, 1.0))
            q[1:] *= flip[:, None]
        dt = 1.0 / self.fps
        self.com_vel = np.gradient(self.com, dt, axis=0)
        self.com_acc = np.gradient(self.com_vel, dt, axis=0)
        self.lin_acc = {n: np.gradient(v, dt, axis=0) for n, v in self.lin.items()}
        self.ang_acc = {n: np.gradient(v, dt, axis=0) for n, v in self.ang.items()}

        # The schedule: the reference's flags (nearest source frame), or a box near the floor on a slow foot.
        if contacts is None:
            flags = np.zeros((T, 4), dtype=bool)
        else:
            src = np.minimum(np.round(np.arange(T) / self.fps * fps0).astype(int), T0 - 1)
            flags = contacts[src]
        # Slow: the foot (its ankle) moves slower than stance_speed_mps. Judging each box by its own
        # lowest corner instead keeps a pushing-off toe box down too long (measured: two Bandai walks
        # that complete with this rule fall with that one).
        slow = np.stack([np.linalg.norm(self.lin[FOOT_BODIES[BOX_FOOT[b]]][:, :2], axis=1) < config.stance_speed_mps
                         for b in range(4)], axis=1)
        # A corner the reference lifts within `release_lead_s` is let go already: a heel held down
        # to the last frame must be jerked off the floor while the reference's foot already rolls.
        lead = int(round(config.release_lead_s * self.fps))
        ahead = np.concatenate([self.corner_height[lead:], np.repeat(self.corner_height[-1:], lead, axis=0)])
        self.corner_down = (self.corner_height < config.release_height_m) & (ahead < config.release_height_m)
        self.stance = (flags | ((self.box_low < config.stance_height_m) & slow)) & self.corner_down.any(axis=2)
        if config.bridge_flight:
            # A frame with no box in stance while the reference still has a corner on the floor is a
            # push-off the speed rule let go too early (a walk has no flight): those boxes bear weight.
            gap = ~self.stance.any(axis=1) & self.corner_down.any(axis=(1, 2))
            self.stance[gap] = self.corner_down[gap].any(axis=2)
        if config.stance_gap_s > 0:
            self._bridge_gaps(int(round(config.stance_gap_s * self.fps)))
        foot_down = [self.stance[:, 2 * s] | self.stance[:, 2 * s + 1] for s in range(2)]
        self.swing_phase = np.stack([_runs_phase(d) for d in foot_down], axis=1)
        self.landing_frame = np.stack([_landing_frames(d) for d in foot_down], axis=1)
        self.com_reference = self.com.copy()
        if config.com_plan:
            from emosim.sim.balance.complan import plan_com

            ldot = None
            if config.com_plan_angmom:
                mass = float(model.body_subtreemass[ids[HUMANOID_ROOT_BODY]])
                ldot = np.gradient(self.angmom, dt, axis=0) / mass
            self.com = plan_com(model, self.qpos, self.fps, self.stance, self.com_reference, margin_m=config.com_margin_m,
                                angmom_rate_per_kg=ldot)
            self.com_vel = np.gradient(self.com, dt, axis=0)
            self.com_acc = np.gradient(self.com_vel, dt, axis=0)
        self._pack()

    def _bridge_gaps(self, n: int) -> None:
        """A box let go for fewer than n frames between two stances (a heel the reference lifts a few
        mm mid-stance) stays in stance through the gap, on the corners it had down just before."""
        for b in range(4):
            for k, e in true_runs(~self.stance[:, b]):
                if 0 < k and e < self.T and e - k < n:
                    self.stance[k:e, b] = True
                    self.corner_down[k:e, b] = self.corner_down[k - 1, b]

    def _pack(self) -> None:
        """One (T, D) array of every interpolated quantity, so a control step interpolates once."""
        parts: list[tuple[str, np.ndarray]] = [("qpos", self.qpos), ("qvel", self.qvel), ("qacc", self.qacc),
                                               ("com", self.com), ("com_vel", self.com_vel), ("com_acc", self.com_acc),
                                               ("angmom", self.angmom)]
        for n in self.body_ids:
            parts += [(f"{n}.pos", self.pos[n]), (f"{n}.quat", self.quat[n]), (f"{n}.lin", self.lin[n]),
                      (f"{n}.ang", self.ang[n]), (f"{n}.lin_acc", self.lin_acc[n]), (f"{n}.ang_acc", self.ang_acc[n])]
        self._slices: dict[str, slice] = {}
        start = 0
        for name, arr in parts:
            self._slices[name] = slice(start, start + arr.shape[1])
            start += arr.shape[1]
        self._packed = np.concatenate([arr for _, arr in parts], axis=1)

    def sample(self, t: float) -> dict[str, np.ndarray]:
        """Every quantity at time t, linearly interpolated (quaternions re-normalised): name -> array.

        Names: qpos, qvel, qacc, com, com_vel, com_acc, angmom and, per tracked body B, "B.pos",
        "B.quat", "B.lin", "B.ang", "B.lin_acc", "B.ang_acc".
        """
        i, w = self.index(t)
        row = (1.0 - w) * self._packed[i] + w * self._packed[i + 1]
        out = {name: row[sl] for name, sl in self._slices.items()}
        for n in self.body_ids:
            q = out[f"{n}.quat"]
            out[f"{n}.quat"] = q / np.linalg.norm(q)
        return out

    def index(self, t: float) -> tuple[int, float]:
        """Frame i and weight w in [0, 1) so that time t lies between frames i and i + 1."""
        s = min(max(t * self.fps, 0.0), self.T - 1 - 1e-9)
        i = int(s)
        return i, s - i

    def frame(self, t: float) -> int:
        """The nearest frame to time t."""
        return int(min(max(round(t * self.fps), 0), self.T - 1))
