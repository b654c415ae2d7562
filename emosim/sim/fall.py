"""Why a rollout fell: which way it went, on what footing, and since when it was beyond catching.

The body can stop without stepping while its capture point, xi = c + v / w (c the horizontal
centre of mass, v its velocity, w = sqrt(g / z) with z the centre-of-mass height; the linear
inverted pendulum of Pratt et al. 2006), lies inside its support: the convex hull of the
foot-box corners that touch the floor (emosim.contact.touching). A walk carries its capture
point outside the stance foot at every step (some 30 cm ahead at 1 m/s) and the next foot lands
under it, so a fall is read against the reference, which walks the same steps:

- `direction`: where the capture point was, outside the support, at the last frame that had a
  support, relative to the body's heading (from its hips and shoulders,
  emosim.data.skeleton.heading_vectors) at that frame: forward, backward, left or right, and the
  angle (0 degrees forward, 90 left). With the capture point inside, the way the centre of mass
  moved over the last 0.2 s.
- `capture_point_outside_m`: how far outside the support it was then (0 inside).
- `onset_frame`: the first frame after the last one at which the body's capture point lay within
  `DIVERGENCE_M` (10 cm) of the reference pose's; from there to the fall it stayed further off.
  None where that is still so at the fall, or where the rollout has no reference centre of mass.
- `support_at_onset`: the foot boxes that touched the floor at the onset (right foot, right toe,
  left foot, left toe): the body's footing when it went beyond catching.

Everything is read from the rollout's own arrays (centre of mass, the reference's, box corners,
keypoints), so it applies to every physics mode.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.contact import nearest_in_hull, touching

__all__ = ["DIVERGENCE_M", "FallAnalysis", "analyse_fall", "capture_points", "fall_summary", "FALL_KEYS"]

_G = 9.81
#: The body's capture point this far from the reference's (m) counts as gone its own way.
DIVERGENCE_M = 0.10
_BOXES = ("right foot", "right toe", "left foot", "left toe")
#: The keys `fall_summary` adds to a rollout's summary (None when the rollout did not fall).
FALL_KEYS = ("fall_onset_s", "fall_direction", "fall_direction_deg", "fall_capture_point_outside_m",
             "fall_support_at_onset")


@dataclasses.dataclass(frozen=True)
class FallAnalysis:
    """See the module docstring. Frames are the rollout's; `fps` converts them to seconds."""

    fps: float
    fall_frame: int
    onset_frame: int | None
    direction: str
    direction_deg: float
    capture_point_outside_m: float
    support_at_onset: str | None

    @property
    def onset_s(self) -> float | None:
        return None if self.onset_frame is None else self.onset_frame / self.fps

    def summary(self) -> dict[str, float | str | None]:
        return {
            "fall_onset_s": self.onset_s,
            "fall_direction": self.direction,
            "fall_direction_deg": self.direction_deg,
            "fall_capture_point_outside_m": self.capture_point_outside_m,
            "fall_support_at_onset": self.support_at_onset,
        }


def capture_points(com_m: np.ndarray, fps: float) -> np.ndarray:
    """(K, 2) capture points of a centre-of-mass path (K, 3) at `fps` (see the module docstring)."""
    com = np.asarray(com_m, dtype=float)
    vel = np.gradient(com, 1.0 / fps, axis=0) if com.shape[0] >= 2 else np.zeros_like(com)
    omega = np.sqrt(_G / np.maximum(com[:, 2], 0.3))
    return com[:, :2] + vel[:, :2] / omega[:, None]


def analyse_fall(com_m: np.ndarray, corners_m: np.ndarray, keypoints_m: np.ndarray, fps: float,
                 fall_frame: int | None = None, com_ref_m: np.ndarray | None = None) -> FallAnalysis:
    """The fall of a rollout from its arrays (see the module docstring).

    Args:
        com_m: (K, 3) centre of mass; corners_m: (K, 4, C, 3) foot-box corners (right foot, right
            toe, left foot, left toe); keypoints_m: (K, 26, 3) the body's keypoints (for its heading).
        fps: frame rate.
        fall_frame: the frame of the fall (default the last).
        com_ref_m: (K, 3) the reference's centre of mass at the same frames (for the onset), or None.
    """
    from emosim.data.skeleton import heading_vectors

    com = np.asarray(com_m, dtype=float)
    K = com.shape[0]
    if K == 0:
        raise ValueError("analyse_fall: the rollout has no frames")
    end = K - 1 if fall_frame is None else int(min(max(fall_frame, 0), K - 1))
    corners = np.asarray(corners_m, dtype=float)
    xi = capture_points(com[:end + 1], fps)
    onset = None
    if com_ref_m is not None:
        xi_ref = capture_points(np.asarray(com_ref_m, dtype=float)[:end + 1], fps)
        close = np.linalg.norm(xi - xi_ref, axis=1) <= DIVERGENCE_M
        before = np.flatnonzero(close)
        onset = None if close[end] else (int(before[-1]) + 1 if before.size else 0)
    # Where it went: from the nearest support point to the capture point, at the last frame with a support.
    down_any = touching(corners[:end + 1, ..., 2]).reshape(end + 1, -1).any(axis=1)
    supported = np.flatnonzero(down_any)
    at = int(supported[-1]) if supported.size else end
    pts = corners[at].reshape(-1, 3)
    down = pts[touching(pts[:, 2])]
    nearest = nearest_in_hull(xi[at], down[:, :2]) if down.shape[0] else xi[at]
    away = xi[at] - nearest
    dist = float(np.linalg.norm(away))
    if not dist > 1e-6:  # inside: the way the centre of mass moved over the last 0.2 s
        away = com[at, :2] - com[max(0, at - int(round(0.2 * fps))), :2]
    forward = heading_vectors(np.asarray(keypoints_m, dtype=float)[[at]])[0]
    left = np.array([-forward[1], forward[0]])
    deg = float(np.degrees(np.arctan2(away @ left, away @ forward)))
    label = "forward" if abs(deg) <= 45 else "backward" if abs(deg) >= 135 else "left" if deg > 0 else "right"
    feet = "" if onset is None else ", ".join(name for name, box in zip(_BOXES, corners[onset]) if touching(box[:, 2]).any())
    return FallAnalysis(float(fps), end, onset, label, round(deg, 1), float(dist),
                        None if onset is None else feet or "none")


def fall_summary(roll) -> dict[str, float | str | None]:
    """`FALL_KEYS` for a rollout (emosim.sim.Rollout): its FallAnalysis where it fell, None each otherwise."""
    if not roll.fell or roll.n_frames == 0:
        return dict.fromkeys(FALL_KEYS)
    frame = None if roll.time_to_fall_s is None else int(round(roll.time_to_fall_s * roll.fps))
    return analyse_fall(roll.com_world_m, roll.foot_corners_world_m, roll.keypoints_world_m, roll.fps, frame,
                        roll.com_ref_world_m).summary()
