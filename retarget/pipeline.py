"""`retarget(clip) -> Reference`: calibrate, detect stance (or take the clip's own), solve the sequence, and measure it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from emosim.constants import BONES, FOOT_INDICES, HUMANOID_KEYPOINT_SITES, JOINT_NAMES, UPPER_BODY_JOINTS
from emosim.data.clip import Clip
from emosim.contact import skate_mps
from emosim.data.metrics import foot_skate_mps
from emosim.errors import RetargetError
from retarget.calibrate import calibrate
from emosim.humanoid import finite_difference_qvel  # re-exported: it belongs to the humanoid, not the solver
from retarget.config import RetargetConfig
from retarget.contacts import detect_stance
from retarget.joint_map import JointMap, load_joint_map
from retarget.reference import Reference
from retarget.solve import solve_sequence

__all__ = ["retarget", "evaluate", "finite_difference_qvel", "joint_jitter", "reference_from_file"]


def joint_jitter(hinge_rad: np.ndarray, fps: float) -> float:
    """Mean absolute hinge acceleration (rad/s^2) by second differences; 0 for T < 3."""
    if hinge_rad.shape[0] < 3:
        return 0.0
    acc = (hinge_rad[2:] - 2 * hinge_rad[1:-1] + hinge_rad[:-2]) * float(fps) ** 2
    return float(np.abs(acc).mean())


def _pick_map(clip: Clip, config: RetargetConfig) -> JointMap:
    jmap = load_joint_map(config.joint_map if config.joint_map is not None else clip.view)
    if jmap.view != clip.view:
        raise RetargetError(f"joint map {jmap.name!r} is for the {jmap.view} view; clip {clip.source or clip.name} is {clip.view}")
    return jmap


def retarget(clip: Clip, model: mujoco.MjModel | None = None, config: RetargetConfig = RetargetConfig()) -> Reference:
    """Retarget a clip onto the humanoid with one whole-sequence optimisation.

    Args:
        clip: 26-joint (or 9-joint upper-body) positions, metres, Z up. Its stance flags are
            `clip.contacts` when it carries them (a generated clip's, which its feet were
            locked to), else detected on it (`retarget.detect_stance`).
        model: the humanoid to use as is (no bone scaling); default: assets/humanoid.xml,
            scaled to the performer when config.calibrate == "model".
        config: solver settings.
    Returns:
        A Reference (qpos, qvel, sites, contacts, per-frame keypoint error, ...).
    """
    jmap = _pick_map(clip, config)
    if model is None:
        calib = calibrate(clip, config.calibrate, ground_percentile=config.ground_percentile)
    else:
        calib = calibrate(clip, "none", model=model, ground_percentile=config.ground_percentile)
    targets = np.array(clip.positions)
    targets[:, :, 2] -= calib.ground_z_m
    grounded = clip.replace(positions=targets)
    own_labels = clip.view == "full" and clip.contacts is not None
    if own_labels:  # labels the clip carries (a generated clip's locked feet)
        contacts = np.array(clip.contacts, dtype=bool)
    elif clip.view == "full":
        contacts = detect_stance(grounded, config.contact_height_m, config.contact_speed_mps, config.min_stance_frames)
    else:  # the legs are held standing: both feet stay planted
        contacts = np.ones((clip.n_frames, 4), dtype=bool)
    if config.swing_clearance == "off" or (config.swing_clearance == "auto" and not own_labels):
        config = config.replace(w_swing_clearance=0.0)
    result = solve_sequence(
        calib.model, targets, jmap.sites, jmap.weights, contacts, clip.fps,
        view=clip.view, held_joints=jmap.held_joints, config=config,
    )
    site_idx = [HUMANOID_KEYPOINT_SITES.index(s) for s in jmap.sites]
    err = np.linalg.norm(result.site_positions_m[:, site_idx] - targets, axis=-1).mean(axis=1)
    return Reference(
        qpos=result.qpos,
        qvel=finite_difference_qvel(calib.model, result.qpos, clip.fps),
        fps=clip.fps,
        site_positions_m=result.site_positions_m,
        body_positions_m=result.body_positions_m,
        target_positions_m=targets,
        contacts=contacts,
        keypoint_error_m=err,
        sole_height_m=result.sole_height_m,
        bone_scales=calib.bone_scales if model is None else np.ones(len(BONES)),
        body_pos_m=result.body_pos_m,
        site_pos_m=result.site_pos_m,
        contact_points_m=result.contact_points_m,
        view=clip.view,
        source=clip.source,
        config={**config.to_dict(), "joint_map_name": jmap.name, "ground_z_m": calib.ground_z_m,
                "cost_history": list(result.cost_history), "stage_seconds": result.stage_seconds},
    )


def evaluate(reference: Reference, model: mujoco.MjModel | None = None) -> dict[str, Any]:
    """Quality figures of a reference.

    Returns a JSON-ready dict: frames, mean_error_mm (mean over frames and joints),
    max_error_mm (worst joint in any frame), p95_error_mm, jitter_rad_s2_mean (mean |hinge
    acceleration|), the skates (emosim.contact.skate_mps over consecutive stance frames, the
    stance flags from the clip): foot_skate_mps_mean of the humanoid's contact points (heel
    edge and toe), keypoint_skate_mps_mean of its Foot / Toe keypoints (which also move when the
    foot rolls about its heel), target_foot_skate_mps_mean of the clip's own Foot / Toe points,
    height_skate_mps_mean (emosim.data.metrics.foot_skate_mps of the humanoid: contact by height
    alone, so it also counts heel strike and toe-off); penetration_mm_max (deepest sole corner
    below the floor), joints_out_of_range (count of hinge values outside their range).
    """
    model = model if model is not None else reference.model()
    names = JOINT_NAMES if reference.view == "full" else UPPER_BODY_JOINTS
    idx = [JOINT_NAMES.index(n) for n in names]
    per_joint = np.linalg.norm(reference.site_positions_m[:, idx] - reference.target_positions_m, axis=-1)
    fps = reference.fps
    sites_clip = Clip(positions=reference.site_positions_m, fps=fps)
    out: dict[str, Any] = {
        "frames": reference.n_frames,
        "fps": fps,
        "view": reference.view,
        "mean_error_mm": float(per_joint.mean() * 1000),
        "max_error_mm": float(per_joint.max() * 1000),
        "p95_error_mm": float(np.percentile(per_joint, 95) * 1000),
        "jitter_rad_s2_mean": joint_jitter(reference.hinge_qpos, fps),
        "foot_skate_mps_mean": skate_mps(reference.contact_points_m, reference.contacts, fps),
        "keypoint_skate_mps_mean": skate_mps(reference.site_positions_m[:, list(FOOT_INDICES)], reference.contacts, fps),
        "penetration_mm_max": float(max(0.0, -reference.sole_height_m.min()) * 1000),
    }
    if reference.view == "full":
        out["target_foot_skate_mps_mean"] = skate_mps(reference.target_positions_m[:, list(FOOT_INDICES)], reference.contacts, fps)
        out["height_skate_mps_mean"] = foot_skate_mps(sites_clip)
    rng = model.jnt_range[1:]
    hinge = reference.hinge_qpos
    out["joints_out_of_range"] = int(((hinge < rng[:, 0] - 1e-9) | (hinge > rng[:, 1] + 1e-9)).sum())
    return out


def reference_from_file(path: str | os.PathLike, config: RetargetConfig | None = None):
    """A retarget.Reference from a reference .npz, or by retargeting any clip file (with `config`, default
    `RetargetConfig()`); plus its clip (or None)."""
    path = Path(path)
    if path.suffix.lower() == ".npz" and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                is_reference = "qpos" in z.files
        except Exception:
            is_reference = False
        if is_reference:
            return Reference.load(path), None
    from emosim.data.loaders import load_clip
    from emosim.progress import stage

    clip = load_clip(path)
    stage(f"retargeting {path.name} ({clip.n_frames} frames)")
    return retarget(clip, config=config or RetargetConfig()), clip
