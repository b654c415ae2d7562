"""How much outside help a reference needs: the contact QP per frame with a 6-D slack on the root.

For each frame of the (filtered) reference, with its accelerations given, find contact
forces inside the friction pyramids of the scheduled foot-box corners near the floor and
joint torques inside the actuators' ranges that make the equations of motion hold; what the
floating-base rows still lack is the slack wrench s:

    minimise |W s|^2   s.t.  M_u qdd + h_u = J_cu^T B rho + s,
                             lo <= M_a qdd + h_a - J_ca^T B rho <= hi,  rho >= 0,

with W = diag(1/BW x3, 1/(BW L) x3) (L the standing centre-of-mass height), so |W s| is in
body weights: 0 for a physically possible frame, 1 for a body held up from nowhere. This is
the physical plausibility of a motion before any simulation. Unlike the contact-free inverse
dynamics residual (emosim.evaluate.metrics.inverse_dynamics_root_residual) it also counts
the moments the feet cannot supply (a centre of pressure outside the soles) and the torque
limits.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from emosim.constants import HUMANOID_ROOT_BODY
from emosim.sim.balance.config import BalanceConfig
from emosim.sim.balance.controller import pyramid_basis
from emosim.sim.balance.model import box_bottom_corners
from emosim.sim.balance.reference import ControlReference

__all__ = ["Feasibility", "reference_feasibility"]

_INF = 1e30


@dataclasses.dataclass(frozen=True)
class Feasibility:
    """Per-frame result of the slack QP (frames of the prepared reference, `fps`).

    Attributes:
        fps: frame rate of the arrays.
        residual_bw: (T,) |W s|, body weights.
        force_bw: (T,) slack force / body weight.
        torque_bw_m: (T,) slack torque / (body weight x 1 m).
        contact_points: (T,) number of corners offered to the QP.
        tolerance_bw: a frame with residual below this counts as feasible.
        slack: (T, 6) the slack itself: world force (N), then torque (N m) in the pelvis frame.
    """

    fps: float
    residual_bw: np.ndarray
    force_bw: np.ndarray
    torque_bw_m: np.ndarray
    contact_points: np.ndarray
    tolerance_bw: float
    slack: np.ndarray

    def summary(self) -> dict[str, float]:
        """JSON-ready figures: required_residual_bw_mean / _max, the force and torque parts, feasible_frac."""
        return {
            "required_residual_bw_mean": float(self.residual_bw.mean()),
            "required_residual_bw_max": float(self.residual_bw.max()),
            "required_residual_force_bw_mean": float(self.force_bw.mean()),
            "required_residual_torque_bw_m_mean": float(self.torque_bw_m.mean()),
            "feasible_frac": float((self.residual_bw < self.tolerance_bw).mean()),
        }


def reference_feasibility(model: mujoco.MjModel, reference: ControlReference, config: BalanceConfig = BalanceConfig(),
                          contact_height_m: float = 0.01, tolerance_bw: float = 0.01) -> Feasibility:
    """The slack QP on every frame of a prepared reference.

    Args:
        model: the motor-driven humanoid (emosim.sim.balance.balance_model): its force ranges
            and passive damping are what the controller has.
        reference: the reference prepared by ControlReference (its filtered accelerations and schedule).
        config: the friction coefficient of the pyramids (mu).
        contact_height_m: corners of a scheduled box within this of the floor may push.
        tolerance_bw: residual under which a frame counts as feasible.
    """
    import daqp

    data = mujoco.MjData(model)
    nv = model.nv
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HUMANOID_ROOT_BODY)
    weight = float(model.body_subtreemass[root] * np.linalg.norm(model.opt.gravity))
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    height = max(float(data.subtree_com[root][2] - model.qpos0[2] + reference.qpos[0, 2]), 0.5)
    scale = np.concatenate([np.full(3, 1.0 / weight), np.full(3, 1.0 / (weight * height))])
    geoms, corners_local = box_bottom_corners(model)
    bodies = model.geom_bodyid[geoms]
    basis = pyramid_basis(config.mu)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    implicit = model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
    damping_dt = model.opt.timestep * model.dof_damping if implicit else np.zeros(nv)
    M = np.zeros((nv, nv))
    jacp = np.zeros((3, nv))
    T = reference.T
    residual, force, torque, counts = np.zeros(T), np.zeros(T), np.zeros(T), np.zeros(T, dtype=int)
    slacks = np.zeros((T, 6))
    for t in range(T):
        data.qpos[:] = reference.qpos[t]
        data.qvel[:] = reference.qvel[t]
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        mujoco.mj_fullM(model, data, M)
        M[np.arange(nv), np.arange(nv)] += damping_dt
        need = M @ reference.qacc[t] + data.qfrc_bias - data.qfrc_passive  # generalized force the motion needs
        rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
        world = data.geom_xpos[geoms][:, None, :] + np.einsum("gij,gcj->gci", rot, corners_local)
        cols = []
        for b in range(4):
            if not reference.stance[t, b]:
                continue
            for c in np.flatnonzero((world[b, :, 2] < contact_height_m) & reference.corner_down[t, b]):
                mujoco.mj_jac(model, data, jacp, None, world[b, c], bodies[b])
                cols.append(jacp.T @ basis)  # (nv, 4): generalized force per pyramid edge
        counts[t] = len(cols)
        if cols:
            G = np.concatenate(cols, axis=1)  # (nv, 4 nc)
            Gu = scale[:, None] * G[:6]
            cu = scale * need[:6]
            nr = G.shape[1]
            H = Gu.T @ Gu + 1e-9 * np.eye(nr)
            f = -Gu.T @ cu
            A = G[6:]  # torque = need_a - A rho within [lo, hi]
            upper = np.concatenate([np.full(nr, _INF), need[6:] - lo])
            lower = np.concatenate([np.zeros(nr), need[6:] - hi])
            rho, _, flag, _ = daqp.solve(H, f, A, upper, lower)
            if flag != 1 or not np.all(np.isfinite(rho)):
                rho = np.zeros(nr)  # no feasible forces within the torque limits: all help needed
            slack = need[:6] - G[:6] @ rho
        else:
            slack = need[:6]
        slacks[t] = slack
        residual[t] = float(np.linalg.norm(scale * slack))
        force[t] = float(np.linalg.norm(slack[:3]) / weight)
        torque[t] = float(np.linalg.norm(slack[3:]) / weight)
    return Feasibility(reference.fps, residual, force, torque, counts, tolerance_bw, slacks)
