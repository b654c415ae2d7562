"""Calibration: the performer's bone lengths (-> a scaled humanoid) and the floor height of a clip."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from emosim.constants import BONES, FOOT_INDICES, JOINT_NAMES, UPPER_BODY_BONES, UPPER_BODY_JOINTS, swap_side
from emosim.data.clip import Clip
from emosim.data.skeleton import bone_lengths
from emosim.errors import RetargetError
from emosim.humanoid import (
    MAX_SINGLE_BONE_SCALE,
    MIN_SINGLE_BONE_SCALE,
    bone_scales_from_positions,
    load_model,
    neutral_keypoints,
    scaled_model,
)

__all__ = ["Calibration", "calibrate", "upper_bone_scales", "ground_height_m"]


@dataclasses.dataclass(frozen=True)
class Calibration:
    """How a clip is fitted to the humanoid.

    Attributes:
        bone_scales: (B,) per-bone scale of the humanoid (BONES order); all 1 when uncalibrated.
        ground_z_m: floor height in the clip's frame; targets are shifted down by it.
        model: the (scaled) humanoid the clip is retargeted onto.
    """

    bone_scales: np.ndarray
    ground_z_m: float
    model: mujoco.MjModel


def ground_height_m(clip: Clip, percentile: float = 2.0) -> float:
    """Floor height of a 26-joint clip: a low percentile over frames of the lowest toe point.

    The model's toe keypoints sit on its soles, so the floor is where the clip's toes are in stance.
    """
    toes = [i for i in FOOT_INDICES if JOINT_NAMES[i].endswith("Toe")]
    return float(np.percentile(clip.positions[:, toes, 2].min(axis=1), percentile))


def upper_bone_scales(positions_world_m: np.ndarray, model: mujoco.MjModel) -> np.ndarray:
    """(B,) full-skeleton bone scales from a 9-joint clip; bones it cannot see get the mean scale.

    The 9-joint view's T8->UpperArm spans the model's T8->Shoulder->UpperArm, which both take its scale.
    """
    kp = neutral_keypoints(model)
    upper_idx = [JOINT_NAMES.index(n) for n in UPPER_BODY_JOINTS]
    model_upper = bone_lengths(kp[upper_idx][None])[0]
    ratios = np.median(bone_lengths(positions_world_m), axis=0) / model_upper
    # left/right symmetry: bones (parent, child) in the 9-joint view, paired by side
    by_child = {UPPER_BODY_JOINTS[c]: r for (p, c), r in zip(UPPER_BODY_BONES, ratios)}
    sym = {}
    for name, r in by_child.items():
        sym[name] = 0.5 * (r + by_child.get(swap_side(name), r))
    mean = float(np.exp(np.mean(np.log(ratios))))
    scales = np.full(len(BONES), mean)
    for k, (p, c) in enumerate(BONES):
        child = JOINT_NAMES[c]
        if child in sym and child not in ("RightUpperArm", "LeftUpperArm"):
            scales[k] = sym[child]
        elif child in ("RightShoulder", "LeftShoulder", "RightUpperArm", "LeftUpperArm"):
            scales[k] = sym["RightUpperArm"]
    if np.any((scales < MIN_SINGLE_BONE_SCALE) | (scales > MAX_SINGLE_BONE_SCALE)):
        raise RetargetError(f"upper-body bone scales {np.round(scales, 2).tolist()} outside {MIN_SINGLE_BONE_SCALE}..{MAX_SINGLE_BONE_SCALE}; is the clip in metres?")
    return scales


def calibrate(clip: Clip, mode: str = "model", model: mujoco.MjModel | None = None, ground_percentile: float = 2.0) -> Calibration:
    """Fit the humanoid to a clip: bone scales (mode "model") or the stock model ("none"), and the floor.

    The 9-joint view has no feet: its floor is put where the scaled model's T8 stands
    (ground_z_m = median clip T8 height - model T8 height).
    """
    base = model if model is not None else load_model()
    if mode == "none":
        scales = np.ones(len(BONES))
        fitted = base
    elif clip.view == "full":
        scales = bone_scales_from_positions(clip.positions, base)
        fitted = scaled_model(scales)
    else:
        scales = upper_bone_scales(clip.positions, base)
        fitted = scaled_model(scales)
    if clip.view == "full":
        ground = ground_height_m(clip, ground_percentile)
    else:
        t8_model = neutral_keypoints(fitted)[JOINT_NAMES.index("T8"), 2]
        ground = float(np.median(clip.positions[:, UPPER_BODY_JOINTS.index("T8"), 2]) - t8_model)
    return Calibration(bone_scales=scales, ground_z_m=ground, model=fitted)
