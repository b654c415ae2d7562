"""`BalanceController`: one inverse-dynamics QP per control step, torques out.

Unknowns x = [qdd (nv), rho (4 per contact point)]. Constraints: the six floating-base rows
of the equations of motion, M_u qdd + h_u = J_cu^T B rho (the root is unactuated; nothing
pushes the pelvis); the actuators' force ranges on tau = M_a qdd + h_a - J_ca^T B rho; and
rho >= 0, so every contact force stays in its friction pyramid and the centre of pressure in
the sole. The cost is the weighted tasks of emosim.sim.balance.tasks plus small force, torque
and acceleration terms. Solved by DAQP (dual active set), warm-started from the previous
step's multipliers while the contact set is unchanged.

M is MuJoCo's joint-space inertia (armature included) plus timestep * damping: MuJoCo's
Euler and implicit integrators treat joint damping implicitly, so that is the inertia the
next step's acceleration actually sees.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from emosim.constants import HUMANOID_ROOT_BODY
from emosim.contact import convex_hull
from emosim.errors import SimulationError
from emosim.sim.balance.complan import halfplanes
from emosim.sim.balance.config import BalanceConfig
from emosim.sim.balance.model import box_bottom_corners, is_balance_model
from emosim.sim.balance.reference import BOX_FOOT, FOOT_BODIES, ControlReference
from emosim.sim.balance.tasks import (
    AngularMomentumTask,
    ComTask,
    ContactTask,
    LandingTask,
    OrientationTask,
    PostureTask,
    StanceFootTask,
    StepContext,
    SwingFootTask,
    TaskRows,
)

__all__ = ["BalanceController", "pyramid_basis"]

_INF = 1e30


def pyramid_basis(mu: float) -> np.ndarray:
    """(3, 4) unit edge directions of a friction pyramid about +Z with coefficient mu (columns)."""
    edges = np.array([[mu, 0.0, 1.0], [-mu, 0.0, 1.0], [0.0, mu, 1.0], [0.0, -mu, 1.0]])
    return (edges / np.linalg.norm(edges, axis=1, keepdims=True)).T


class BalanceController:
    """Whole-body inverse-dynamics tracking with contact forces.

    Args:
        model: the motor-driven humanoid (emosim.sim.balance.balance_model): ctrl is torque.
        reference: the prepared reference (ControlReference) on the same humanoid.
        config: gains, weights and thresholds.

    Attributes:
        qp_failures: solves that did not return an optimum (the previous torques were kept).
        solves: QP solves so far; solve_seconds: time spent in the solver.
        lead_max_s, lag_max_s, lead_sum_s, rate_max, rate_min: with a warped clock (`warped`), the
            largest lead and lag of the reference clock over simulation time, the summed lead (over
            solves), and its largest and smallest rate.
        edge_steps: with hip_edge_m > 0, the solves at which the trunk was let go (cop_at_edge).
        late_steps: with phase_wait_landing, the solves at which a foot the schedule has down did
            not touch yet (the clock ran at its slowest rate).
        last: the latest plan: "qdd" (nv,), "forces" (nc, 3), "points" (nc, 3), "tau" (nu,).
    """

    def __init__(self, model: mujoco.MjModel, reference: ControlReference, config: BalanceConfig = BalanceConfig()):
        if not is_balance_model(model):
            raise SimulationError("the balance controller drives motor actuators (ctrl = torque): build the model "
                                  "with emosim.sim.balance.balance_model(spec)")
        dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        if model.nv - 6 != model.nu or not np.array_equal(dof, np.arange(6, model.nv)):
            raise SimulationError(f"expected one actuator per hinge after a free root (nv {model.nv}, nu {model.nu})")
        self.model, self.ref, self.config = model, reference, config
        nv = self.nv = model.nv
        self.root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HUMANOID_ROOT_BODY)
        self.mass = float(model.body_subtreemass[self.root])
        self.force_lo, self.force_hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
        self.box_geoms, self.box_corners = box_bottom_corners(model)
        self.box_body = model.geom_bodyid[self.box_geoms]
        self.basis = pyramid_basis(config.mu)
        implicit = model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
        self.damping_dt = model.opt.timestep * model.dof_damping if implicit else np.zeros(nv)
        c = config
        self.posture = PostureTask(c.joint_kp, c.joint_kd, c.w_joint)
        self.com_task = ComTask(c.com_kp, c.com_kd, c.w_com, self.mass, c.com_max_feedback, c.dcm_gain, c.dcm_margin_m,
                                c.com_clip_cop)
        self.tasks = [
            OrientationTask(HUMANOID_ROOT_BODY, c.orient_kp, c.orient_kd, c.w_orient, nv),
            OrientationTask("thorax", c.orient_kp, c.orient_kd, c.w_orient, nv),
            *(SwingFootTask(s, c, nv) for s in range(2)),
            *(StanceFootTask(s, c.swing_kp, c.swing_kd, c.w_stance_orient, nv) for s in range(2)),
            LandingTask(c.swing_kp, c.swing_kd, c.w_landing, nv),
            ContactTask(c.contact_kd, c.w_contact),
            self.com_task,
            AngularMomentumTask(c.angmom_gain, c.w_angmom, self.mass),
        ]
        self.M = np.zeros((nv, nv))
        self._jacp, self._dotp = np.zeros((3, nv)), np.zeros((3, nv))
        self._comp = np.zeros((3, nv))
        self.tau = np.zeros(model.nu)
        self.qp_failures = 0
        self.solves = 0
        self.solve_seconds = 0.0
        self._warm: tuple[int, np.ndarray] | None = None
        self._com_offset = np.zeros(2)
        #: (2,) world offsets an outside planner (emosim.sim.search) adds to the centre-of-mass
        #: target and to the swing foot's landing target; zeros: the controller alone.
        self.com_bias = np.zeros(2)
        self.place_bias = np.zeros(2)
        self.drift = np.zeros(2)  # the lasting centre-of-mass error (BalanceConfig.drift_tau_s)
        self._control_dt = 1.0 / config.control_hz
        self._clock: tuple[float, float] | None = None  # (simulation time, reference time) of the last step
        self._rate = 1.0
        self.lead_max_s = self.lead_sum_s = self.lag_max_s = 0.0
        self.rate_max = self.rate_min = 1.0
        self.late_steps = 0
        self.edge_steps = 0
        self.last: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ context
    def contact_points(self, data: mujoco.MjData, frame: int):
        """Contact points (nc, 3), their bodies (nc,), how many points each foot has (2,), and the
        landing corners (nl, 3) with their bodies (nl,) at this step.

        A corner carries force when the schedule says its box may be down, the reference keeps
        that corner on the floor, and the corner touches (within `touch_m` of the floor): a box
        the reference puts down that has not landed yet is still in the air for the controller.
        """
        rot = data.geom_xmat[self.box_geoms].reshape(-1, 3, 3)
        corners = data.geom_xpos[self.box_geoms][:, None, :] + np.einsum("gij,gcj->gci", rot, self.box_corners)
        stance, corner_down = self.ref.stance[frame], self.ref.corner_down[frame]
        touch = corners[..., 2] < self.config.touch_m
        if self.config.sensed_landing:
            stance, corner_down = stance.copy(), corner_down.copy()  # the schedule itself stays as it is
            # A foot that comes down before the schedule says so lands: its touching corners carry
            # force at once and the rest of its sole is brought down (the landing rows below).
            early = self.sensed_landing(frame, touch, stance)
            stance[early] = True
            corner_down[early] = True
        points, bodies, landing, landing_bodies = [], [], [], []
        feet = np.zeros(2, dtype=int)
        for b in range(4):
            if not stance[b]:
                continue
            low = touch[b] & corner_down[b]
            if low.any():
                feet[BOX_FOOT[b]] += int(low.sum())
                points.append(corners[b, low])
                bodies += [self.box_body[b]] * int(low.sum())
        for b in range(4):  # the rest of a landed foot's scheduled sole comes down too
            if stance[b] and feet[BOX_FOOT[b]]:
                up = corner_down[b] & ~touch[b]
                landing += list(corners[b, up])
                landing_bodies += [self.box_body[b]] * int(up.sum())
        empty = np.zeros((0, 3))
        return (np.concatenate(points) if points else empty, np.array(bodies, dtype=int), feet,
                np.array(landing) if landing else empty, np.array(landing_bodies, dtype=int))

    def sensed_landing(self, frame: int, touch: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """(4,) boxes that touch the floor (a corner within `touch_m`) in the late part of their
        foot's swing (phase >= sensed_phase) while the schedule still has the foot in the air."""
        phase = self.ref.swing_phase[frame]
        out = np.zeros(4, dtype=bool)
        for b in range(4):
            side = BOX_FOOT[b]
            if stance[2 * side] or stance[2 * side + 1] or not touch[b].any():
                continue
            if np.isfinite(phase[side]) and phase[side] >= self.config.sensed_phase:
                out[b] = True
        return out

    @property
    def warped(self) -> bool:
        """Whether the reference clock may differ from simulation time (phase_gain > 0 or phase_wait_landing)."""
        return self.config.phase_gain > 0 or self.config.phase_wait_landing

    def reference_time(self, t: float) -> float:
        """The reference time the controller tracks at simulation time t: t itself, or with a warped
        clock (`phase_gain` > 0 or `phase_wait_landing`) one that runs at the rate set by the last
        step (_update_rate), kept within `phase_max_lead_s` of t (ahead, or with `phase_slow_rate`
        > 0 behind)."""
        c = self.config
        if not self.warped:
            return t
        if self._clock is None or t < self._clock[0]:
            self._clock = (t, t)
        t_prev, tau = self._clock
        tau = min(tau + self._rate * (t - t_prev), t + c.phase_max_lead_s)
        tau = max(tau, t - c.phase_max_lead_s if self.slows else t)
        self._clock = (t, tau)
        self.lead_max_s = max(self.lead_max_s, tau - t)
        self.lag_max_s = max(self.lag_max_s, t - tau)
        self.lead_sum_s += tau - t
        self.rate_max = max(self.rate_max, self._rate)
        self.rate_min = min(self.rate_min, self._rate)
        return tau

    @property
    def slows(self) -> bool:
        """Whether the warped clock may fall behind simulation time."""
        return self.config.phase_slow_rate > 0

    def clock_at(self, t: float) -> float:
        """The reference time reached at simulation time t (>= the last control step's), for recording."""
        if not self.warped or self._clock is None:
            return t
        t_prev, tau = self._clock
        return tau + self._rate * (t - t_prev)

    def _update_rate(self, ctx: StepContext) -> None:
        """The reference clock's rate for the next step: from how far (in time) the body's centre of
        mass leads the reference's along its path (phase_gain; a lag slows it only down to
        1 - phase_slow_rate), and, with phase_wait_landing, that slowest rate while a foot the
        schedule has down does not touch the floor yet."""
        c = self.config
        low = 1.0 - c.phase_slow_rate
        rate = 1.0
        v = ctx.s["com_vel"][:2]
        speed = float(np.linalg.norm(v))
        if c.phase_gain > 0 and speed >= c.phase_min_speed_mps:
            lead_s = float((ctx.com[:2] - ctx.s["com"][:2]) @ v) / speed**2
            rate = 1.0 + c.phase_gain * lead_s
        if self._clock is not None and c.phase_return_rate > 0:
            # Back toward simulation time: the warp follows a disturbance, not a small lasting bias.
            rate -= c.phase_return_rate * (self._clock[1] - self._clock[0])
        if c.phase_wait_landing:
            stance = self.ref.stance[ctx.frame]
            late = [(stance[2 * f] or stance[2 * f + 1]) and not ctx.feet_down[f] for f in range(2)]
            self.late_steps += int(any(late))
            if any(late):
                rate = low
        self._rate = float(min(max(rate, low), 1.0 + c.phase_max_rate))

    def context(self, data: mujoco.MjData, t: float) -> StepContext:
        """Everything the tasks read at reference time t (data after mj_step1 or mj_forward)."""
        m, ref = self.model, self.ref
        frame = ref.frame(t)
        points, bodies, feet, landing, landing_bodies = self.contact_points(data, frame)
        nc = points.shape[0]
        jc = np.zeros((3 * nc, self.nv))
        jc_dot_qd = np.zeros(3 * nc)
        for k in range(nc):
            mujoco.mj_jac(m, data, self._jacp, None, points[k], bodies[k])
            mujoco.mj_jacDot(m, data, self._dotp, None, points[k], bodies[k])
            jc[3 * k:3 * k + 3] = self._jacp
            jc_dot_qd[3 * k:3 * k + 3] = self._dotp @ data.qvel
        basis = np.zeros((3 * nc, 4 * nc))
        for k in range(nc):
            basis[3 * k:3 * k + 3, 4 * k:4 * k + 4] = self.basis
        mujoco.mj_jacSubtreeCom(m, data, self._comp, self.root)
        angmom = np.zeros(3)
        if self.config.w_angmom > 0:  # only the angular-momentum task reads it
            mujoco.mj_subtreeVel(m, data)
            angmom = data.subtree_angmom[self.root].copy()
        sample = ref.sample(t)
        if t >= ref.duration_s and self.warped:
            # A clock run ahead of the reference's end holds its last pose, at rest.
            for k in sample:
                if not (k in ("qpos", "com") or k.endswith(".pos") or k.endswith(".quat")):
                    sample[k] = np.zeros_like(sample[k])
        if self.config.com_follows_feet > 0 and feet.any():
            # Where the feet really are: a foot placed off its reference footprint moves the
            # support, and the centre-of-mass target moves with it (the next steps, aimed at the
            # reference footprints, bring both back).
            offset = np.mean([data.xpos[ref.body_ids[f]][:2] - sample[f + ".pos"][:2]
                              for f, down in zip(FOOT_BODIES, feet) if down], axis=0)
            a = min(1.0, self._control_dt / max(self.config.com_follow_tau_s, 1e-9))
            self._com_offset += a * (self.config.com_follows_feet * offset - self._com_offset)
        sample["com"] = sample["com"].copy()
        sample["com"][:2] += self._com_offset + self.com_bias
        com = data.subtree_com[self.root].copy()
        c = self.config
        if c.place_int_lat > 0 or c.place_int_fwd > 0 or c.com_int > 0:
            # A leaky integrator of the error from the target the placement and the COM task read.
            a = min(1.0, self._control_dt / max(c.drift_tau_s, 1e-9))
            self.drift += a * (com[:2] - sample["com"][:2] - self.drift)
            if c.com_int > 0:
                shift = c.com_int * self.drift
                size = float(np.linalg.norm(shift))
                if size > c.drift_max_m:
                    shift *= c.drift_max_m / size
                sample["com"][:2] -= shift
        return StepContext(m, data, ref, frame, sample, feet > 0, feet, points, bodies, landing, landing_bodies,
                           jc, jc_dot_qd, basis, com, self._comp @ data.qvel, angmom, self.drift.copy(),
                           self.place_bias.copy())

    # ------------------------------------------------------------------ QP
    def compute(self, data: mujoco.MjData, t: float) -> np.ndarray:
        """Torques (nu,) for the state in `data` at simulation time t (call after mj_step1)."""
        ctx = self.context(data, self.reference_time(t))
        if self.warped:
            self._update_rate(ctx)
        m, nv, c = self.model, self.nv, self.config
        nc = ctx.points.shape[0]
        nr = 4 * nc
        nx = nv + nr
        mujoco.mj_fullM(m, data, self.M)
        M = self.M
        M[np.arange(nv), np.arange(nv)] += self.damping_dt
        h = data.qfrc_bias - data.qfrc_passive
        H = np.zeros((nx, nx))
        f = np.zeros(nx)
        # Posture: identity rows on the hinges.
        qdd_des = self.posture.desired(ctx)
        if c.hip_edge_m > 0:
            scale = c.hip_weight_scale if self.cop_at_edge() else 1.0
            self.edge_steps += scale != 1.0
            for task in self.tasks[:2]:  # pelvis and thorax orientation
                task.weight = c.w_orient * scale
        H[np.arange(6, nv), np.arange(6, nv)] += self.posture.weight
        f[6:nv] -= self.posture.weight * qdd_des
        self._add_rows(H, f, ctx, nv)
        H[np.arange(nv), np.arange(nv)] += c.w_qdd
        H[np.arange(nv, nx), np.arange(nv, nx)] += c.w_force
        jtb = ctx.jc.T @ ctx.basis  # (nv, nr): generalized force of each pyramid coefficient
        torque_rows = np.hstack([M[6:], -jtb[6:]])
        t0 = h[6:]
        H += c.w_torque * torque_rows.T @ torque_rows
        f += c.w_torque * torque_rows.T @ t0
        A = np.vstack([np.hstack([M[:6], -jtb[:6]]), torque_rows])
        upper = np.concatenate([np.full(nx, _INF), -h[:6], self.force_hi - t0])
        lower = np.concatenate([np.full(nv, -_INF), np.zeros(nr), -h[:6], self.force_lo - t0])
        sense = np.zeros(nx + 6 + m.nu, dtype=np.int32)
        sense[nx:nx + 6] = 5  # equality
        x, ok = self._solve(H, f, A, upper, lower, sense, nc)
        if not ok:
            self.qp_failures += 1
            return self.tau
        self.tau = np.clip(torque_rows @ x + t0, self.force_lo, self.force_hi)
        self.last = {"qdd": x[:nv], "forces": (ctx.basis @ x[nv:]).reshape(nc, 3), "points": ctx.points,
                     "tau": self.tau, "feet_down": ctx.feet_down}
        return self.tau

    def cop_at_edge(self) -> bool:
        """Whether the last solve's centre of pressure lay within hip_edge_m of its support's edge (the
        hull of its contact points; a support of fewer than three points counts as an edge)."""
        points, forces = self.last.get("points"), self.last.get("forces")
        if points is None or points.shape[0] == 0 or forces[:, 2].sum() <= 0:
            return False
        hull = convex_hull(points[:, :2])
        if len(hull) < 3:
            return True
        cop = (points[:, :2] * forces[:, 2:3]).sum(axis=0) / forces[:, 2].sum()
        A, b = halfplanes(hull, 0.0)
        return bool(np.min(b - A @ cop) < self.config.hip_edge_m)

    def task_rows(self, ctx: StepContext) -> list[TaskRows]:
        """Every task's rows at this step (weight 0 and inactive tasks left out)."""
        out: list[TaskRows] = []
        for task in self.tasks:
            rows = task.rows(ctx)
            for r in (rows if isinstance(rows, list) else [rows] if rows is not None else []):
                if r.weight > 0:
                    out.append(r)
        return out

    def _add_rows(self, H: np.ndarray, f: np.ndarray, ctx: StepContext, nv: int) -> None:
        """H += sum w A^T A, f -= sum w A^T b, one stacked product per column block."""
        rows = self.task_rows(ctx)
        for attr, block in (("jac", slice(0, nv)), ("force", slice(nv, H.shape[0]))):
            sel = [r for r in rows if getattr(r, attr) is not None]
            if not sel:
                continue
            A = np.concatenate([getattr(r, attr) for r in sel])
            wts = np.concatenate([np.full(r.target.shape[0], r.weight) for r in sel])
            b = np.concatenate([r.target for r in sel])
            WA = wts[:, None] * A
            H[block, block] += A.T @ WA
            f[block] -= WA.T @ b

    def _solve(self, H, f, A, upper, lower, sense, nc) -> tuple[np.ndarray, bool]:
        import daqp

        start = time.perf_counter()
        warm = self._warm[1] if self._warm is not None and self._warm[0] == nc else None
        x, _, flag, info = daqp.solve(H, f, A, upper, lower, sense, dual_start=warm)
        self.solve_seconds += time.perf_counter() - start
        self.solves += 1
        ok = flag == 1 and np.all(np.isfinite(x))
        self._warm = (nc, np.array(info["lam"])) if ok else None
        return x, ok

    @property
    def feet(self) -> tuple[str, str]:
        """The foot bodies, right then left."""
        return FOOT_BODIES
