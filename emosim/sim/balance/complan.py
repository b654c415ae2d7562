"""A centre-of-mass path the feet can carry: the nearest one to the reference whose ZMP stays in the support.

Mocap retargeted to a body with other mass proportions, and synthetic or generated motion,
often ask for a centre of pressure at or past the edge of the sole (a long single stance
with the centre of mass drifting outward). Tracking such a path leaves the controller no
room: the smallest error tips the body over the edge. So, once per reference, the centre
of mass is re-planned on the cart-table model (Kajita et al. 2003): minimise
|c - c_ref|^2 + smoothness over the whole clip subject to the zero-moment point
p = c - z / (g + zdd) * cdd lying inside the support polygon of the scheduled foot boxes,
shrunk by a margin; the vertical path first keeps zdd >= -min_fall * g while a foot is down
(the floor cannot pull). Solved in overlapping windows by DAQP at a coarse rate and
spline-interpolated. The angular-momentum part of the real centre of pressure is left to
the whole-body QP.
"""

from __future__ import annotations

import numpy as np

from emosim.contact import convex_hull
from emosim.sim.balance.model import box_bottom_corners

__all__ = ["plan_com", "halfplanes"]

_G = 9.81
_INF = 1e30


def halfplanes(polygon: np.ndarray, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows (A (k, 2), b (k,)) with A p <= b inside a counter-clockwise polygon shrunk by margin_m."""
    A, b = [], []
    for i in range(len(polygon)):
        p, q = polygon[i], polygon[(i + 1) % len(polygon)]
        normal = np.array([q[1] - p[1], p[0] - q[0]])  # outward for a counter-clockwise polygon
        length = np.linalg.norm(normal)
        if length < 1e-9:
            continue
        normal /= length
        A.append(normal)
        b.append(normal @ p - margin_m)
    return np.array(A).reshape(-1, 2), np.array(b)


def _second_difference(n: int, dt: float) -> np.ndarray:
    D = np.zeros((n, n))
    for k in range(1, n - 1):
        D[k, k - 1:k + 2] = (1.0, -2.0, 1.0)
    return D / dt**2


def _solve_window(c_ref, anchor, polys, supported, dt, margin_m, min_fall, w_smooth, w_anchor):
    """One window: vertical path, then the horizontal path under the ZMP rows. Returns (n, 3) or None."""
    import daqp

    n = c_ref.shape[0]
    D = _second_difference(n, dt)
    S = w_smooth * D.T @ D
    na = anchor.shape[0]
    # Vertical: stay near the reference, never fall faster than min_fall * g while supported.
    H = np.eye(n) + S
    f = -c_ref[:, 2].copy()
    H[np.arange(na), np.arange(na)] += w_anchor
    f[:na] -= w_anchor * anchor[:, 2]
    rows = [k for k in range(1, n - 1) if supported[k]]
    if rows:
        z, _, flag, _ = daqp.solve(H, f, D[rows], np.full(len(rows), _INF), np.full(len(rows), -min_fall * _G))
        if flag != 1:
            z = c_ref[:, 2].copy()
    else:
        z = c_ref[:, 2].copy()
    h = z / np.maximum(_G + D @ z, 0.2 * _G)  # cart-table height z / (g + zdd)
    P = np.eye(n) - h[:, None] * D  # ZMP of each frame, per axis
    H2 = np.zeros((2 * n, 2 * n))
    f2 = np.zeros(2 * n)
    for ax in range(2):
        sl = slice(ax * n, (ax + 1) * n)
        H2[sl, sl] = np.eye(n) + S
        f2[sl] = -c_ref[:, ax]
        H2[ax * n + np.arange(na), ax * n + np.arange(na)] += w_anchor
        f2[ax * n:ax * n + na] -= w_anchor * anchor[:, ax]
    A_rows, upper = [], []
    for k in range(1, n - 1):
        if polys[k] is None:
            continue
        A, b = halfplanes(polys[k], margin_m)
        for a, bound in zip(A, b):
            r = np.zeros(2 * n)
            r[:n] = a[0] * P[k]
            r[n:] = a[1] * P[k]
            A_rows.append(r)
            upper.append(bound)
    if not A_rows:
        return np.column_stack([c_ref[:, 0], c_ref[:, 1], z])
    xy, _, flag, _ = daqp.solve(H2, f2, np.array(A_rows), np.array(upper), np.full(len(upper), -_INF))
    if flag != 1 or not np.all(np.isfinite(xy)):
        return None
    return np.column_stack([xy[:n], xy[n:], z])


def plan_com(model, qpos: np.ndarray, fps: float, stance: np.ndarray, com: np.ndarray, margin_m: float = 0.02,
             rate_hz: float = 30.0, window_s: float = 4.0, overlap_s: float = 1.0, min_fall: float = 0.8,
             w_smooth: float = 1e-6, w_anchor: float = 1e3) -> np.ndarray:
    """(T, 3) planned centre of mass for a reference (qpos (T, nq) at fps, its schedule and COM).

    Args:
        model: the humanoid (for the foot boxes).
        qpos, fps: the (prepared) reference.
        stance: (T, 4) boxes that may carry weight (ControlReference.stance).
        com: (T, 3) the reference centre of mass.
        margin_m: the support polygon is shrunk by this, leaving the controller room.
        rate_hz: planning rate; window_s / overlap_s: the windows solved one after another.
        min_fall: the planned path never accelerates down faster than this fraction of g.
        w_smooth: weight of the path's second differences (m/s^2)^2 against m^2 of deviation.
        w_anchor: weight holding each window's first frames on the previous window's path.
    Frames whose window has no feasible path keep the reference.
    """
    import mujoco
    from scipy.interpolate import CubicSpline

    T = qpos.shape[0]
    duration = (T - 1) / fps
    n = max(int(np.floor(duration * rate_hz)) + 1, 2)
    times = np.linspace(0.0, duration, n)
    frames = np.minimum(np.round(times * fps).astype(int), T - 1)
    geoms, corners = box_bottom_corners(model)
    data = mujoco.MjData(model)
    polys: list[np.ndarray | None] = []
    for f in frames:
        data.qpos[:] = qpos[f]
        mujoco.mj_kinematics(model, data)
        rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
        world = data.geom_xpos[geoms][:, None, :] + np.einsum("gij,gcj->gci", rot, corners)
        down = [world[b, :, :2] for b in range(4) if stance[f, b]]
        hull = convex_hull(np.concatenate(down)) if down else None
        polys.append(hull if hull is not None and len(hull) >= 3 else None)
    supported = np.array([p is not None for p in polys])
    c_ref = com[frames]
    dt = duration / (n - 1)
    plan = c_ref.copy()
    win = max(int(round(window_s * rate_hz)), 8)
    lap = min(max(int(round(overlap_s * rate_hz)), 2), win // 2)
    start = 0
    while True:
        stop = min(start + win, n)
        anchor = plan[start:start + 2] if start > 0 else c_ref[:2]
        sol = _solve_window(c_ref[start:stop], anchor, polys[start:stop], supported[start:stop], dt, margin_m,
                            min_fall, w_smooth, w_anchor)
        if sol is not None:
            plan[start:stop] = sol
        if stop == n:
            break
        start = stop - lap
    return CubicSpline(times, plan, axis=0)(np.arange(T) / fps)
