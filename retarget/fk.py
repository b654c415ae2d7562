"""Batched forward kinematics of a MuJoCo model in torch, differentiable, over T frames at once.

`TorchKinematics` reads a compiled `mujoco.MjModel` (a tree of bodies with one
free root and hinge joints at the body origins) and computes world positions of
body-fixed points for a whole sequence in one pass. Bodies at the same tree
depth are processed together, so a pass costs ~depth (7) batched matrix
products, not one per body; that is what makes a whole-sequence solve cheap.

Rotation conventions are MuJoCo's: a body's frame is its parent's frame times
(body_pos, body_quat), then each of its joints rotates it in order about the
joint axis in the current body frame; a free joint replaces the frame.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from emosim.errors import ConfigError
from emosim.geometry import matrix_to_quat, quat_to_matrix as quat_to_matrix_np

__all__ = ["TorchKinematics", "quat_to_matrix", "axis_angle_to_matrix", "matrix_to_quat"]


def quat_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3) rotation matrices."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors (axis * angle, rad) -> (..., 3, 3), smooth at zero."""
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)
    theta = torch.sqrt(theta2 + 1e-24)
    # sin(t)/t and (1-cos t)/t^2 with Taylor series near 0, where the direct forms are 0/0.
    small = theta2 < 1e-8
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / (theta2 + 1e-30))
    x, y, z = rotvec.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(rotvec.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


class TorchKinematics:
    """World positions of body-fixed points for batches of poses of one MuJoCo model.

    Args:
        model: compiled model with body 1 the free-jointed root and only hinge joints
            elsewhere, each anchored at its body's origin (assets/humanoid.xml is so built).
        points: (P, 2) list of (body id, (3,) local position m) to evaluate; default: every site.
        dtype, device: torch dtype / device of the computation.
    """

    def __init__(self, model: mujoco.MjModel, points: list[tuple[int, np.ndarray]] | None = None,
                 dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"):
        free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
        hinges = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
        if free.tolist() != [0] or model.jnt_bodyid[0] != 1 or len(hinges) != model.njnt - 1:
            raise ConfigError("TorchKinematics needs one free joint on body 1 and hinges elsewhere")
        if np.abs(model.jnt_pos[hinges]).max(initial=0.0) > 0:
            raise ConfigError("TorchKinematics needs every hinge anchored at its body origin (joint pos = 0)")
        self.model = model
        self.dtype, self.device = dtype, device
        self.nbody = model.nbody
        self.n_hinges = len(hinges)
        #: qpos address of each hinge, in joint order (the order of the `hinges` argument).
        self.hinge_qpos = np.asarray(model.jnt_qposadr[hinges])
        self.hinge_range = np.asarray(model.jnt_range[hinges])
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype, device=device)  # noqa: E731
        axes = np.asarray(model.jnt_axis[hinges], dtype=np.float64)
        k = np.zeros((len(hinges), 3, 3))
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        k -= k.transpose(0, 2, 1)
        self._k, self._k2 = t(k), t(k @ k)
        # Per body: up to 3 hinge slots, padded with index n_hinges (an identity rotation).
        max_j = int(model.body_jntnum[2:].max(initial=0))
        slots = np.full((model.nbody, max(max_j, 1)), len(hinges), dtype=np.int64)
        hinge_pos = {int(j): i for i, j in enumerate(hinges)}
        for b in range(2, model.nbody):
            for s in range(model.body_jntnum[b]):
                slots[b, s] = hinge_pos[int(model.body_jntadr[b]) + s]
        self._slots = torch.as_tensor(slots, device=device)
        hinge_body = np.asarray(model.jnt_bodyid[hinges])
        self._hinge_body = torch.as_tensor(hinge_body, device=device)
        self._hinge_parent = torch.as_tensor(model.body_parentid[hinge_body], device=device)
        self._hinge_slot = torch.as_tensor(hinges - model.body_jntadr[hinge_body], device=device)
        self._axes = t(axes)
        #: (nbody, nbody) bool: ancestor[a, b] is True when body b is a (non-strict) descendant of a.
        anc = np.zeros((model.nbody, model.nbody), dtype=bool)
        for b in range(model.nbody):
            a = b
            while True:
                anc[a, b] = True
                if a == 0:
                    break
                a = model.body_parentid[a]
        self.subtree = anc
        self.hinge_body = hinge_body
        self.body_parent = np.asarray(model.body_parentid)
        r0 = quat_to_matrix_np(model.body_quat)
        self._r0, self._p0 = t(r0), t(model.body_pos)
        depth = np.zeros(model.nbody, dtype=np.int64)
        for b in range(1, model.nbody):
            depth[b] = depth[model.body_parentid[b]] + 1
        self._levels = [
            (torch.as_tensor(np.flatnonzero(depth == d), device=device),
             torch.as_tensor(model.body_parentid[depth == d], device=device))
            for d in range(2, int(depth.max()) + 1)
        ]
        if points is None:
            points = [(int(model.site_bodyid[i]), model.site_pos[i]) for i in range(model.nsite)]
        self.set_points(points)

    def set_points(self, points: list[tuple[int, np.ndarray]]) -> None:
        """Choose the body-fixed points that `positions` returns, (P,) (body id, local pos m)."""
        self._pt_body = torch.as_tensor([int(b) for b, _ in points], device=self.device, dtype=torch.long)
        self.point_body = np.array([int(b) for b, _ in points])
        self._pt_local = torch.as_tensor(np.array([p for _, p in points], dtype=np.float64), dtype=self.dtype, device=self.device)

    # ------------------------------------------------------------------ core
    def hinge_rotations(self, hinge_rad: torch.Tensor) -> torch.Tensor:
        """(T, H) hinge angles -> (T, H + 1, 3, 3) rotations; the last is the identity (padding)."""
        s = torch.sin(hinge_rad)[..., None, None]
        c = (1 - torch.cos(hinge_rad))[..., None, None]
        eye = torch.eye(3, dtype=self.dtype, device=self.device)
        rot = eye + s * self._k + c * self._k2
        pad = eye.expand(hinge_rad.shape[0], 1, 3, 3)
        return torch.cat([rot, pad], dim=1)

    @property
    def body_pos(self) -> torch.Tensor:
        """(nbody, 3) the model's body offsets in their parents' frames, m."""
        return self._p0

    @property
    def point_local(self) -> torch.Tensor:
        """(P, 3) the chosen points in their bodies' frames, m."""
        return self._pt_local

    def body_frames(self, root_pos_m: torch.Tensor, root_rot: torch.Tensor, hinge_rad: torch.Tensor,
                    body_pos: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """World frames of every body.

        Args:
            root_pos_m: (T, 3) root body position, world, m.
            root_rot: (T, 3, 3) root body orientation (body -> world).
            hinge_rad: (T, H) hinge angles, rad, in joint order.
            body_pos: (nbody, 3) body offsets replacing the model's (calibration solves for them).
        Returns:
            xpos (T, nbody, 3) m and xmat (T, nbody, 3, 3), body -> world; body 0 is the world.
        """
        xpos, xmat, _ = self._frames(root_pos_m, root_rot, hinge_rad, body_pos)
        return xpos, xmat

    def frames_and_axes(self, root_pos_m: torch.Tensor, root_rot: torch.Tensor, hinge_rad: torch.Tensor,
                        body_pos: torch.Tensor | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Body frames plus each hinge's world axis and anchor (for analytic Jacobians).

        Returns:
            xpos (T, nbody, 3), xmat (T, nbody, 3, 3), axis (T, H, 3) unit world axes,
            anchor (T, H, 3) world anchors (the joint's body origin), m.
        """
        xpos, xmat, partials = self._frames(root_pos_m, root_rot, hinge_rad, body_pos)
        # Hinge s of body b turns about R_parent @ (R0 @ R_1 ... R_s) @ axis_s (R_s leaves axis_s fixed).
        rot = torch.stack([partials[s][:, self._hinge_body] for s in range(len(partials))], dim=0)
        rot = rot[self._hinge_slot, :, torch.arange(self.n_hinges, device=self.device)]  # (H, T, 3, 3)
        rot = xmat[:, self._hinge_parent] @ rot.transpose(0, 1)
        axis = (rot @ self._axes[None, :, :, None])[..., 0]
        return xpos, xmat, axis, xpos[:, self._hinge_body]

    def _frames(self, root_pos_m, root_rot, hinge_rad, body_pos):
        n = hinge_rad.shape[0]
        rh = self.hinge_rotations(hinge_rad)
        local = self._r0.expand(n, -1, -1, -1)
        partials = []
        for s in range(self._slots.shape[1]):
            local = local @ rh[:, self._slots[:, s]]
            partials.append(local)
        eye = torch.eye(3, dtype=self.dtype, device=self.device).expand(n, 1, 3, 3)
        xmat = torch.cat([eye, root_rot[:, None], local[:, 2:]], dim=1)
        xpos = torch.cat([torch.zeros(n, 1, 3, dtype=self.dtype, device=self.device), root_pos_m[:, None],
                          (self._p0 if body_pos is None else body_pos)[2:].expand(n, -1, -1)], dim=1)
        for bodies, parents in self._levels:
            rp = xmat[:, parents]
            new_r = rp @ xmat[:, bodies]
            new_p = xpos[:, parents] + (rp @ xpos[:, bodies, :, None])[..., 0]
            xmat = xmat.index_copy(1, bodies, new_r)
            xpos = xpos.index_copy(1, bodies, new_p)
        return xpos, xmat, partials

    def positions(self, root_pos_m: torch.Tensor, root_rot: torch.Tensor, hinge_rad: torch.Tensor,
                  body_pos: torch.Tensor | None = None, point_local: torch.Tensor | None = None) -> torch.Tensor:
        """(T, P, 3) world positions (m) of the chosen points (see `set_points`).

        `body_pos` (nbody, 3) and `point_local` (P, 3) replace the model's offsets when given.
        """
        xpos, xmat = self.body_frames(root_pos_m, root_rot, hinge_rad, body_pos)
        local = self._pt_local if point_local is None else point_local
        r = xmat[:, self._pt_body]
        return xpos[:, self._pt_body] + (r @ local[None, :, :, None])[..., 0]

    def positions_from_qpos(self, qpos: torch.Tensor) -> torch.Tensor:
        """(T, nq) MuJoCo qpos -> (T, P, 3) world point positions (m)."""
        hinge = qpos[:, torch.as_tensor(self.hinge_qpos, device=self.device)]
        return self.positions(qpos[:, 0:3], quat_to_matrix(qpos[:, 3:7]), hinge)
