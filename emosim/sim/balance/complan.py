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
spline-interpolated. With the reference's rate of angular momentum about its centre of
mass given, the ZMP held inside is the whole one, p = c - z cdd / (g + zdd) +
(-Ldot_y, Ldot_x) / (m (g + zdd)): a reference that swings its arms or pitches its trunk moves
its own ZMP by centimetres, which a point-mass plan would not see. A window with no feasible
path gets the nearest one (a penalised slack on each frame's ZMP).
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


def _solve_window(c_ref, anchor, polys, supported, dt, margin_m, min_fall, w_smooth, w_anchor, ldot_m=None, w_slack=0.0):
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
    gz = np.maximum(_G + D @ z, 0.2 * _G)
    h = z / gz  # cart-table height z / (g + zdd)
    P = np.eye(n) - h[:, None] * D  # ZMP of each frame, per axis
    # The reference's own angular-momentum rate moves its ZMP by (-Ldot_y, Ldot_x) / (m (g + zdd)).
    shift = np.zeros((n, 2)) if ldot_m is None else np.column_stack([-ldot_m[:, 1], ldot_m[:, 0]]) / gz[:, None]
    H2 = np.zeros((2 * n, 2 * n))
    f2 = np.zeros(2 * n)
    for ax in range(2):
        sl = slice(ax * n, (ax + 1) * n)
        H2[sl, sl] = np.eye(n) + S
        f2[sl] = -c_ref[:, ax]
        H2[ax * n + np.arange(na), ax * n + np.arange(na)] += w_anchor
        f2[ax * n:ax * n + na] -= w_anchor * anchor[:, ax]
    A_rows, upper, row_frame = [], [], []
    for k in range(1, n - 1):
        if polys[k] is None:
            continue
        A, b = halfplanes(polys[k], margin_m)
        for a, bound in zip(A, b):
            r = np.zeros(2 * n)
            r[:n] = a[0] * P[k]
            r[n:] = a[1] * P[k]
            A_rows.append(r)
            upper.append(bound - a @ shift[k])
            row_frame.append(k)
    if not A_rows:
        return np.column_stack([c_ref[:, 0], c_ref[:, 1], z])
    A_zmp, upper = np.array(A_rows), np.array(upper)
    xy, _, flag, _ = daqp.solve(H2, f2, A_zmp, upper, np.full(len(upper), -_INF))
    if (flag != 1 or not np.all(np.isfinite(xy))) and w_slack > 0:
        # No path keeps every ZMP inside: let each frame's ZMP out by a slack s_k >= 0 that costs
        # w_slack s_k^2, so the path is the nearest to feasible instead of none.
        frames = sorted(set(row_frame))
        col = {k: 2 * n + i for i, k in enumerate(frames)}
        ns = len(frames)
        H3 = np.zeros((2 * n + ns, 2 * n + ns))
        H3[:2 * n, :2 * n] = H2
        H3[2 * n:, 2 * n:] = w_slack * np.eye(ns)
        f3 = np.concatenate([f2, np.zeros(ns)])
        A3 = np.zeros((len(upper) + ns, 2 * n + ns))
        A3[:len(upper), :2 * n] = A_zmp
        A3[np.arange(len(upper)), [col[k] for k in row_frame]] = -1.0
        A3[len(upper) + np.arange(ns), 2 * n + np.arange(ns)] = 1.0
        up3 = np.concatenate([upper, np.full(ns, _INF)])
        lo3 = np.concatenate([np.full(len(upper), -_INF), np.zeros(ns)])
        sol, _, flag, _ = daqp.solve(H3, f3, A3, up3, lo3)
        xy = sol[:2 * n] if sol is not None else sol
    if flag != 1 or not np.all(np.isfinite(xy)):
        return None
    return np.column_stack([xy[:n], xy[n:], z])


def plan_com(model, qpos: np.ndarray, fps: float, stance: np.ndarray, com: np.ndarray, margin_m: float = 0.02,
             rate_hz: float = 30.0, window_s: float = 4.0, overlap_s: float = 1.0, min_fall: float = 0.8,
             w_smooth: float = 1e-6, w_anchor: float = 1e3, angmom_rate_per_kg: np.ndarray | None = None,
             w_slack: float = 1e4) -> np.ndarray:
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
        angmom_rate_per_kg: (T, 3) the reference's rate of angular momentum about its centre of mass
            per unit mass (m^2/s^2): the ZMP held in the support is then the whole one,
            p = c - z cdd / (g + zdd) + (-Ldot_y, Ldot_x) / (m (g + zdd)); None: the cart-table part only.
        w_slack: where no path of a window keeps every ZMP inside, each frame's ZMP may leave by a
            slack that costs w_slack per m^2, so the window gets the nearest path to feasible (0: the
            window keeps the reference).
    Frames whose window has no path at all (the solver fails) keep the reference.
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
    ldot = None if angmom_rate_per_kg is None else np.asarray(angmom_rate_per_kg)[frames]
    dt = duration / (n - 1)
    plan = c_ref.copy()
    win = max(int(round(window_s * rate_hz)), 8)
    lap = min(max(int(round(overlap_s * rate_hz)), 2), win // 2)
    start = 0
    while True:
        stop = min(start + win, n)
        anchor = plan[start:start + 2] if start > 0 else c_ref[:2]
        sol = _solve_window(c_ref[start:stop], anchor, polys[start:stop], supported[start:stop], dt, margin_m,
                            min_fall, w_smooth, w_anchor, None if ldot is None else ldot[start:stop], w_slack)
        if sol is not None:
            plan[start:stop] = sol
        if stop == n:
            break
        start = stop - lap
    return CubicSpline(times, plan, axis=0)(np.arange(T) / fps)
