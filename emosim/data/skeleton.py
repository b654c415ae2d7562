"""Array helpers for the 26-joint skeleton: validation, views, bones, heading.

Every function takes positions in metres, world frame, Z up.
"""

from __future__ import annotations

import numpy as np

from emosim.constants import (
    BONES,
    FLAT_DIM,
    JOINT_INDEX,
    NUM_JOINTS,
    UPPER_BODY_BONES,
    UPPER_BODY_INDICES,
)
from emosim.errors import DataError, ShapeError
from emosim.geometry import rotation_z  # noqa: F401 (its home is emosim.geometry; kept importable here)

__all__ = [
    "check_positions",
    "to_flat",
    "from_flat",
    "upper_body",
    "bone_lengths",
    "bone_length_cv",
    "heading_vectors",
    "heading_angles",
    "rotation_z",
]


def check_positions(positions: np.ndarray, what: str = "positions", joints: int | None = NUM_JOINTS) -> np.ndarray:
    """Validate a (T, J, 3) float array: shape, at least one frame, no NaN/inf.

    Args:
        positions: the array to check.
        what: name used in error messages (a file name, a field).
        joints: required number of joints J, or None to accept 26 or 9.
    Returns:
        The array as float64.
    """
    arr = np.asarray(positions)
    allowed = (NUM_JOINTS, len(UPPER_BODY_INDICES)) if joints is None else (joints,)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[1] not in allowed:
        expected = " or ".join(f"(T, {j}, 3)" for j in allowed)
        raise ShapeError(what, expected, arr.shape)
    if arr.shape[0] < 1:
        raise ShapeError(what, "at least one frame", arr.shape)
    arr = arr.astype(np.float64, copy=False)
    bad = ~np.isfinite(arr)
    if bad.any():
        t, j, _ = np.argwhere(bad)[0]
        raise DataError(f"{what}: non-finite value {arr[t, j].tolist()} at frame {t}, joint {j}; NaN/inf input is refused")
    return arr


def to_flat(positions: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> (T, 3J): the paper's 78-D (or 27-D upper-body) vectors."""
    arr = np.asarray(positions)
    return arr.reshape(arr.shape[0], -1)


def from_flat(flat: np.ndarray) -> np.ndarray:
    """(T, 78) or (T, 27) -> (T, J, 3)."""
    arr = np.asarray(flat)
    if arr.ndim != 2 or arr.shape[1] not in (FLAT_DIM, 3 * len(UPPER_BODY_INDICES)):
        raise ShapeError("flat skeleton", f"(T, {FLAT_DIM}) or (T, {3 * len(UPPER_BODY_INDICES)})", arr.shape)
    return arr.reshape(arr.shape[0], -1, 3)


def upper_body(positions: np.ndarray) -> np.ndarray:
    """The 9-joint Kinect-style view (T, 9, 3) of (T, 26, 3) positions."""
    arr = np.asarray(positions)
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError("positions", f"(T, {NUM_JOINTS}, 3)", arr.shape)
    return arr[:, list(UPPER_BODY_INDICES)]


def _bones_for(positions: np.ndarray) -> tuple[tuple[int, int], ...]:
    return BONES if positions.shape[1] == NUM_JOINTS else UPPER_BODY_BONES


def bone_lengths(positions: np.ndarray) -> np.ndarray:
    """Per-frame bone lengths (T, B) in metres, for the full or upper-body view."""
    bones = np.asarray(_bones_for(positions))
    return np.linalg.norm(positions[:, bones[:, 1]] - positions[:, bones[:, 0]], axis=-1)


def bone_length_cv(positions: np.ndarray, min_length_m: float = 0.02) -> float:
    """Largest coefficient of variation (std / mean over frames) of any bone.

    Bones shorter than `min_length_m` on average are ignored: their CV is
    dominated by numerical noise and says nothing about the capture.
    """
    lengths = bone_lengths(positions)
    mean = lengths.mean(axis=0)
    keep = mean >= min_length_m
    if not keep.any():
        return 0.0
    return float((lengths[:, keep].std(axis=0) / mean[keep]).max())


def heading_vectors(positions: np.ndarray) -> np.ndarray:
    """Unit forward vectors (T, 2) in the ground plane from hips and shoulders.

    The subject's left is LeftUpperLeg - RightUpperLeg (plus the same across the
    shoulders); forward = left x up, which is +X for a subject whose left is +Y.
    """
    if positions.shape[1] == NUM_JOINTS:
        left = (positions[:, JOINT_INDEX["LeftUpperLeg"]] - positions[:, JOINT_INDEX["RightUpperLeg"]]
                + positions[:, JOINT_INDEX["LeftUpperArm"]] - positions[:, JOINT_INDEX["RightUpperArm"]])
    else:  # upper-body view: shoulders are columns 6 (left) and 3 (right)
        left = positions[:, 6] - positions[:, 3]
    forward = np.stack([left[:, 1], -left[:, 0]], axis=-1)  # (left x z_up) in the plane
    norm = np.linalg.norm(forward, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise DataError("cannot compute heading: left and right hips/shoulders coincide")
    return forward / norm


def heading_angles(positions: np.ndarray) -> np.ndarray:
    """Heading yaw (T,) in radians, 0 when facing +X, counter-clockwise positive."""
    f = heading_vectors(positions)
    return np.arctan2(f[:, 1], f[:, 0])
