"""Stance detection on the target clip: which foot points are planted, frame by frame."""

from __future__ import annotations

import numpy as np

from emosim.constants import FOOT_JOINTS
from emosim.contact import drop_short_runs
from emosim.data.clip import Clip
from emosim.data.metrics import stance_contacts

__all__ = ["CONTACT_POINTS", "detect_stance", "drop_short_runs"]

#: Contact channels, in FOOT_INDICES order: the heel (Foot joint) and ball (Toe joint) of each foot.
CONTACT_POINTS: tuple[str, ...] = FOOT_JOINTS


def detect_stance(clip: Clip, height_tol_m: float = 0.03, speed_tol_mps: float = 0.25, min_frames: int = 3) -> np.ndarray:
    """(T, 4) stance flags for RightFoot, RightToe, LeftFoot, LeftToe of a 26-joint clip.

    The project's stance labels (emosim.data.metrics.stance_contacts): a point is planted
    when it is within `height_tol_m` of its own lowest height and moves slower than
    `speed_tol_mps` horizontally, for at least `min_frames` frames in a row.
    """
    return stance_contacts(clip, height_tol_m, speed_tol_mps, min_frames)
