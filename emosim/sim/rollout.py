"""`Rollout`: what a tracked reference did in physics, frame by frame."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from emosim.constants import JOINT_INDEX
from emosim.errors import DataError
from emosim.io import atomic_save_npz
from emosim.npzfile import read_npz

__all__ = ["Rollout", "per_frame_error_mm", "tracking_outcome"]

_PELVIS = JOINT_INDEX["Pelvis"]


def per_frame_error_mm(pred: np.ndarray, ref: np.ndarray, root_relative: bool = False) -> np.ndarray:
    """(K,) mean keypoint distance (mm) per frame between (K, J, 3) arrays; pelvis subtracted if root_relative."""
    if root_relative:
        pred = pred - pred[:, _PELVIS:_PELVIS + 1]
        ref = ref - ref[:, _PELVIS:_PELVIS + 1]
    return np.linalg.norm(pred - ref, axis=-1).mean(axis=-1) * 1000.0


def tracking_outcome(keypoints: np.ndarray, keypoints_ref: np.ndarray, fps: float, threshold_mm: float,
                     window_s: float) -> float | None:
    """The time (s) at which the first `window_s` window's mean root-relative MPJPE passes `threshold_mm`, or None."""
    err = per_frame_error_mm(keypoints, keypoints_ref, root_relative=True)
    n = max(1, int(round(window_s * fps)))
    if err.shape[0] < n:
        means, ends = err.mean(keepdims=True), np.array([err.shape[0] - 1])
    else:
        csum = np.concatenate([[0.0], np.cumsum(err)])
        means = (csum[n:] - csum[:-n]) / n
        ends = np.arange(n - 1, err.shape[0])
    bad = np.flatnonzero(means > threshold_mm)
    return None if bad.size == 0 else float(ends[bad[0]] / fps)


