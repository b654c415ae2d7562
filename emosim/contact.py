"""Foot contact, skate, penetration and floating: the one definition the whole project uses.

Two kinds of feet carry contact: the skeleton's foot points (RightFoot, RightToe, LeftFoot,
LeftToe of a clip) and the humanoid's foot boxes (their corners, in physics or in kinematic
playback of a reference). The rules:

- A skeleton foot point is in contact when it is within `height_tol_m` of its own floor
  (the 2nd percentile of its height over the clip, robust to a few bad frames) and, if a
  speed limit is given, slower than it horizontally (`keypoint_contacts`).
- A stance run shorter than a few frames is flicker, not a step (`drop_short_runs`); the
  stance labels of a clip (emosim.data.metrics.stance_contacts) are the height-and-speed
  rule with such runs dropped. The RNNPB's contact channels, `Clip.contacts` and the
  retargeter's stance flags are all these labels.
- A humanoid box corner touches the floor when it is lower than `CONTACT_TOL_M` (`touching`).
- Skate is the mean horizontal speed of a point between two consecutive frames in which it is
  in contact at both (`skate_mps`): how fast a planted foot slides.
- Penetration is how deep the lowest corner is below the floor, per frame; floating is the
  height of the lowest corner in frames where the motion is supported but nothing touches.

Every figure's name says its unit and statistic (`foot_skate_cm_s_mean`, `penetration_mm_max`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CONTACT_TOL_M", "keypoint_contacts", "drop_short_runs", "touching", "skate_mps", "corner_contact_metrics", "convex_hull",
           "point_in_hull", "inside_hull", "nearest_in_hull", "nearest_on_hull"]

#: A humanoid foot-box corner within 5 mm of the floor touches it.
CONTACT_TOL_M = 0.005


def keypoint_contacts(points_m: np.ndarray, fps: float, height_tol_m: float = 0.025,
                      speed_tol_mps: float | None = None, floor_percentile: float = 2.0,
                      floor_m: np.ndarray | None = None) -> np.ndarray:
    """(T, P) contact flags of skeleton foot points (T, P, 3): near their own floor, optionally slow.

    Args:
        points_m: foot point positions, metres, Z up.
        fps: frame rate (for the speed test).
        height_tol_m: a point is down within this of its floor (its `floor_percentile` height).
        speed_tol_mps: if given, a point must also move slower than this horizontally.
        floor_percentile: percentile of each point's height taken as its floor.
        floor_m: (P,) each point's floor height, given instead of read off these frames (a
            stream, which has not seen its floor yet).
    """
    z = points_m[..., 2]
    floor = np.percentile(z, floor_percentile, axis=0) if floor_m is None else np.asarray(floor_m, dtype=np.float64)
    contact = z < floor + height_tol_m
    if speed_tol_mps is not None and points_m.shape[0] > 1:
        v = np.gradient(points_m[..., :2], 1.0 / fps, axis=0)
        contact &= np.linalg.norm(v, axis=-1) < speed_tol_mps
    return contact


def true_runs(col: np.ndarray) -> list[tuple[int, int]]:
    """The runs of True in a (T,) bool array as (start, end) frame pairs, end exclusive."""
    edges = np.diff(np.concatenate([[0], np.asarray(col, dtype=np.int8), [0]]))
    return [(int(s), int(e)) for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def drop_short_runs(flags: np.ndarray, min_frames: int) -> np.ndarray:
    """Clear runs of True shorter than `min_frames` in each column of a (T, K) bool array."""
    out = np.array(flags, dtype=bool)
    if min_frames <= 1:
        return out
    for k in range(out.shape[1]):
        for s, e in true_runs(out[:, k]):
            if e - s < min_frames:
                out[s:e, k] = False
    return out


def touching(z_m: np.ndarray) -> np.ndarray:
    """Which humanoid box corners touch the floor (z below CONTACT_TOL_M)."""
    return np.asarray(z_m) < CONTACT_TOL_M


def skate_mps(points_m: np.ndarray, contact: np.ndarray, fps: float) -> float:
    """Mean horizontal speed (m/s) of points (T, P, 3) over frame pairs where a point is in contact at both.

    0 when no point is in contact in two consecutive frames.
    """
    if points_m.shape[0] < 2:
        return 0.0
    pair = contact[1:] & contact[:-1]
    if not pair.any():
        return 0.0
    v = np.linalg.norm(np.diff(points_m[..., :2], axis=0), axis=-1) * float(fps)
    return float(v[pair].mean())


def corner_contact_metrics(corners_m: np.ndarray, fps: float, support: np.ndarray | None = None) -> dict[str, float]:
    """Skate, penetration and floating of humanoid foot boxes from their corners (T, B, C, 3).

    Args:
        corners_m: corners of the foot boxes (right foot, right toe, left foot, left toe), world, m.
        fps: frame rate.
        support: (T,) frames where the motion says a foot is on the ground (default every
            frame, which holds for standing and walking).
    Returns:
        foot_skate_cm_s_mean: `skate_mps` of the touching corners, cm/s;
        penetration_mm_mean, penetration_mm_max: depth of the lowest corner below the floor
            (0 when above), mean and max over frames, mm;
        floating_mm_mean: mean height of the lowest corner over the support frames in which no
            corner touches, mm; floating_frac: the fraction of frames that are such frames.
    """
    T = corners_m.shape[0]
    points = corners_m.reshape(T, -1, 3)
    z = points[..., 2]
    lowest = z.min(axis=1)
    depth = np.maximum(-lowest, 0.0)
    support = np.ones(T, dtype=bool) if support is None else np.asarray(support, dtype=bool)
    airborne = support & ~touching(lowest)
    return {
        "foot_skate_cm_s_mean": skate_mps(points, touching(z), fps) * 100.0,
        "penetration_mm_mean": float(depth.mean() * 1000.0),
        "penetration_mm_max": float(depth.max() * 1000.0),
        "floating_mm_mean": float(lowest[airborne].mean() * 1000.0) if airborne.any() else 0.0,
        "floating_frac": float(airborne.mean()),
    }


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (monotone chain) of (N, 2) points."""
    pts = np.unique(np.round(points, 9), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def point_in_hull(point: np.ndarray, points: np.ndarray) -> bool:
    """Is a 2-D point inside the convex hull of (N, 2) points (N >= 3)?"""
    if points.shape[0] < 3:
        return False
    return inside_hull(point, convex_hull(points))


def inside_hull(point: np.ndarray, hull: np.ndarray) -> bool:
    """Is a 2-D point inside a counter-clockwise hull (convex_hull's; fewer than 3 vertices: never)?"""
    if len(hull) < 3:
        return False
    # Same side of every counter-clockwise edge.
    edge, to_point = np.roll(hull, -1, axis=0) - hull, point[:2] - hull
    return bool(np.all(edge[:, 0] * to_point[:, 1] - edge[:, 1] * to_point[:, 0] >= -1e-12))


def nearest_in_hull(point: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(2,) the point of the convex hull of (N, 2) points nearest to a 2-D point: the point itself
    inside; with one or two distinct points, the nearest of that point or segment."""
    return nearest_on_hull(point, convex_hull(points))


def nearest_on_hull(point: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """nearest_in_hull for a hull already computed (convex_hull's, counter-clockwise)."""
    p = np.asarray(point, dtype=float)[:2]
    if inside_hull(p, hull):
        return p.copy()
    n = len(hull)
    if n == 1:
        return hull[0].astype(float)
    best, best_d = hull[0].astype(float), np.inf
    for i in range(n if n >= 3 else 1):
        a, b = hull[i], hull[(i + 1) % n]
        ab = b - a
        u = 0.0 if ab @ ab < 1e-18 else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
        q = a + u * ab
        d = float(np.sum((p - q) ** 2))
        if d < best_d:
            best, best_d = q, d
    return best
