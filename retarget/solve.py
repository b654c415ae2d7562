"""The whole-sequence solver: one least-squares problem over every frame of a clip at once.

Unknowns: the root position and orientation and the free hinge angles of all T
frames, plus one set of calibration offsets for the clip (bone offset vectors,
left/right mirrored). Residuals, each normalised by a natural unit (see
RetargetConfig), weighted by sqrt(weight):

    keypoints   site_j(q_t) - target_j,t                          per 1 cm (map weights)
    posture     hinge angles (pull toward standing)               per rad
    foot level  height difference across each sole                per 1 cm
    contact     stance points: height; motion between frames      per 1 cm; per 2 cm/s
    sole flat   sole corners of flat stance feet: height above floor per 1 cm
    floor       sole corners below z = 0                          per 1 cm
    clearance   sole corners of a foot in swing below its clearance per 1 cm
    smoothness  joint, root and root-rotation accelerations       per 100 rad/s^2, 10 m/s^2
    offsets     calibration offsets                               per 2 cm

Joint ranges are hard: every step is projected into them. Solved by Levenberg-
Marquardt with analytic Jacobians from the batched torch FK: first frame by frame
at ~30 fps (the warm start, from an analytic root pose: keypoints only; a batched
46x46 solve per frame), with frames stuck in a poor minimum restarted from a good
neighbour, alternating with Gauss-Newton steps on the calibration offsets; then,
interpolated to every frame, with the contact and floor rows; then the whole
sequence with the inter-frame terms (smoothness, planted feet), whose normal
equations are block-pentadiagonal (each frame couples to two neighbours on either
side) and are solved exactly by a banded Cholesky factorisation.
"""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np
import scipy.linalg
import torch

from emosim.constants import HUMANOID_FOOT_GEOMS, HUMANOID_JOINTS, HUMANOID_KEYPOINT_SITES, JOINT_INDEX, swap_side
from emosim.errors import RetargetError
from retarget.config import RetargetConfig
from retarget.fk import TorchKinematics, axis_angle_to_matrix, matrix_to_quat

__all__ = ["SolveResult", "solve_sequence", "sole_points", "analytic_root", "offset_parameterisation", "SOLE_PLANE_ELEMENTS"]

_KP_UNIT_M = 0.01
_ACC_UNIT_RAD = 100.0
_ACC_UNIT_M = 10.0
_SLIDE_UNIT_MPS = 0.02
_OFFSET_UNIT_M = 0.02
_REFINE_ITERATIONS = 2  # frame-by-frame iterations after each offset step
_GROUND_ITERATIONS = 5  # frame-by-frame iterations with the contact and floor rows on
_FLOOR_MARGIN_M = 0.002
_SEQUENCE_RTOL = 1e-4  # the whole-sequence solve stops when an iteration gains less than this
_PENETRATION_TOL_M = 1e-3  # ... and no sole corner is deeper than this
_REPAIR_ROUNDS = 2
_TRACE = False
_LM_TRIALS = 5  # damping increases per iteration before a frame gives up


@dataclasses.dataclass(frozen=True)
class SolveResult:
    """Output of `solve_sequence`.

    Attributes:
        qpos: (T, nq) solved generalized positions, hinges within range.
        site_positions_m: (T, 26, 3) keypoint sites, world, m.
        body_positions_m: (T, nbody, 3) body origins, world, m.
        sole_height_m: (T,) lowest sole corner per frame, m.
        body_pos_m: (nbody, 3) body offsets of the fitted model (model.body_pos plus the
            solved calibration offsets), m.
        site_pos_m: (nsite, 3) site offsets of the fitted model, m.
        contact_points_m: (T, 4, 3) the contact channels' points (heel: middle of the rear
            sole edge; toe: the toe keypoint), world, m.
        cost_history: total cost after the warm start and after the whole-sequence solve.
        stage_seconds: wall time of the warm start and of the whole-sequence solve.
    """

    qpos: np.ndarray
    site_positions_m: np.ndarray
    body_positions_m: np.ndarray
    sole_height_m: np.ndarray
    body_pos_m: np.ndarray
    site_pos_m: np.ndarray
    contact_points_m: np.ndarray
    cost_history: tuple[float, ...]
    stage_seconds: dict


def sole_points(model: mujoco.MjModel) -> list[tuple[int, np.ndarray]]:
    """(16,) bottom corners of the four foot boxes (HUMANOID_FOOT_GEOMS order), 4 each:
    (-x,-y), (-x,+y), (+x,-y), (+x,+y) in the geom frame; as (body id, local position)."""
    points = []
    for name in HUMANOID_FOOT_GEOMS:
        g = model.geom(name)
        if g.type[0] != mujoco.mjtGeom.mjGEOM_BOX:
            raise RetargetError(f"foot geom {name} must be a box, got type {int(g.type[0])}")
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, g.quat)
        rot = rot.reshape(3, 3)
        sx, sy, sz = g.size
        for cx, cy in ((-sx, -sy), (-sx, sy), (sx, -sy), (sx, sy)):
            points.append((int(g.bodyid[0]), g.pos + rot @ np.array([cx, cy, -sz])))
    return points


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-9)


