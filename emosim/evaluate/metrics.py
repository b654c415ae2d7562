"""Plausibility measures on a physics rollout (and on the reference it tracked).

Each function takes arrays in SI units and returns plain floats, so the report
is just a dictionary of them.
"""

from __future__ import annotations

import numpy as np

from emosim.constants import JOINT_INDEX
from emosim.contact import point_in_hull, touching

__all__ = [
    "mpjpe_mm",
    "acceleration_error",
    "normalised_jerk",
    "com_support_fraction",
    "inverse_dynamics_root_residual",
    "joint_limit_violations",
    "point_in_hull",
]

_PELVIS = JOINT_INDEX["Pelvis"]


def mpjpe_mm(pred: np.ndarray, ref: np.ndarray, root_relative: bool = False) -> float:
    """Mean per-joint position error (mm) between (T, J, 3) arrays."""
    if root_relative:
        pred = pred - pred[:, _PELVIS : _PELVIS + 1]
        ref = ref - ref[:, _PELVIS : _PELVIS + 1]
    return float(np.linalg.norm(pred - ref, axis=-1).mean() * 1000.0)


def _acc(points: np.ndarray, fps: float) -> np.ndarray:
    return (points[2:] - 2 * points[1:-1] + points[:-2]) * fps**2


def acceleration_error(pred: np.ndarray, ref: np.ndarray, fps: float) -> float:
    """Mean norm of the keypoint acceleration difference (m/s^2)."""
    if pred.shape[0] < 3:
        return 0.0
    return float(np.linalg.norm(_acc(pred, fps) - _acc(ref, fps), axis=-1).mean())


def normalised_jerk(points: np.ndarray, fps: float) -> float:
    """Dimensionless jerk, mean over keypoints: sqrt(0.5 * int |j|^2 dt * D^5 / L^2).

    D is the duration and L the path length of each point (Hogan & Sternad's
    normalisation), so it compares clips of any length and speed; larger = jerkier.
    """
    if points.shape[0] < 5:
        return 0.0
    dt = 1.0 / fps
    jerk = np.diff(points, n=3, axis=0) / dt**3
    duration = (points.shape[0] - 1) * dt
    length = np.linalg.norm(np.diff(points, axis=0), axis=-1).sum(axis=0)
    integral = (np.linalg.norm(jerk, axis=-1) ** 2).sum(axis=0) * dt
    keep = length > 1e-3
    if not keep.any():
        return 0.0
    return float(np.sqrt(0.5 * integral[keep] * duration**5 / length[keep] ** 2).mean())


def com_support_fraction(com: np.ndarray, foot_corners: np.ndarray) -> float:
    """Fraction of frames whose centre of mass (ground projection) is over the support polygon.

    The polygon is the convex hull of the foot-box corners touching the floor.
    """
    inside = 0
    for t in range(com.shape[0]):
        corners = foot_corners[t].reshape(-1, 3)
        down = corners[touching(corners[:, 2]), :2]
        inside += point_in_hull(com[t, :2], down)
    return inside / max(com.shape[0], 1)


def _cone_distance(force: np.ndarray, mu: float) -> np.ndarray:
    """Distance of (T, 3) forces from the friction cone {f_z >= 0, |f_xy| <= mu f_z}."""
    r = np.linalg.norm(force[:, :2], axis=1)
    z = force[:, 2]
    inside = r <= mu * z
    polar = mu * r <= -z  # in the polar cone: the nearest cone point is the apex
    # Otherwise the nearest point is on the cone surface.
    surface = np.abs(r - mu * z) / np.sqrt(1 + mu**2)
    return np.where(inside, 0.0, np.where(polar, np.linalg.norm(force, axis=1), surface))


def inverse_dynamics_root_residual(model, qpos: np.ndarray, qvel: np.ndarray, fps: float,
                                   foot_corners: np.ndarray | None = None, mu: float = 1.0) -> dict[str, float]:
    """Force from nowhere: the external force the reference needs beyond what the floor can give.

    Inverse dynamics without contacts (mj_inverse) gives the force the whole body
    needs on its free root, i.e. m (a_com - g). When a foot touches the floor
    (`foot_corners` within 5 mm of it) the floor can supply any force inside its
    friction cone; the residual is the distance to that cone. With no foot down
    all of it is residual. Divided by body weight: 0 for a plausible motion, 1 for
    a body held up from nowhere.
    """
    import mujoco

    T = qpos.shape[0]
    if T < 3:
        return {"root_residual_force_bw_mean": 0.0, "root_residual_force_bw_max": 0.0}
    data = mujoco.MjData(model)
    qacc = np.gradient(qvel, 1.0 / fps, axis=0)
    weight = float(model.body_subtreemass[0] * np.linalg.norm(model.opt.gravity))
    needed = np.empty((T, 3))
    saved = model.opt.disableflags
    model.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    try:
        for t in range(T):
            data.qpos[:], data.qvel[:], data.qacc[:] = qpos[t], qvel[t], qacc[t]
            mujoco.mj_inverse(model, data)
            needed[t] = data.qfrc_inverse[:3]
    finally:
        model.opt.disableflags = saved
    if foot_corners is None:
        down = np.ones(T, dtype=bool)
    else:
        down = touching(foot_corners[..., 2]).reshape(T, -1).any(axis=1)
    residual = np.where(down, _cone_distance(needed, mu), np.linalg.norm(needed, axis=1)) / weight
    return {
        "root_residual_force_bw_mean": float(residual.mean()),
        "root_residual_force_bw_max": float(residual.max()),
    }


def joint_limit_violations(model, qpos: np.ndarray, tol_rad: float = 1e-3) -> dict[str, float]:
    """Fraction of frames with any limited hinge outside its range, and the worst excess (deg, `_max`)."""
    limited = np.flatnonzero(model.jnt_limited.astype(bool) & (model.jnt_type == 3))  # 3 = hinge
    if limited.size == 0:
        return {"joint_limit_violation_frac": 0.0, "joint_limit_violation_deg_max": 0.0}
    adr = model.jnt_qposadr[limited]
    lo, hi = model.jnt_range[limited, 0], model.jnt_range[limited, 1]
    q = qpos[:, adr]
    excess = np.maximum(lo - q, 0) + np.maximum(q - hi, 0)
    return {
        "joint_limit_violation_frac": float((excess > tol_rad).any(axis=1).mean()),
        "joint_limit_violation_deg_max": float(np.degrees(excess.max())),
    }
