"""Stance detection on the target clip: which foot points are planted, frame by frame."""

from __future__ import annotations

import numpy as np

from emosim.constants import FOOT_JOINTS
from emosim.data.clip import Clip
from emosim.data.metrics import foot_contacts

__all__ = ["CONTACT_POINTS", "detect_stance", "drop_short_runs"]

#: Contact channels, in FOOT_INDICES order: the heel (Foot joint) and ball (Toe joint) of each foot.
CONTACT_POINTS: tuple[str, ...] = FOOT_JOINTS


def drop_short_runs(flags: np.ndarray, min_frames: int) -> np.ndarray:
    """Clear runs of True shorter than `min_frames` in each column of a (T, K) bool array."""
    out = np.array(flags, dtype=bool)
    if min_frames <= 1:
        return out
    for k in range(out.shape[1]):
        col = out[:, k]
        edges = np.diff(np.concatenate([[0], col.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for s, e in zip(starts, ends):
            if e - s < min_frames:
                col[s:e] = False
    return out


def detect_stance(clip: Clip, height_tol_m: float = 0.03, speed_tol_mps: float = 0.25, min_frames: int = 3) -> np.ndarray:
    """(T, 4) stance flags for RightFoot, RightToe, LeftFoot, LeftToe of a 26-joint clip.

    A point is planted when it is within `height_tol_m` of its own lowest height and
    moves slower than `speed_tol_mps` horizontally (emosim.data.metrics.foot_contacts),
    for at least `min_frames` frames in a row.
    """
    flags = foot_contacts(clip, height_tol_m=height_tol_m, speed_tol_mps=speed_tol_mps)
    return drop_short_runs(flags, min_frames)
