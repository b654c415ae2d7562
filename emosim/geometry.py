"""Rotations, one home: axis rotations, Euler angles, rotation matrices, quaternions, frames.

Conventions: right-handed, angles in radians unless a name says degrees,
rotation matrices act on column vectors (v_world = R @ v_local), quaternions
are (w, x, y, z) as MuJoCo stores them. Every function takes stacks: leading
dimensions are kept.
"""

from __future__ import annotations

import warnings

import numpy as np

from emosim.errors import ConfigError

__all__ = [
    "AXIS_INDEX",
    "axis_rotation",
    "rotation_z",
    "rotation_2d",
    "rotate",
    "normalize",
    "euler_to_matrix",
    "matrix_to_euler",
    "rotation_between",
    "orthonormal_frames",
    "quat_rotate",
    "quat_between",
    "quat_to_matrix",
    "matrix_to_quat",
]

#: Axis letter -> index (x 0, y 1, z 2).
AXIS_INDEX: dict[str, int] = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: int, angle_rad) -> np.ndarray:
    """Rotations (..., 3, 3) about the x (0), y (1) or z (2) axis by `angle_rad` (...,)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def rotation_z(angle_rad) -> np.ndarray:
    """Rotation (3, 3) (or (..., 3, 3) for an array) about +Z by `angle_rad`."""
    return axis_rotation(2, angle_rad)


def rotation_2d(angle_rad: np.ndarray) -> np.ndarray:
    """(..., 2, 2) planar rotations by `angle_rad` (...,), counter-clockwise."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rotate(rot: np.ndarray, vec) -> np.ndarray:
    """rot (T, 3, 3) @ vec ((3,) or (T, 3)) -> (T, 3)."""
    v = np.broadcast_to(np.asarray(vec, dtype=np.float64), rot.shape[:-1])
    return np.einsum("tij,tj->ti", rot, v)


def normalize(v: np.ndarray) -> np.ndarray:
    """`v` (..., n) divided by its norm along the last axis."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _check_order(order: str, k: int) -> str:
    order = order.upper()
    if not order or any(c not in AXIS_INDEX for c in order):
        raise ConfigError(f"unknown rotation order {order!r}; expected letters of X, Y, Z")
    if len(order) != k:
        raise ConfigError(f"rotation order {order!r} has {len(order)} axes for {k} angles")
    return order


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles to rotation matrices.

    Args:
        angles_deg: (..., k) angles in degrees, one column per letter of `order`.
        order: k axis letters, e.g. "ZXY" for R = Rz @ Rx @ Ry.
    Returns:
        (..., 3, 3) rotation matrices.
    """
    angles = np.radians(np.asarray(angles_deg, dtype=np.float64))
    order = _check_order(order, angles.shape[-1])
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3))
    for k, letter in enumerate(order):
        out = out @ axis_rotation(AXIS_INDEX[letter], angles[..., k])
    return np.ascontiguousarray(out)


def matrix_to_euler(matrices: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to intrinsic Euler angles (..., 3) in degrees (inverse of `euler_to_matrix`)."""
    from scipy.spatial.transform import Rotation

    order = _check_order(order, 3)
    mats = np.asarray(matrices, dtype=np.float64)
    flat = mats.reshape(-1, 3, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gimbal lock: scipy still returns a valid solution
        angles = Rotation.from_matrix(flat).as_euler(order, degrees=True)
    return angles.reshape(mats.shape[:-2] + (3,))


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotations (N, 3, 3) taking unit vectors u (N, 3) onto v (N, 3)."""
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    c = np.clip((u * v).sum(-1), -1.0, 1.0)
    # Antiparallel: rotate by pi about any axis perpendicular to u.
    perp = np.cross(u, np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    axis = np.where((s < 1e-9)[:, None], perp, axis)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.arctan2(s, c)
    K = np.zeros(axis.shape[:-1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K = K - np.swapaxes(K, -1, -2)
    sa, ca = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + sa * K + (1 - ca) * (K @ K)


def orthonormal_frames(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Orthonormal frames (N, 3, 3) whose columns are a, b orthogonalised against a, a x b; None if b || a somewhere."""
    e1 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - (b * e1).sum(-1, keepdims=True) * e1
    nb = np.linalg.norm(b, axis=-1, keepdims=True)
    if np.any(nb < 1e-9):
        return None
    e2 = b / nb
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def quat_rotate(quat_wxyz: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 3) by unit quaternions (..., 4) given as w x y z."""
    w, u = quat_wxyz[..., :1], quat_wxyz[..., 1:]
    t = 2.0 * np.cross(u, vec)
    return vec + w * t + np.cross(u, t)


def quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest-arc unit quaternions (T, 4) w x y z taking unit vector a (3,) onto unit vectors b (T, 3)."""
    a = np.broadcast_to(a, b.shape)
    dot = np.sum(a * b, axis=-1)
    q = np.concatenate([1.0 + dot[:, None], np.cross(a, b)], axis=-1)
    # Opposite vectors: any half-turn about an axis perpendicular to a.
    opposite = dot < -1.0 + 1e-9
    if opposite.any():
        axis = np.cross(a[0], (1.0, 0.0, 0.0))
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a[0], (0.0, 1.0, 0.0))
        q[opposite] = np.concatenate([[0.0], axis / np.linalg.norm(axis)])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _mujoco_rows(fn, rows: np.ndarray, width: int) -> np.ndarray:
    """fn(out_row, row) of a MuJoCo mju_* conversion applied to every row of `rows` (N, k) -> (N, width)."""
    out = np.empty((rows.shape[0], width))
    for i, row in enumerate(rows):
        fn(out[i], row)
    return out


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices (via MuJoCo)."""
    import mujoco

    q = np.asarray(quat_wxyz, dtype=np.float64)
    return _mujoco_rows(mujoco.mju_quat2Mat, q.reshape(-1, 4), 9).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(mat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0 (via MuJoCo)."""
    import mujoco

    mat = np.asarray(mat, dtype=np.float64)
    out = _mujoco_rows(mujoco.mju_mat2Quat, mat.reshape(-1, 9), 4)
    out *= np.where(out[:, :1] < 0, -1.0, 1.0)
    return out.reshape(mat.shape[:-2] + (4,))