def analytic_root(targets_m: np.ndarray, view: str) -> np.ndarray:
    """(T, 3, 3) root orientations from the clip: left = hips (shoulders for the upper view), up = spine."""
    if view == "full":
        left = targets_m[:, JOINT_INDEX["LeftUpperLeg"]] - targets_m[:, JOINT_INDEX["RightUpperLeg"]]
        up = targets_m[:, JOINT_INDEX["T8"]] - targets_m[:, JOINT_INDEX["Pelvis"]]
    else:  # 9-joint view: shoulders at columns 6 (left) and 3 (right); the root stays upright
        left = (targets_m[:, 6] - targets_m[:, 3]) * np.array([1.0, 1.0, 0.0])
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), left.shape)
    left = _unit(left)
    fwd = _unit(np.cross(left, up))
    up = np.cross(fwd, left)
    return np.stack([fwd, left, up], axis=-1)


#: Calibration elements kept in their foot's sole plane (no z offset), see offset_parameterisation.
SOLE_PLANE_ELEMENTS: frozenset[str] = frozenset(
    {"body:right_toe", "body:left_toe", "site:kp_right_toe", "site:kp_left_toe"})


def _mirror_name(name: str) -> str | None:
    """The other side's element name, or None for a midline element."""
    twin = swap_side(name, "right_", "left_")
    return None if twin == name else twin


