"""Measurements on clips: speed, foot contact and skate, and the emotion features.

The emotion features are the three the body-emotion literature leans on and
the RNNPB midpoint checks use: walking speed, arm swing and head pitch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from emosim.constants import JOINT_INDEX, ROOT_JOINT, view_index
from emosim.contact import drop_short_runs, keypoint_contacts, skate_mps
from emosim.data.clip import Clip
from emosim.data.skeleton import bone_length_cv, heading_vectors
from emosim.errors import DataError

__all__ = [
    "root_velocity",
    "mean_speed_mps",
    "foot_contacts",
    "foot_skate_mps",
    "stance_contacts",
    "STANCE_HEIGHT_TOL_M",
    "STANCE_SPEED_TOL_MPS",
    "STANCE_MIN_S",
    "arm_swing_m",
    "head_pitch_deg",
    "trunk_pitch_deg",
    "motion_energy_mps",
    "emotion_features",
    "inspect",
]

_J = JOINT_INDEX
_FEET = (("RightFoot", "RightToe"), ("LeftFoot", "LeftToe"))


def _require_full(clip: Clip, what: str) -> None:
    if clip.view != "full":
        raise DataError(f"{what} needs the 26-joint view; clip {clip.source or clip.name} has {clip.positions.shape[1]} joints")


def _root(clip: Clip) -> int:
    return view_index(clip.view, ROOT_JOINT[clip.view])


def root_velocity(clip: Clip) -> np.ndarray:
    """Horizontal pelvis (or torso) velocity (T, 2) in m/s, central differences."""
    root = clip.positions[:, _root(clip), :2]
    if clip.n_frames < 2:
        return np.zeros((clip.n_frames, 2))
    return np.gradient(root, 1.0 / clip.fps, axis=0)


def mean_speed_mps(clip: Clip) -> float:
    """Mean horizontal root speed: net path length over duration, m/s."""
    if clip.n_frames < 2:
        return 0.0
    root = clip.positions[:, _root(clip), :2]
    # Path over a smoothed root: the pelvis sways sideways each step, which is not travel.
    win = max(1, int(round(clip.fps)))  # 1 s: about one stride, cancels the sway
    if clip.n_frames > 2 * win:
        kernel = np.ones(win) / win
        root = np.stack([np.convolve(root[:, k], kernel, mode="valid") for k in range(2)], axis=1)
        duration = (root.shape[0] - 1) / clip.fps
    else:
        duration = clip.duration_s
    return float(np.linalg.norm(np.diff(root, axis=0), axis=1).sum() / max(duration, 1e-9))


def _foot_points(clip: Clip) -> np.ndarray:
    idx = [_J[n] for pair in _FEET for n in pair]
    return clip.positions[:, idx]


def foot_contacts(clip: Clip, height_tol_m: float = 0.025, speed_tol_mps: float | None = None) -> np.ndarray:
    """Per-frame contact flags (T, 4) for RightFoot, RightToe, LeftFoot, LeftToe.

    The project's one rule (emosim.contact.keypoint_contacts): a point is in contact when it
    is within `height_tol_m` of its own lowest height in the clip (robust 2nd percentile), i.e.
    the floor as that point sees it. Height alone decides by default, so a sliding foot still
    counts as in contact and its sliding shows up in `foot_skate_mps`; pass `speed_tol_mps`
    to also require a slow point.
    """
    _require_full(clip, "foot contact")
    return keypoint_contacts(_foot_points(clip), clip.fps, height_tol_m, speed_tol_mps if clip.n_frames > 1 else None)


#: Stance labels: a foot point within 3 cm of its floor...
STANCE_HEIGHT_TOL_M = 0.03
#: ... moving slower than 0.25 m/s ...
STANCE_SPEED_TOL_MPS = 0.25
#: ... for at least 3 frames at 30 Hz.
STANCE_MIN_S = 0.1


def stance_contacts(clip: Clip, height_tol_m: float = STANCE_HEIGHT_TOL_M, speed_tol_mps: float = STANCE_SPEED_TOL_MPS,
                    min_frames: int | None = None) -> np.ndarray:
    """(T, 4) stance labels of RightFoot, RightToe, LeftFoot, LeftToe: which foot points bear weight.

    `foot_contacts` with a speed limit (a point sliding or swinging faster than
    `speed_tol_mps` does not bear weight), and runs shorter than `min_frames` dropped
    (default: `STANCE_MIN_S` at the clip's rate, at least 2 frames). The one labelling of
    the project: the RNNPB's contact channels, `Clip.contacts` of generated clips and the
    retargeter's stance flags (retarget.detect_stance) are these.
    """
    _require_full(clip, "stance labels")
    if min_frames is None:
        min_frames = max(2, int(round(STANCE_MIN_S * clip.fps)))
    return drop_short_runs(foot_contacts(clip, height_tol_m, speed_tol_mps), min_frames)


def foot_skate_mps(clip: Clip, height_tol_m: float = 0.025, swing_speed_mps: float = 1.0) -> float:
    """Mean horizontal speed of foot points while in contact (m/s); 0 = no sliding.

    In contact: within `height_tol_m` of the point's floor and slower than
    `swing_speed_mps`. The speed cap keeps a swinging foot that skims the floor
    (a slow, shuffling gait) from counting as a sliding stance foot; a stance foot
    sliding faster than 1 m/s is not a subtle artefact anyway. Skate is
    emosim.contact.skate_mps: the speed between consecutive frames in contact at both.
    """
    _require_full(clip, "foot skate")
    if clip.n_frames < 2:
        return 0.0
    return skate_mps(_foot_points(clip), foot_contacts(clip, height_tol_m, speed_tol_mps=swing_speed_mps), clip.fps)


def _heading_frame(clip: Clip) -> np.ndarray:
    """Per-frame forward vectors, smoothed over 1 s so step sway does not rotate them."""
    fwd = heading_vectors(clip.positions)
    win = max(1, int(round(clip.fps)))
    if clip.n_frames > win:
        kernel = np.ones(win) / win
        pad = np.pad(fwd, ((win // 2, win - 1 - win // 2), (0, 0)), mode="edge")
        fwd = np.stack([np.convolve(pad[:, k], kernel, mode="valid") for k in range(2)], axis=1)
        fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    return fwd


def arm_swing_m(clip: Clip) -> float:
    """Arm swing: mean over both hands of the 5-95% range of the hand's forward offset from the torso (m)."""
    pos = clip.positions
    hands = (view_index(clip.view, "RightHand"), view_index(clip.view, "LeftHand"))
    torso = view_index(clip.view, "T8")
    fwd = _heading_frame(clip)
    ranges = []
    for h in hands:
        rel = pos[:, h, :2] - pos[:, torso, :2]
        along = (rel * fwd).sum(axis=1)
        lo, hi = np.percentile(along, [5, 95])
        ranges.append(hi - lo)
    return float(np.mean(ranges))


def _pitch_deg(clip: Clip, lower: np.ndarray, upper: np.ndarray) -> float:
    """Mean forward lean (deg) of the segment lower->upper from vertical; + = forward/down."""
    seg = upper - lower
    fwd = _heading_frame(clip)
    along = (seg[:, :2] * fwd).sum(axis=1)
    return float(np.degrees(np.arctan2(along, seg[:, 2])).mean())


def head_pitch_deg(clip: Clip) -> float:
    """Head pitch: mean forward tilt of Neck->HeadTop (Neck->Head for the upper view), degrees, + = head down."""
    top = view_index(clip.view, "HeadTop" if clip.view == "full" else "Head")
    return _pitch_deg(clip, clip.positions[:, view_index(clip.view, "Neck")], clip.positions[:, top])


def trunk_pitch_deg(clip: Clip) -> float:
    """Trunk pitch: mean forward lean of Pelvis->Neck (T8->Neck for the upper view), degrees, + = flexed."""
    neck = clip.positions[:, view_index(clip.view, "Neck")]
    return _pitch_deg(clip, clip.positions[:, _root(clip)], neck)


def motion_energy_mps(clip: Clip) -> float:
    """How much the body moves: mean speed of the joints relative to the root (m/s).

    Zero for a frozen pose however the root travels, so it tells a generated
    clip that has settled on a still pose (a fixed point of the closed loop)
    from one that keeps moving.
    """
    if clip.n_frames < 2:
        return 0.0
    r = _root(clip)
    rel = clip.positions - clip.positions[:, r:r + 1]
    return float(np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean() * clip.fps)


def emotion_features(clip: Clip) -> dict[str, float]:
    """The three emotion features: speed_mps, arm_swing_m, head_pitch_deg (plus trunk_pitch_deg)."""
    return {
        "speed_mps": mean_speed_mps(clip),
        "arm_swing_m": arm_swing_m(clip),
        "head_pitch_deg": head_pitch_deg(clip),
        "trunk_pitch_deg": trunk_pitch_deg(clip),
    }


def inspect(clip: Clip) -> dict[str, Any]:
    """The summary `emosim data inspect --json` prints."""
    full = clip.view == "full"
    out: dict[str, Any] = {
        "source": clip.source,
        "frames": clip.n_frames,
        "fps": clip.fps,
        "duration_s": round(clip.duration_s, 6),
        "joints": int(clip.positions.shape[1]),
        "view": clip.view,
        "emotion": clip.emotion,
        "behaviour": clip.behaviour,
        "subject": clip.subject,
        "take": clip.take,
        "bone_length_cv": bone_length_cv(clip.positions),
        "mean_speed_mps": mean_speed_mps(clip),
        "foot_skate_mps_mean": foot_skate_mps(clip) if full else None,
    }
    out.update({k: v for k, v in emotion_features(clip).items() if k != "speed_mps"})
    if full:
        out["height_m"] = float(np.percentile(clip.positions[:, _J["HeadTop"], 2] - clip.positions[:, [_J["RightToe"], _J["LeftToe"]], 2].min(axis=1), 50))
    return out