@dataclasses.dataclass(frozen=True, eq=False)
class Rollout:
    """A physics rollout of a reference, sampled at the reference frame rate.

    Attributes:
        mode: "kinematic", "pd", "assist" or "balance".
        fps: frames per second of every per-frame array.
        qpos: (K, nq) simulated joint positions (K <= reference frames if it stopped early).
        qvel: (K, nv) simulated joint velocities.
        keypoints_world_m: (K, 26, 3) positions of the 26 keypoint sites.
        qpos_ref: (K, nq) the reference at the same frames.
        keypoints_ref_world_m: (K, 26, 3) keypoint sites of the reference pose.
        ctrl: (K, nu) actuator controls: target angles (rad) in pd / assist, torques (N m) in balance.
        actuator_force: (K, nu) actuator forces (N m).
        forcerange: (nu, 2) actuator force limits.
        residual_wrench: (K, 6) force (N) and torque (N m) on the pelvis in `assist`, world frame; zeros otherwise.
        push_force_n: (K, 3) external push (TrackConfig.push) at each frame, world, N; zeros otherwise.
        foot_touch_n: (K, 4) touch sensor readings (N): right foot, right toe, left foot, left toe.
        com_world_m: (K, 3) whole-body centre of mass.
        foot_corners_world_m: (K, 4, 8, 3) corners of the four foot boxes (right foot, right toe,
            left foot, left toe): their lowest points give clearance, penetration and the support polygon.
        body_weight_n: total mass times gravity.
        fell: the body fell (pelvis too low or thorax tilted past the limit).
        time_to_fall_s: time of the fall, or None.
        stop_reason: "completed", "fell", "lost tracking at T s" or "diverged at T s: ...".
        physics_steps: number of mj_step calls.
        wall_time_s: seconds the rollout took.
        qp_failures: balance-controller QP solves that failed (the previous torques were held).
        qp_seconds: wall-clock seconds the balance controller spent in its QP solver.
        tracking_threshold_mm, tracking_window_s: the tracking rule the stop_reason applied.
        sim_time_s: (K,) simulation time of each frame where the controller's reference clock was
            warped (BalanceConfig.phase_gain / phase_wait_landing): frame k is then the body when
            that clock reached the reference's frame k, and every per-frame error, the stop
            reason and `completed` are judged there (the reference at its tracked time); None
            where frame k is simulation time k / fps.
        keypoints_ref_sim_time_m: (K, 26, 3) with a warped clock, the reference's keypoints at
            each frame's simulation time instead (held at the reference's end): the error
            against them (`error_sim_time_mm`) is reported beside the tracked-time error.
        com_ref_world_m: (K, 3) the reference pose's centre of mass at the same frames (None in
            rollouts saved before it was recorded).
    """

    mode: str
    fps: float
    qpos: np.ndarray
    qvel: np.ndarray
    keypoints_world_m: np.ndarray
    qpos_ref: np.ndarray
    keypoints_ref_world_m: np.ndarray
    ctrl: np.ndarray
    actuator_force: np.ndarray
    forcerange: np.ndarray
    residual_wrench: np.ndarray
    push_force_n: np.ndarray
    foot_touch_n: np.ndarray
    com_world_m: np.ndarray
    foot_corners_world_m: np.ndarray
    body_weight_n: float
    fell: bool
    time_to_fall_s: float | None
    stop_reason: str
    physics_steps: int
    wall_time_s: float
    qp_failures: int = 0
    qp_seconds: float = 0.0
    tracking_threshold_mm: float = 100.0
    tracking_window_s: float = 1.0
    sim_time_s: np.ndarray | None = None
    keypoints_ref_sim_time_m: np.ndarray | None = None
    search_candidates: int = 0
    search_repairs: int = 0
    search_sim_s: float = 0.0
    search_settings: str = ""
    com_ref_world_m: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """Number of recorded frames K."""
        return int(self.qpos.shape[0])

    @property
    def duration_s(self) -> float:
        """Simulated duration in seconds."""
        return (self.n_frames - 1) / self.fps

    @property
    def completed(self) -> bool:
        """Reached the end of the reference, did not fall, stayed tracked."""
        return self.stop_reason == "completed"

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.duration_s / max(self.wall_time_s, 1e-9)

    def error_mm(self, root_relative: bool = False) -> np.ndarray:
        """(K,) per-frame mean keypoint error against the reference, mm (pelvis subtracted if root_relative)."""
        return per_frame_error_mm(self.keypoints_world_m, self.keypoints_ref_world_m, root_relative)

    def error_sim_time_mm(self, root_relative: bool = False) -> np.ndarray:
        """(K,) per-frame error against the reference at simulation time (`error_mm` where the clock was not warped)."""
        if self.keypoints_ref_sim_time_m is None:
            return self.error_mm(root_relative)
        return per_frame_error_mm(self.keypoints_world_m, self.keypoints_ref_sim_time_m, root_relative)

    def clock_lag_s(self) -> np.ndarray:
        """(K,) how far the reference clock was behind simulation time at each frame, s (< 0: ahead; zeros unwarped)."""
        if self.sim_time_s is None:
            return np.zeros(self.n_frames)
        return self.sim_time_s - np.arange(self.n_frames) / self.fps

    def clock_warp_mean(self) -> float:
        """Reference seconds tracked per simulated second over the rollout (1 where the clock was not warped)."""
        if self.sim_time_s is None or self.n_frames < 2 or self.sim_time_s[-1] <= 0:
            return 1.0
        return float((self.n_frames - 1) / self.fps / self.sim_time_s[-1])

    def external_force_bw(self) -> np.ndarray:
        """(K,) magnitude of every force applied from outside the body (assist wrench, pushes), in body weights."""
        total = self.residual_wrench[:, :3] + self.push_force_n
        return np.linalg.norm(total, axis=1) / self.body_weight_n

    def save(self, path: str | os.PathLike) -> Path:
        """Write every field to a .npz atomically (None as NaN)."""
        fields = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            fields[f.name] = np.asarray(np.nan if value is None else value)
        atomic_save_npz(path, **fields)
        return Path(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Rollout":
        """Read a rollout written by `save`."""
        path = Path(path)
        counts = {"search_candidates": int, "search_repairs": int, "search_sim_s": float,  # absent from older files:
                  "search_settings": str}  # 0, or "" (the controller's own settings)
        scalars = {"mode": str, "stop_reason": str, "fps": float, "body_weight_n": float, "physics_steps": int,
                   "wall_time_s": float, "qp_failures": int, "qp_seconds": float, "fell": bool, "tracking_threshold_mm": float,
                   "tracking_window_s": float, "time_to_fall_s": float, **counts}
        kinds = {str: "str", float: "float", int: "int", bool: "bool"}
        names = [f.name for f in dataclasses.fields(cls)]
        optional = ("sim_time_s", "keypoints_ref_sim_time_m", "com_ref_world_m")  # absent from older files; NaN: None
        fields = {n: kinds[scalars.get(n, float)] for n in names}
        values = read_npz(path, "rollout", fields, required=tuple(n for n in names if n not in optional and n not in counts))
        for n in optional:
            if n in values and values[n].ndim == 0:
                values[n] = None
        for n, kind in scalars.items():
            if n not in values:  # an optional count
                continue
            if values[n].ndim != 0:
                raise DataError(f"{path}: rollout field {n!r} has shape {values[n].shape}; expected a single value")
            values[n] = kind(values[n])
        if not (np.isfinite(values["fps"]) and values["fps"] > 0):
            raise DataError(f"{path}: rollout fps {values['fps']!r}; expected a positive frame rate")
        fall = float(values["time_to_fall_s"])
        values["time_to_fall_s"] = None if np.isnan(fall) else fall
        return cls(**values)