def offset_parameterisation(model: mujoco.MjModel, point_sites: list[int]
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """How the calibration offsets map onto body and keypoint offsets.

    Each body below the pelvis, and each keypoint site away from its body origin,
    gets an offset; a left element reuses its right twin's with y mirrored, and
    midline elements move only in x and z (the model stays symmetric). The toe bodies
    and toe keypoints (SOLE_PLANE_ELEMENTS) move only in their foot's x and y: a vertical
    offset would hang the toe box below the foot box (or the toe keypoint below the
    sole), and such a foot cannot stand flat; the physics model carries the offsets.

    Returns:
        body_src (nbody,), body_sign (nbody, 3), point_src (S,), point_sign (S, 3), K:
        element i is shifted by sign_i * param[src_i] (src -1: fixed), K parameters.
    """
    keys: dict[str, int] = {}

    def slot(name: str) -> tuple[int, np.ndarray]:
        twin = _mirror_name(name)
        if twin is not None and "left_" in name:
            return keys.setdefault(twin, len(keys)), np.array([1.0, -1.0, 1.0])
        sign = np.array([1.0, 1.0, 1.0]) if twin is not None else np.array([1.0, 0.0, 1.0])
        return keys.setdefault(name, len(keys)), sign

    def plane_slot(name: str) -> tuple[int, np.ndarray]:
        src, sign = slot(name)
        if name in SOLE_PLANE_ELEMENTS:
            sign = sign * np.array([1.0, 1.0, 0.0])
        return src, sign

    body_src = np.full(model.nbody, -1)
    body_sign = np.zeros((model.nbody, 3))
    for b in range(2, model.nbody):
        body_src[b], body_sign[b] = plane_slot("body:" + model.body(b).name)
    point_src = np.full(len(point_sites), -1)
    point_sign = np.zeros((len(point_sites), 3))
    for i, s in enumerate(point_sites):
        if np.linalg.norm(model.site_pos[s]) > 1e-9:
            point_src[i], point_sign[i] = plane_slot("site:" + model.site(s).name)
    return body_src, body_sign, point_src, point_sign, len(keys)


def swing_clearance(flags: np.ndarray, fps: float, clearance_m: float, lift_mps: float) -> np.ndarray:
    """(T, 16) height each sole corner (sole_points order) keeps above the floor while its foot swings.

    A foot swings where neither its heel nor its toe channel is in stance while the other
    foot is; there its eight corners keep min(clearance_m, lift_mps * seconds to the nearest
    stance frame of that foot). 0 in stance, where neither foot is in stance (a gap in the
    labels of a walk, not a flight to lift both feet into), and everywhere for a foot that
    is never in stance in the clip.
    """
    flags = np.asarray(flags, dtype=bool)
    T = flags.shape[0]
    out = np.zeros((T, 16))
    frames = np.arange(T)
    feet = np.stack([flags[:, 0] | flags[:, 1], flags[:, 2] | flags[:, 3]], axis=1)
    for side, (heel, toe) in enumerate(((0, 1), (2, 3))):
        stance = feet[:, side]
        down = np.flatnonzero(stance)
        if down.size == 0 or down.size == T:
            continue
        k = np.clip(np.searchsorted(down, frames), 1, down.size - 1) if down.size > 1 else np.zeros(T, dtype=int)
        gap = np.abs(frames - down[k]) if down.size == 1 else np.minimum(np.abs(frames - down[k - 1]), np.abs(frames - down[k]))
        height = np.minimum(clearance_m, lift_mps * gap / float(fps)) * feet[:, 1 - side]
        out[:, 8 * side: 8 * side + 8] = height[:, None]
    return out


def _skew(v: torch.Tensor) -> torch.Tensor:
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([o, -z, y, z, o, -x, -y, x, o], dim=-1).reshape(v.shape + (3,))


def _log_rot(r: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations -> (N, 3) rotation vectors (small and moderate angles)."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    ang = np.arccos(cos)
    vee = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=-1)
    scale = np.where(ang < 1e-6, 0.5, ang / (2 * np.sin(np.maximum(ang, 1e-6))))
    return vee * scale[:, None]


def _second_difference_gram(T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonals (T,), (T-1,), (T-2,) of D^T D for the (T-2, T) second-difference matrix D."""
    d0, d1, d2 = np.zeros(T), np.zeros(max(T - 1, 0)), np.zeros(max(T - 2, 0))
    for r in range(T - 2):
        c = (1.0, -2.0, 1.0)
        for i in range(3):
            d0[r + i] += c[i] ** 2
        d1[r] += c[0] * c[1]
        d1[r + 1] += c[1] * c[2]
        d2[r] += c[0] * c[2]
    return d0, d1, d2


def _second_difference_t(a: np.ndarray, T: int) -> np.ndarray:
    """D^T a for a (T-2, k) array of second differences -> (T, k)."""
    out = np.zeros((T,) + a.shape[1:])
    out[:-2] += a
    out[1:-1] -= 2 * a
    out[2:] += a
    return out


class _Problem:
    """State, residuals and normal equations of one retargeting solve."""

    def __init__(self, model, targets_m, sites, weights, contacts, fps, view, held_joints, config):
        self.cfg = config
        self.model = model
        self.dtype = torch.float64
        self.T = T = targets_m.shape[0]
        self.fps = float(fps)
        self.view = view
        self.kp_sites = [model.site(s).id for s in HUMANOID_KEYPOINT_SITES]
        points = [(int(model.site_bodyid[i]), model.site_pos[i].copy()) for i in self.kp_sites] + sole_points(model)
        self.kin = kin = TorchKinematics(model, points=points, dtype=self.dtype)
        self.n_kp = n_kp = len(self.kp_sites)
        self.P = len(points)
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=self.dtype)  # noqa: E731
        self.map_idx = np.array([HUMANOID_KEYPOINT_SITES.index(s) for s in sites])
        self.pelvis_col = list(sites).index("kp_pelvis") if "kp_pelvis" in sites else list(sites).index("kp_t8")
        w = np.asarray(weights, dtype=np.float64)
        self.kp_scale = t(np.sqrt(config.w_keypoint * w / w.sum()) / _KP_UNIT_M)
        self.tgt = t(np.array(targets_m))
        sole0 = n_kp
        rt, lt = HUMANOID_KEYPOINT_SITES.index("kp_right_toe"), HUMANOID_KEYPOINT_SITES.index("kp_left_toe")
        # Contact channel -> points: heel channels use the rear sole corners of the foot box,
        # toe channels the toe keypoint and the front sole corners of the toe box.
        self.channel_points = [[sole0 + 0, sole0 + 1], [rt, sole0 + 6, sole0 + 7],
                               [sole0 + 8, sole0 + 9], [lt, sole0 + 14, sole0 + 15]]
        self.flags = np.asarray(contacts, dtype=bool)
        # (-y, +y) corner pairs of each foot box, rear and front (see sole_points).
        self.level_pairs = (np.array([sole0 + 4 * g + c for g in range(4) for c in (0, 2)]),
                            np.array([sole0 + 4 * g + c for g in range(4) for c in (1, 3)]))
        # Sole corners held on the floor (T, 16), sole_points order (foot, toe box per side):
        # a foot with heel and toe planted is flat, all eight corners of its foot and toe
        # boxes. A foot on its heel or toe alone is left to the contact rows (heel edge; toe
        # keypoint and tip): it is rolling, and flattening its toe box at a toe-first landing
        # drove the foot box's front edge into the floor.
        flat = np.zeros((T, 16), dtype=bool)
        for side, (heel, toe) in enumerate(((0, 1), (2, 3))):
            flat[:, 8 * side: 8 * side + 8] = (self.flags[:, heel] & self.flags[:, toe])[:, None]
        self.flat_on = t(flat.astype(np.float64))
        self.clearance_m = t(swing_clearance(self.flags, self.fps, config.swing_clearance_m, config.swing_lift_mps))
        held = set(held_joints)
        self.free = np.array([i for i, n in enumerate(HUMANOID_JOINTS) if n not in held], dtype=np.int64)
        self.F = len(self.free)
        self.n = 6 + self.F
        self.lo = t(kin.hinge_range[:, 0])
        self.hi = t(kin.hinge_range[:, 1])
        self.upright = view == "upper"
        # hinge -> point mask: a hinge moves the points of its body's subtree
        self.hinge_mask = t(kin.subtree[kin.hinge_body][:, kin.point_body].T)  # (P, H)
        # Calibration offsets
        bsrc, bsign, psrc, psign, K = offset_parameterisation(model, self.kp_sites)
        psrc = np.concatenate([psrc, np.full(self.P - n_kp, -1)])
        psign = np.concatenate([psign, np.zeros((self.P - n_kp, 3))])
        self.K = K
        onehot_b = np.zeros((model.nbody, K + 1))
        onehot_b[np.arange(model.nbody), np.where(bsrc < 0, K, bsrc)] = 1
        self.onehot_b = t(onehot_b[:, :K])
        self.body_sign = t(bsign)
        self.point_sign = t(psign)
        self.psrc = psrc
        self.body_subtree_pts = t(kin.subtree[:, kin.point_body])  # (nbody, P)
        self.offsets = torch.zeros(K, 3, dtype=self.dtype)
        # State: analytic root, neutral hinges
        r0 = analytic_root(np.asarray(targets_m), view)
        self.R = t(r0)
        if self.upright:
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            t8 = data.site_xpos[model.site("kp_t8").id] - data.xpos[1]
            root = np.asarray(targets_m)[:, list(sites).index("kp_t8")] - r0 @ t8
            root[:, 2] = data.xpos[1, 2]
        else:
            pel = model.site_pos[model.site("kp_pelvis").id]
            root = np.asarray(targets_m)[:, list(sites).index("kp_pelvis")] - r0 @ pel
        self.root = t(root)
        self.q = torch.zeros(T, kin.n_hinges, dtype=self.dtype)
        # Which of the 6 root dofs move: all, or (upper view) x, y and yaw only.
        self.root_dof = np.arange(6) if not self.upright else np.array([0, 1, 5])
        active = np.concatenate([self.root_dof, 6 + np.arange(self.F)])
        self.active = active

    # ----------------------------------------------------------------- shape
    def shape(self, offsets=None):
        off = self.offsets if offsets is None else offsets
        body_pos = self.kin.body_pos + self.body_sign * (self.onehot_b @ off)
        local = self.kin.point_local.clone()
        idx = np.flatnonzero(self.psrc >= 0)
        local[idx] = local[idx] + self.point_sign[idx] * off[self.psrc[idx]]
        return body_pos, local

    # ------------------------------------------------------------- kinematics
    def points(self, root, R, q, offsets=None):
        body_pos, local = self.shape(offsets)
        return self.kin.positions(root, R, q, body_pos, local)

    def jacobians(self):
        """Points (T, P, 3), pose Jacobian (T, P, 3, n) and frames for the current state."""
        body_pos, local = self.shape()
        xpos, xmat, axis, anchor = self.kin.frames_and_axes(self.root, self.R, self.q, body_pos)
        pb = self.kin._pt_body
        p = xpos[:, pb] + (xmat[:, pb] @ local[None, :, :, None])[..., 0]
        T, P = p.shape[:2]
        eye = torch.eye(3, dtype=self.dtype).expand(T, P, 3, 3)
        # d p / d (hinge f) = axis_f x (p - anchor_f) for points below the hinge, 0 elsewhere.
        lever = p[:, :, None, :] - anchor[:, None, self.free, :]  # (T, P, F, 3)
        a = axis[:, None, self.free, :]
        lx, ly, lz = lever.unbind(-1)
        ax, ay, az = a.unbind(-1)
        mask = self.hinge_mask[None, :, self.free]
        hj = torch.stack([(ay * lz - az * ly) * mask, (az * lx - ax * lz) * mask, (ax * ly - ay * lx) * mask], dim=2)
        J = torch.cat([eye, -_skew(p - self.root[:, None]), hj], dim=3)
        return p, J, xpos, xmat

    # -------------------------------------------------------------- residuals
    def frame_residuals(self, p, q, J=None, ground=True):
        """Per-frame point residuals (T, m) [and Jacobians (T, m, n)]; `ground`: with contact and floor rows."""
        cfg = self.cfg
        rows, jrows = [], []
        s = self.kp_scale[None, :, None]
        rows.append(((p[:, self.map_idx] - self.tgt) * s).flatten(1))
        if J is not None:
            jrows.append((J[:, self.map_idx] * s[..., None]).flatten(1, 2))
        if cfg.w_foot_level > 0:
            # Sole corners across the foot at the same height: the foot does not roll about its
            # long axis, which the heel and toe keypoints alone leave free.
            sl = cfg.w_foot_level**0.5 / _KP_UNIT_M
            a, b = self.level_pairs
            rows.append((p[:, a, 2] - p[:, b, 2]) * sl)
            if J is not None:
                jrows.append((J[:, a, 2] - J[:, b, 2]) * sl)
        if cfg.w_contact > 0 and ground:
            sc = cfg.w_contact**0.5 / _KP_UNIT_M
            for k, idx in enumerate(self.channel_points):
                on = torch.as_tensor(self.flags[:, k], dtype=self.dtype)[:, None]
                rows.append(p[:, idx, 2] * on * sc)
                if J is not None:
                    jrows.append(J[:, idx, 2] * on[..., None] * sc)
        if cfg.w_sole_flat > 0 and ground:
            # One-sided, down to the floor row's margin: a corner above it is pulled down, none
            # is pushed below (pulling all eight corners to z = 0 on a foot that the keypoints
            # roll drove its low edge into the floor at heel strike).
            sp = cfg.w_sole_flat**0.5 / _KP_UNIT_M
            z = p[:, self.n_kp:, 2] - _FLOOR_MARGIN_M
            on = self.flat_on * (z > 0).to(self.dtype) * sp
            rows.append(z * on)
            if J is not None:
                jrows.append(J[:, self.n_kp:, 2] * on[..., None])
        if cfg.w_swing_clearance > 0 and ground:
            # One-sided: a swing foot's corner under its clearance is pushed up, none pulled down.
            sw = cfg.w_swing_clearance**0.5 / _KP_UNIT_M
            z = p[:, self.n_kp:, 2] - self.clearance_m
            on = ((z < 0) & (self.clearance_m > 0)).to(self.dtype) * sw
            rows.append(z * on)
            if J is not None:
                # The swing leg lifts its foot: the rows move its hinges, not the root (lifting the
                # whole body by a few mm at every landing jerked the centre of mass).
                jr = J[:, self.n_kp:, 2] * on[..., None]
                jr[..., :6] = 0.0
                jrows.append(jr)
        if cfg.w_floor > 0 and ground:
            sf = cfg.w_floor**0.5 / _KP_UNIT_M
            # Aim a little above the floor: the one-sided penalty then ends with the soles on or
            # just above z = 0 instead of converging onto it from below.
            z = p[:, self.n_kp:, 2] - _FLOOR_MARGIN_M
            below = (z < 0).to(self.dtype)
            rows.append(z * below * sf)
            if J is not None:
                jrows.append(J[:, self.n_kp:, 2] * below[..., None] * sf)
        r = torch.cat(rows, dim=1)
        Jr = torch.cat(jrows, dim=1) if J is not None else None
        return r, Jr

    def hinge_terms(self, q):
        """Posture prior: cost (T,), gradient (T, F), Hessian diagonal (T, F).

        Joint ranges need no term: every step is projected into them (see `_apply`), and
        dofs pushed against a bound leave the step (see `_blocked`).
        """
        qf = q[:, self.free]
        w = self.cfg.w_posture
        return w * (qf * qf).sum(1), w * qf, torch.full_like(qf, w)

    def seq_costs(self, p, root, R, q, parts=None):
        """Inter-frame costs: smoothness and stance sliding (scalar; `parts` dict gets the terms)."""
        cfg = self.cfg
        total = 0.0
        parts = {} if parts is None else parts
        T = self.T
        if T >= 3 and cfg.w_smooth > 0:
            f2 = self.fps**2
            acc_q = (q[2:] - 2 * q[1:-1] + q[:-2])[:, self.free] * f2 / _ACC_UNIT_RAD
            acc_p = (root[2:] - 2 * root[1:-1] + root[:-2]) * f2 / _ACC_UNIT_M
            v = _log_rot((R[1:] @ R[:-1].transpose(1, 2)).numpy())
            acc_r = (v[1:] - v[:-1]) * f2 / _ACC_UNIT_RAD
            parts["smooth_hinge"] = cfg.w_smooth * float((acc_q**2).sum())
            parts["smooth_root_pos"] = cfg.w_smooth * float((acc_p**2).sum())
            parts["smooth_root_rot"] = cfg.w_smooth * float((acc_r**2).sum())
            total += parts["smooth_hinge"] + parts["smooth_root_pos"] + parts["smooth_root_rot"]
        if T >= 2 and cfg.w_slide > 0:
            c = cfg.w_slide**0.5 * self.fps / _SLIDE_UNIT_MPS
            for k, idx in enumerate(self.channel_points):
                pair = self.flags[1:, k] & self.flags[:-1, k]
                if pair.any():
                    d = (p[1:, idx, :2] - p[:-1, idx, :2])[torch.as_tensor(pair)] * c
                    parts["slide"] = parts.get("slide", 0.0) + float((d * d).sum())
                    total += float((d * d).sum())
        return total

    def total_cost(self, root, R, q, offsets=None, sequence=True, ground=True):
        p = self.points(root, R, q, offsets)
        r, _ = self.frame_residuals(p, q, ground=ground)
        hc, _, _ = self.hinge_terms(q)
        per_frame = (r * r).sum(1) + hc
        total = float(per_frame.sum())
        off = self.offsets if offsets is None else offsets
        total += self.T * self.cfg.w_offset * float((off * off).sum()) / _OFFSET_UNIT_M**2
        if sequence:
            total += self.seq_costs(p, root, R, q)
        return total, per_frame

    # ------------------------------------------------------------------ steps
    def _apply(self, delta):
        """State after a (T, n) step (root position, world rotation increment, free hinges)."""
        full = torch.zeros(self.T, self.n, dtype=self.dtype)
        full[:, self.active] = delta[:, self.active]
        root = self.root + full[:, 0:3]
        R = axis_angle_to_matrix(full[:, 3:6]) @ self.R
        q = self.q.clone()
        # Projected step: hinges never leave their ranges (no limit term needed in the cost).
        q[:, self.free] = torch.maximum(torch.minimum(q[:, self.free] + full[:, 6:], self.hi[self.free]), self.lo[self.free])
        return root, R, q

    def normal_equations(self, ground=True):
        """Per-frame blocks H (T, n, n), g (T, n) of the frame-local terms at the current state."""
        p, J, _, _ = self.jacobians()
        r, Jr = self.frame_residuals(p, self.q, J, ground=ground)
        H = Jr.transpose(1, 2) @ Jr
        g = (Jr.transpose(1, 2) @ r[..., None])[..., 0]
        _, hg, hd = self.hinge_terms(self.q)
        g[:, 6:] += hg
        idx = torch.arange(6, self.n)
        H[:, idx, idx] += hd
        return p, J, H, g

    def _blocked(self, g):
        """(T, n) bool: held root dofs, and hinges at a bound that the gradient pushes outward."""
        qf = self.q[:, self.free]
        eps = 1e-9
        at_lo = (qf <= self.lo[self.free] + eps) & (g[:, 6:] > 0)
        at_hi = (qf >= self.hi[self.free] - eps) & (g[:, 6:] < 0)
        blocked = torch.zeros(g.shape, dtype=torch.bool)
        blocked[:, 6:] = at_lo | at_hi
        blocked[:, np.setdiff1d(np.arange(6), self.root_dof)] = True
        return blocked

    def _restrict(self, H, g):
        """Take blocked dofs (see `_blocked`) out of per-frame systems: zero rows/cols, unit diagonal."""
        blocked = self._blocked(g)
        keep = (~blocked).to(self.dtype)
        H = H * keep[:, :, None] * keep[:, None, :] + torch.diag_embed(blocked.to(self.dtype))
        return H, g * keep

    def frame_lm(self, iterations, ground=True):
        """Levenberg-Marquardt frame by frame (no inter-frame terms), batched over T.

        `ground=False` leaves out the contact and floor rows: the warm start first fits the
        keypoints alone, because the floor's one-sided penalty, met from a straight-legged
        initial pose, would rather lift the pelvis than bend the knees.
        """
        lam = torch.full((self.T,), 1e-3, dtype=self.dtype)
        _, cost = self.total_cost(self.root, self.R, self.q, sequence=False, ground=ground)
        eye = torch.eye(self.n, dtype=self.dtype)
        for _ in range(iterations):
            _, _, H, g = self.normal_equations(ground=ground)
            H, g = self._restrict(H, g)
            diag = torch.diagonal(H, dim1=1, dim2=2)
            todo = torch.ones(self.T, dtype=torch.bool)
            for _trial in range(_LM_TRIALS):  # rejected frames retry with more damping
                A = H + lam[:, None, None] * (torch.diag_embed(diag) + 1e-6 * eye)
                delta = -torch.linalg.solve(A, g) * todo[:, None]
                root, R, q = self._apply(delta)
                _, new = self.total_cost(root, R, q, sequence=False, ground=ground)
                ok = todo & (new < cost)
                self.root = torch.where(ok[:, None], root, self.root)
                self.R = torch.where(ok[:, None, None], R, self.R)
                self.q = torch.where(ok[:, None], q, self.q)
                cost = torch.where(ok, new, cost)
                lam = torch.where(ok, lam * 0.3, torch.where(todo, lam * 10, lam)).clamp(1e-7, 1e7)
                todo = todo & ~ok
                if not bool(todo.any()):
                    break

    def repair(self, threshold_m: float, iterations: int) -> int:
        """Restart frames stuck in a poor local minimum from their nearest good neighbour.

        A frame whose worst keypoint misses by more than `threshold_m` after the warm start
        takes the hinge angles and root orientation of the nearest frame that does not (its
        root placed at its own pelvis target), then is solved again; returns how many
        frames were restarted.
        """
        p = self.points(self.root, self.R, self.q)
        worst = (p[:, self.map_idx] - self.tgt).norm(dim=-1).max(dim=1).values.numpy()
        bad = worst > threshold_m
        if not bad.any() or bad.all():
            return 0
        good = np.flatnonzero(~bad)
        src = good[np.abs(np.flatnonzero(bad)[:, None] - good[None, :]).argmin(axis=1)]
        dst = np.flatnonzero(bad)
        before = (self.root.clone(), self.R.clone(), self.q.clone())
        _, cost_before = self.total_cost(*before, sequence=False, ground=False)
        self.q[dst] = self.q[src]
        self.R[dst] = self.R[src]
        self.root[dst] = self.root[src] + (self.tgt[dst, self.pelvis_col] - self.tgt[src, self.pelvis_col])
        self.frame_lm(iterations, ground=False)
        # A restart that ends worse than the frame's own solution is undone.
        _, cost_after = self.total_cost(self.root, self.R, self.q, sequence=False, ground=False)
        worse = cost_after > cost_before
        self.root = torch.where(worse[:, None], before[0], self.root)
        self.R = torch.where(worse[:, None, None], before[1], self.R)
        self.q = torch.where(worse[:, None], before[2], self.q)
        return len(dst)

    def offset_step(self):
        """One Gauss-Newton step on the calibration offsets with the poses fixed."""
        if self.K == 0:
            return
        body_pos, local = self.shape()
        xpos, xmat = self.kin.body_frames(self.root, self.R, self.q, body_pos)
        # d point / d offset: a body offset moves its subtree's points by R_parent; a keypoint
        # offset moves that point by its body's rotation.
        par = xmat[:, self.kin.body_parent] * self.body_sign[None, :, None, :]  # (T, nbody, 3, 3)
        Jo = torch.einsum("bp,bk,tbxy->tpxky", self.body_subtree_pts, self.onehot_b, par)
        idx = np.flatnonzero(self.psrc >= 0)
        rot = xmat[:, self.kin._pt_body[idx]] * self.point_sign[idx][None, :, None, :]
        Jo[:, idx, :, self.psrc[idx], :] += rot.permute(1, 0, 2, 3)
        Jo = Jo.reshape(self.T, self.P, 3, 3 * self.K)
        p = self.points(self.root, self.R, self.q)
        r, Jr = self.frame_residuals(p, self.q, Jo, ground=False)
        wreg = self.T * self.cfg.w_offset / _OFFSET_UNIT_M**2
        H = torch.einsum("tmi,tmj->ij", Jr, Jr) + wreg * torch.eye(3 * self.K, dtype=self.dtype)
        g = torch.einsum("tmi,tm->i", Jr, r) + wreg * self.offsets.flatten()
        base, _ = self.total_cost(self.root, self.R, self.q, sequence=False, ground=False)
        step = -torch.linalg.solve(H, g).reshape(self.K, 3)
        for scale in (1.0, 0.5, 0.25):
            cand = self.offsets + scale * step
            new, _ = self.total_cost(self.root, self.R, self.q, offsets=cand, sequence=False, ground=False)
            if new < base:
                self.offsets = cand
                return

    def sequence_lm(self, iterations):
        """Levenberg-Marquardt over the whole sequence: banded normal equations, exact solve."""
        T, n, cfg = self.T, self.n, self.cfg
        lam = 1e-3
        cost, _ = self.total_cost(self.root, self.R, self.q)
        d0, d1, d2 = _second_difference_gram(T)
        f2 = self.fps**2
        csm = np.zeros(n)  # smoothness weight per variable
        csm[0:3] = cfg.w_smooth * (f2 / _ACC_UNIT_M) ** 2
        csm[3:6] = cfg.w_smooth * (f2 / _ACC_UNIT_RAD) ** 2
        csm[6:] = cfg.w_smooth * (f2 / _ACC_UNIT_RAD) ** 2
        if T < 3:
            csm[:] = 0
        cs = cfg.w_slide * (self.fps / _SLIDE_UNIT_MPS) ** 2
        for _ in range(iterations):
            converged = False
            p, J, H, g = self.normal_equations()
            H, g = H.numpy().copy(), g.numpy().copy()
            off1 = np.zeros((max(T - 1, 0), n, n))
            off2 = np.zeros((max(T - 2, 0), n, n))
            # smoothness: c_v^2 D^T D per variable
            if T >= 3 and cfg.w_smooth > 0:
                di = np.arange(n)
                H[:, di, di] += d0[:, None] * csm
                off1[:, di, di] += d1[:, None] * csm
                off2[:, di, di] += d2[:, None] * csm
                x = np.concatenate([self.root.numpy(), np.zeros((T, 3)), self.q[:, self.free].numpy()], axis=1)
                acc = x[2:] - 2 * x[1:-1] + x[:-2]
                v = _log_rot((self.R[1:] @ self.R[:-1].transpose(1, 2)).numpy())
                acc[:, 3:6] = v[1:] - v[:-1]
                g += _second_difference_t(acc, T) * csm
            # stance sliding: r = c (p_{t+1} - p_t)_xy
            if T >= 2 and cfg.w_slide > 0:
                Jn, pn = J.numpy(), p.numpy()
                for k, idx in enumerate(self.channel_points):
                    pair = np.flatnonzero(self.flags[1:, k] & self.flags[:-1, k])
                    if len(pair) == 0:
                        continue
                    Ja = Jn[pair][:, idx, :2].reshape(len(pair), -1, n)
                    Jb = Jn[pair + 1][:, idx, :2].reshape(len(pair), -1, n)
                    d = (pn[pair + 1][:, idx, :2] - pn[pair][:, idx, :2]).reshape(len(pair), -1)
                    JaT, JbT = Ja.transpose(0, 2, 1), Jb.transpose(0, 2, 1)
                    H[pair] += cs * (JaT @ Ja)
                    H[pair + 1] += cs * (JbT @ Jb)
                    off1[pair] -= cs * (JbT @ Ja)  # block (t+1, t)
                    g[pair] -= cs * (JaT @ d[..., None])[..., 0]
                    g[pair + 1] += cs * (JbT @ d[..., None])[..., 0]
            # Blocked dofs (held root dofs, hinges pushed against a bound): decoupled, zero step.
            keep = (~self._blocked(torch.as_tensor(g))).numpy().astype(np.float64)
            H = H * keep[:, :, None] * keep[:, None, :] + np.eye(n)[None] * (1 - keep)[:, None, :]
            off1 = off1 * keep[1:, :, None] * keep[:-1, None, :]
            off2 = off2 * keep[2:, :, None] * keep[:-2, None, :]
            g = g * keep
            while True:
                delta = self._banded_solve(H, off1, off2, g, lam)
                root, R, q = self._apply(torch.as_tensor(delta))
                new, _ = self.total_cost(root, R, q)
                if new < cost:
                    converged = cost - new < _SEQUENCE_RTOL * cost and not self._penetrates(root, R, q)
                    self.root, self.R, self.q, cost = root, R, q, new
                    lam = max(lam * 0.3, 1e-7)
                    if _TRACE:
                        print(f"sequence LM: cost {cost:.6g} lam {lam:.1e}")
                    break
                lam *= 10
                if lam > 1e6:
                    return
            if converged:
                return

    def _penetrates(self, root, R, q) -> bool:
        """Some sole corner lies deeper than _PENETRATION_TOL_M below the floor.

        The floor's one-sided rows cost little against the whole sequence's total, so the
        relative-gain stop alone can leave a corner a few mm deep after a step overshoots it.
        """
        if self.cfg.w_floor <= 0:
            return False
        p = self.points(root, R, q)
        return bool(p[:, self.n_kp:, 2].min() < -_PENETRATION_TOL_M)

    @staticmethod
    def _banded_solve(H, off1, off2, g, lam):
        """Solve (H + lam diag) x = -g for the block-pentadiagonal H (blocks (t,t), (t+1,t), (t+2,t))."""
        T, n, _ = H.shape
        Hd = H.copy()
        di = np.arange(n)
        Hd[:, di, di] += lam * (np.abs(H[:, di, di]) + 1e-6)
        # Block column t holds rows t..t+2 (blocks H_t, off1_t, off2_t) below the diagonal;
        # LAPACK's lower band form is ab[r, c] = A[c + r, c], read off with a strided view.
        cols = np.zeros((T, 4 * n, n))
        cols[:, :n] = np.tril(Hd)
        if T > 1:
            cols[:-1, n:2 * n] = off1
        if T > 2:
            cols[:-2, 2 * n:3 * n] = off2
        kd = min(3 * n - 1, T * n - 1)
        st, sr, sc = cols.strides
        ab = np.lib.stride_tricks.as_strided(cols, shape=(kd + 1, T, n), strides=(sr, st, sr + sc)).reshape(kd + 1, T * n)
        sol = scipy.linalg.solveh_banded(ab, -g.reshape(-1), lower=True, check_finite=False)
        return sol.reshape(T, n)


def _interpolate(keys: np.ndarray, root: torch.Tensor, R: torch.Tensor, q: torch.Tensor, T: int):
    """Poses at key frames -> all T frames: linear for positions and hinges, slerp for the root."""
    from scipy.spatial.transform import Rotation, Slerp

    frames = np.arange(T)
    dtype = root.dtype
    lin = lambda x: torch.as_tensor(  # noqa: E731
        np.stack([np.interp(frames, keys, col) for col in x.numpy().reshape(len(keys), -1).T], axis=1), dtype=dtype)
    rot = Slerp(keys, Rotation.from_matrix(R.numpy()))(frames).as_matrix()
    return lin(root), torch.as_tensor(rot, dtype=dtype), lin(q).reshape(T, -1)


def solve_sequence(
    model: mujoco.MjModel,
    targets_m: np.ndarray,
    sites: tuple[str, ...],
    weights: tuple[float, ...],
    contacts: np.ndarray,
    fps: float,
    view: str = "full",
    held_joints: tuple[str, ...] = (),
    config: RetargetConfig = RetargetConfig(),
) -> SolveResult:
    """Solve the whole sequence.

    Args:
        model: the (scaled) humanoid.
        targets_m: (T, J, 3) calibrated joint positions (floor z = 0), m.
        sites: (J,) site followed by each target.
        weights: (J,) keypoint weights.
        contacts: (T, 4) stance flags (RightFoot, RightToe, LeftFoot, LeftToe).
        fps: frame rate.
        view: "full", or "upper" (root kept upright at standing height).
        held_joints: hinges kept at 0 rad.
        config: solver settings.
    """
    clock = time.perf_counter()
    targets_m = np.asarray(targets_m, dtype=np.float64)
    T = targets_m.shape[0]
    prob = _Problem(model, targets_m, sites, weights, contacts, fps, view, held_joints, config)
    history = []
    # Keypoint-only warm start and calibration offsets on every `stride`-th frame (about
    # config.warm_fps), interpolated to all frames: the warm start is per-frame IK, so
    # it needs no more than the frame rate at which poses change.
    stride = max(1, int(round(float(fps) / config.warm_fps))) if config.warm_fps > 0 else 1
    keys = np.unique(np.concatenate([np.arange(0, T, stride), [T - 1]]))
    warm = prob if len(keys) == T else _Problem(
        model, targets_m[keys], sites, weights, np.asarray(contacts)[keys], float(fps) / stride, view, held_joints, config)
    warm.frame_lm(config.warm_iterations, ground=False)
    for _ in range(_REPAIR_ROUNDS):
        if warm.repair(config.repair_threshold_m, config.warm_iterations) == 0:
            break
    if config.fit_offsets:
        for _ in range(config.offset_rounds):
            warm.offset_step()
            warm.frame_lm(_REFINE_ITERATIONS, ground=False)
    # The contact and floor rows join at the key frames; interpolating their poses gives the
    # whole-sequence solve a smooth start, where frame-by-frame solves at the full rate jitter.
    warm.frame_lm(_GROUND_ITERATIONS, ground=True)
    if warm is not prob:
        prob.offsets = warm.offsets
        prob.root, prob.R, prob.q = _interpolate(keys, warm.root, warm.R, warm.q, T)
    seconds = {"warm_start_s": time.perf_counter() - clock}
    history.append(prob.total_cost(prob.root, prob.R, prob.q)[0])
    clock = time.perf_counter()
    if config.iterations > 0:
        prob.sequence_lm(config.iterations)
    history.append(prob.total_cost(prob.root, prob.R, prob.q)[0])
    seconds["sequence_s"] = time.perf_counter() - clock
    if not all(np.isfinite(history)):
        raise RetargetError(f"whole-sequence solve diverged (cost history {history})")

    with torch.no_grad():
        q = torch.maximum(torch.minimum(prob.q, prob.hi), prob.lo)
        body_pos, local = prob.shape()
        xpos, _ = prob.kin.body_frames(prob.root, prob.R, q, body_pos)
        pts = prob.kin.positions(prob.root, prob.R, q, body_pos, local).numpy()
    T = prob.T
    qpos = np.tile(model.qpos0, (T, 1))
    qpos[:, 0:3] = prob.root.numpy()
    quat = matrix_to_quat(prob.R.numpy())
    for t in range(1, T):  # one hemisphere frame to frame: no sign flips in the track
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    qpos[:, 3:7] = quat
    qpos[:, prob.kin.hinge_qpos] = q.numpy()
    site_pos = model.site_pos.copy()
    site_pos[prob.kp_sites] = local[: prob.n_kp].numpy()
    n_kp = prob.n_kp
    contact_points = np.stack([pts[:, idx[:2]].mean(axis=1) if len(idx) == 2 else pts[:, idx[0]]
                               for idx in prob.channel_points], axis=1)
    return SolveResult(
        qpos=qpos,
        site_positions_m=pts[:, :n_kp],
        body_positions_m=xpos.numpy(),
        sole_height_m=pts[:, n_kp:, 2].min(axis=1),
        body_pos_m=body_pos.numpy(),
        site_pos_m=site_pos,
        contact_points_m=contact_points,
        cost_history=tuple(history),
        stage_seconds=seconds,
    )
