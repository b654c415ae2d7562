"""The balance controller's tasks: each gives weighted least-squares rows over the QP unknowns.

The unknowns are x = [qdd (nv), rho (4 per contact point)]: generalized accelerations and the
coefficients of each contact point's friction-pyramid edges. A task returns rows
A x ~= b, split into the qdd columns (`jac`, or None) and the rho columns (`force`, or
None); the QP adds weight * |A x - b|^2 to its cost. Desired accelerations follow one rule,
reference acceleration + kp * error + kd * velocity error, in the world frame. As in mink's
frame/COM/posture tasks, a new objective is a new class, not a new branch in the solver.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from emosim.constants import HUMANOID_ROOT_BODY
from emosim.sim.balance.config import BalanceConfig
from emosim.sim.balance.reference import FOOT_BODIES, ControlReference

__all__ = ["StepContext", "TaskRows", "PostureTask", "OrientationTask", "ComTask", "AngularMomentumTask", "SwingFootTask",
           "StanceFootTask", "LandingTask", "ContactTask", "GRAVITY", "clip_to_support"]

GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclasses.dataclass
class StepContext:
    """What every task reads at one control step.

    Attributes:
        model, data: the simulated humanoid (after mj_step1: kinematics, Jacobian terms, contacts).
        ref: the prepared reference; frame: its nearest frame; s: its quantities at this time
            (ControlReference.sample).
        feet_down: (2,) whether each foot (right, left) has a contact point this step.
        foot_points: (2,) how many contact points each foot has.
        points: (nc, 3) contact points, world; point_body: (nc,) their bodies.
        landing_points: (nl, 3) corners the schedule and reference put down that do not touch
            yet, on boxes that do touch; landing_body: (nl,) their bodies.
        jc: (3 nc, nv) contact point Jacobians; jc_dot_qd: (3 nc,) their bias accelerations.
        basis: (3 nc, 4 nc) maps pyramid coefficients to point forces (world).
        com, com_vel: whole-body centre of mass and its velocity, world.
        angmom: (3,) the body's angular momentum about its centre of mass, world, kg m^2/s (zeros
            unless the angular-momentum task is on: computing it costs a pass over the bodies).
        drift: (2,) the lasting horizontal centre-of-mass error, world, m (BalanceConfig.drift_tau_s;
            zeros unless an integral option is on).
        place_bias: (2,) a world offset of the swing foot's landing target set from outside the
            controller (BalanceController.place_bias: the search of emosim.sim.search), m.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    ref: ControlReference
    frame: int
    s: dict
    feet_down: np.ndarray
    foot_points: np.ndarray
    points: np.ndarray
    point_body: np.ndarray
    landing_points: np.ndarray
    landing_body: np.ndarray
    jc: np.ndarray
    jc_dot_qd: np.ndarray
    basis: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    angmom: np.ndarray
    drift: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    place_bias: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))



@dataclasses.dataclass(frozen=True)
class TaskRows:
    """Rows `jac @ qdd + force @ rho ~= target` with a weight; `jac` or `force` may be None."""

    name: str
    weight: float
    target: np.ndarray
    jac: np.ndarray | None = None
    force: np.ndarray | None = None


def _rotation_error(q_ref: np.ndarray, q: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking orientation q to q_ref."""
    err = np.zeros(3)
    mujoco.mju_subQuat(err, q_ref, q)  # in q's frame
    return rot @ err


class _BodyJacobians:
    """Reusable Jacobian buffers: position and rotation Jacobians of a body origin and their rates."""

    def __init__(self, nv: int):
        self.jacp, self.jacr = np.zeros((3, nv)), np.zeros((3, nv))
        self.dotp, self.dotr = np.zeros((3, nv)), np.zeros((3, nv))

    def body(self, model, data, body_id: int, position: bool = True) -> None:
        mujoco.mj_jacBody(model, data, self.jacp if position else None, self.jacr, body_id)
        mujoco.mj_jacDot(model, data, self.dotp if position else None, self.dotr, data.xpos[body_id], body_id)


class PostureTask:
    """Every hinge toward its reference angle: qdd_des = qdd_ref + kp (q_ref - q) + kd (qd_ref - qd)."""

    name = "posture"

    def __init__(self, kp: float, kd: float, weight: float):
        self.kp, self.kd, self.weight = kp, kd, weight
        self._err = None

    def desired(self, ctx: StepContext) -> np.ndarray:
        """(nv - 6,) desired hinge accelerations."""
        m, d, s = ctx.model, ctx.data, ctx.s
        if self._err is None:
            self._err = np.zeros(m.nv)
        mujoco.mj_differentiatePos(m, self._err, 1.0, d.qpos, s["qpos"])
        return (s["qacc"][6:] + self.kp * self._err[6:]
                + self.kd * (s["qvel"][6:] - d.qvel[6:]))


class OrientationTask:
    """A body's orientation in the world frame (pelvis, thorax): angular acceleration rows."""

    def __init__(self, body: str, kp: float, kd: float, weight: float, nv: int):
        self.body, self.kp, self.kd, self.weight = body, kp, kd, weight
        self.name = f"{body}_orientation"
        self._jac = _BodyJacobians(nv)

    def rows(self, ctx: StepContext) -> TaskRows:
        m, d, ref, s = ctx.model, ctx.data, ctx.ref, ctx.s
        b = ref.body_ids[self.body]
        self._jac.body(m, d, b, position=False)
        err = _rotation_error(s[self.body + ".quat"], d.xquat[b], d.xmat[b].reshape(3, 3))
        acc = (s[self.body + ".ang_acc"] + self.kp * err
               + self.kd * (s[self.body + ".ang"] - self._jac.jacr @ d.qvel))
        return TaskRows(self.name, self.weight, acc - self._jac.dotr @ d.qvel, jac=self._jac.jacr.copy())


class ComTask:
    """Whole-body centre-of-mass acceleration, through the contact forces: sum f / m = a_des - g.

    Newton's law makes this exact and cheap (no centre-of-mass Jacobian rate): the floating
    base rows of the equations of motion tie the forces to the accelerations.
    """

    name = "com"

    def __init__(self, kp: float, kd: float, weight: float, mass: float, max_feedback: float = np.inf,
                 dcm_gain: float = 0.0, dcm_margin_m: float = 0.01, clip_cop: bool = False):
        self.kp, self.kd, self.weight, self.mass, self.max_feedback = kp, kd, weight, mass, max_feedback
        self.dcm_gain, self.dcm_margin_m, self.clip_cop = dcm_gain, dcm_margin_m, clip_cop

    def desired(self, ctx: StepContext) -> np.ndarray:
        s = ctx.s
        feedback = self.kp * (s["com"] - ctx.com) + self.kd * (s["com_vel"] - ctx.com_vel)
        # A large error asks for more than the feet can give; the QP would buy it by throwing the trunk.
        horizontal = np.linalg.norm(feedback[:2])
        if horizontal > self.max_feedback:
            feedback[:2] *= self.max_feedback / horizontal
        acc = s["com_acc"] + feedback
        if self.dcm_gain > 0 and ctx.points.shape[0] > 0:
            acc[:2] = self.dcm_horizontal(ctx)
        elif self.clip_cop and ctx.points.shape[0] > 0:
            # The PD acceleration, but never one whose pendulum centre of pressure lies outside the feet.
            w2 = max(-GRAVITY[2] + float(acc[2]), 1.0) / max(float(ctx.com[2]), 0.2)
            p = clip_to_support(ctx.com[:2] - acc[:2] / w2, ctx.points[:, :2], self.dcm_margin_m)
            acc[:2] = w2 * (ctx.com[:2] - p)
        return acc

    def dcm_horizontal(self, ctx: StepContext) -> np.ndarray:
        """(2,) horizontal centre-of-mass acceleration from divergent-component-of-motion feedback.

        On the linear inverted pendulum (height z, w = sqrt((g + zdd) / z)) the DCM xi = c + v / w
        obeys xi' = w (xi - p) with p the centre of pressure. Asking p = p_ref + (1 + k / w)
        (xi - xi_ref) makes the DCM error decay at rate k; that centre of pressure is clipped into
        the support (the contact points' hull, `dcm_margin_m` inside), so the acceleration asked
        for, w^2 (c - p), is one the feet can give: what is left of the error is for the steps.
        """
        s = ctx.s
        z = max(float(ctx.com[2]), 0.2)
        g_eff = max(-GRAVITY[2] + float(s["com_acc"][2]), 1.0)
        w = np.sqrt(g_eff / z)
        p_ref = s["com"][:2] - s["com"][2] / g_eff * s["com_acc"][:2]
        err = ctx.com[:2] + ctx.com_vel[:2] / w - (s["com"][:2] + s["com_vel"][:2] / w)
        p = clip_to_support(p_ref + (1.0 + self.dcm_gain / w) * err, ctx.points[:, :2], self.dcm_margin_m)
        return w * w * (ctx.com[:2] - p)

    def rows(self, ctx: StepContext) -> TaskRows | None:
        nc = ctx.points.shape[0]
        if nc == 0:
            return None
        total = ctx.basis.reshape(nc, 3, -1).sum(axis=0) / self.mass  # (3, 4 nc)
        return TaskRows(self.name, self.weight, self.desired(ctx) - GRAVITY, force=total)


def clip_to_support(p: np.ndarray, points: np.ndarray, margin_m: float) -> np.ndarray:
    """(2,) the point p, or where it is outside the convex hull of `points` (N, 2), the nearest
    point of the hull moved `margin_m` toward the hull's centroid (at most to the centroid)."""
    from emosim.contact import convex_hull, inside_hull, nearest_on_hull

    hull = convex_hull(points)  # once: the inside test and the nearest point share it
    if inside_hull(p, hull):
        return np.array(p, dtype=float)
    best = nearest_on_hull(p, hull)
    if len(hull) == 1:
        return best
    inward = hull.mean(axis=0) - best
    dist = float(np.linalg.norm(inward))
    return best + inward * (min(margin_m, dist) / dist) if dist > 1e-12 else best


class AngularMomentumTask:
    """Centroidal angular momentum toward the reference's, through the contact forces.

    Gravity has no moment about the centre of mass, so the rate of the body's angular
    momentum L about it is the contact forces' moment: dL/dt = sum (p - c) x f, linear in the
    pyramid coefficients. Asking dL/dt = k (L_ref - L) keeps the QP from buying a centre-of-
    mass acceleration by flinging the trunk (a moment it would pay for later), and damps the
    body's spin after a disturbance. Rows per unit mass (m^2/s^2), like the centre-of-mass task.
    """

    name = "angular_momentum"

    def __init__(self, gain: float, weight: float, mass: float):
        self.gain, self.weight, self.mass = gain, weight, mass

    def rows(self, ctx: StepContext) -> TaskRows | None:
        nc = ctx.points.shape[0]
        if nc == 0 or self.weight <= 0:
            return None
        r = ctx.points - ctx.com  # (nc, 3)
        skew = np.zeros((nc, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
        per_point = ctx.basis.reshape(nc, 3, -1)  # rows of each point's force
        moment = np.einsum("kij,kjn->in", skew, per_point) / self.mass  # (3, 4 nc)
        target = self.gain * (ctx.s["angmom"] - ctx.angmom) / self.mass
        return TaskRows(self.name, self.weight, target, force=moment)


class SwingFootTask:
    """A foot in the air: its pose toward the reference foot pose, plus foot placement and clearance.

    Foot placement (the QP alone cannot move where a foot lands): the target moves with the
    centre-of-mass error, `place_lat_pos` / `place_lat_vel` across the heading and `place_fwd_pos` /
    `place_fwd_vel` along it (SIMBICON's c_d d + c_v v, with d and v relative to the reference), plus
    `place_int_lat` / `place_int_fwd` times the lasting error (StepContext.drift), each part capped at
    `drift_max_m`. Clearance adds `clearance_m` * sin(pi phase) to the target height over the swing.
    Every setting is read from the BalanceConfig it is given.
    """

    def __init__(self, side: int, config: BalanceConfig, nv: int):
        c = self.config = config
        self.side, self.body = side, FOOT_BODIES[side]
        self.kp, self.kd, self.weight = c.swing_kp, c.swing_kd, c.w_swing
        self._step_alpha = min(1.0, (1.0 / c.control_hz) / max(c.step_tau_s, 1e-9))
        self.step = np.zeros(2)  # the capture-point step adjustment applied now (low-passed), m
        self.name = f"{self.body}_swing"
        self._jac = _BodyJacobians(nv)

    def placement(self, ctx: StepContext) -> np.ndarray:
        """(2,) horizontal offset of the swing target from the reference foot position, m."""
        c = self.config
        lat_pos, lat_vel, fwd_pos, fwd_vel = c.place_lat_pos, c.place_lat_vel, c.place_fwd_pos, c.place_fwd_vel
        s = ctx.s
        heading = ctx.data.xmat[ctx.ref.body_ids[HUMANOID_ROOT_BODY]].reshape(3, 3)[:2, 0]
        norm = np.linalg.norm(heading)
        fwd = heading / norm if norm > 1e-9 else np.array([1.0, 0.0])
        lat = np.array([-fwd[1], fwd[0]])
        e = ctx.com[:2] - s["com"][:2]
        v = ctx.com_vel[:2] - s["com_vel"][:2]
        offset = fwd * (fwd_pos * (fwd @ e) + fwd_vel * (fwd @ v)) + lat * (lat_pos * (lat @ e) + lat_vel * (lat @ v))
        int_lat, int_fwd = c.place_int_lat, c.place_int_fwd
        if int_lat > 0 or int_fwd > 0:
            # Integral placement: a drift that lasts is stepped against (each part capped).
            cap = c.drift_max_m
            offset = offset + (fwd * np.clip(int_fwd * (fwd @ ctx.drift), -cap, cap)
                               + lat * np.clip(int_lat * (lat @ ctx.drift), -cap, cap))
        return offset

    def capture_step(self, ctx: StepContext) -> np.ndarray:
        """(2,) capture-point step adjustment of the landing target, m (step_max_m > 0).

        The divergent component of motion xi = c + v / w (w = sqrt(g / z)) of the body and of the
        reference now, the reference's at this swing's touch-down (ControlReference.landing_frame),
        and the body's predicted there: xi_td = xi_ref_td + (xi - xi_ref) exp(w T), T the swing time
        left, at most step_horizon_s (the error grows so on the inverted pendulum while the centre
        of pressure follows the reference's). The landing foot's reference sole at touch-down is the support the reference
        plans; the part of xi_td outside it that the reference's own xi_ref_td does not have,
        out(xi_td) - out(xi_ref_td) with out(x) = x - (x clipped into the sole, step_margin_m inside),
        is the step: the moved foot's sole then holds the predicted capture point as the reference's
        held its own (with step_sole False, the step is the predicted error xi_td - xi_ref_td itself). Its first step_deadband_m is dropped, the rest capped at step_max_m, and its
        part toward the other foot (across the pelvis) at step_inward_max_m; re-planned every control step through the swing and
        low-passed (step_tau_s); the swing target carries the share s(phase) = 3 p^2 - 2 p^3 of it
        (none at lift-off, where T is longest and the prediction least sure, all of it at touch-down),
        so the foot's path bends smoothly toward the new landing point. A late landing (scheduled
        down, not touching) keeps the last one, whole.
        """
        ref, s, k = ctx.ref, ctx.s, ctx.frame
        land = int(ref.landing_frame[k, self.side])
        if land < 0:
            return self.step
        phase = float(ref.swing_phase[k, self.side])
        w = np.sqrt(-GRAVITY[2] / max(float(s["com"][2]), 0.2))
        left_s = min(max(land - k, 0) / ref.fps, self.config.step_horizon_s)
        err = ctx.com[:2] + ctx.com_vel[:2] / w - (s["com"][:2] + s["com_vel"][:2] / w)
        xi_ref_td = ref.com[land, :2] + ref.com_vel[land, :2] / w
        xi_td = xi_ref_td + err * np.exp(w * left_s)
        if self.config.step_sole:
            sole = ref.corner_xy[land, 2 * self.side:2 * self.side + 2].reshape(-1, 2)
            delta = ((xi_td - clip_to_support(xi_td, sole, self.config.step_margin_m))
                     - (xi_ref_td - clip_to_support(xi_ref_td, sole, self.config.step_margin_m)))
        else:
            delta = xi_td - xi_ref_td
        size = float(np.linalg.norm(delta))
        # A dead band: the first step_deadband_m of it is the ordinary step-to-step wobble of a tracked walk.
        kept = min(max(size - self.config.step_deadband_m, 0.0), self.config.step_max_m)
        delta = delta * (kept / size) if size > 1e-12 else np.zeros(2)
        # Toward the other foot (across the pelvis, the foot's own side the other way) at most step_inward_max_m.
        axis = ctx.data.xmat[ref.body_ids[HUMANOID_ROOT_BODY]].reshape(3, 3)[:2, 1]  # the pelvis's left
        norm = float(np.linalg.norm(axis))
        if norm > 1e-9:
            inward = axis / norm * (1.0 if self.side == 0 else -1.0)  # the right foot's inward is to the left
            excess = float(delta @ inward) - self.config.step_inward_max_m
            if excess > 0:
                delta = delta - excess * inward
        self.step = self.step + self._step_alpha * (delta * (3.0 - 2.0 * phase) * phase * phase - self.step)
        return self.step

    def rows(self, ctx: StepContext) -> list[TaskRows]:
        if ctx.feet_down[self.side]:
            self.step = np.zeros(2)  # landed: the next swing plans its own
            return []
        m, d, ref, s = ctx.model, ctx.data, ctx.ref, ctx.s
        b = ref.body_ids[self.body]
        self._jac.body(m, d, b)
        target = s[self.body + ".pos"].copy()
        target[:2] += self.placement(ctx) + ctx.place_bias
        if self.config.step_max_m > 0:
            target[:2] += self.capture_step(ctx)
        phase = ref.swing_phase[ctx.frame, self.side]
        if np.isfinite(phase):
            target[2] += self.config.clearance_m * np.sin(np.pi * phase)
        elif self.config.late_depth_m > 0:
            # Scheduled down but not touching: a PD target on the floor is approached ever more
            # slowly (its last few mm take ~0.2 s at these gains); one below it is reached.
            target[2] -= self.config.late_depth_m
        qd = d.qvel
        lin = (s[self.body + ".lin_acc"] + self.kp * (target - d.xpos[b])
               + self.kd * (s[self.body + ".lin"] - self._jac.jacp @ qd))
        if not np.isfinite(phase) and self.config.landing_speed_mps > 0:
            # Scheduled down but not touching: a height target on the floor is approached ever more
            # slowly, so the foot comes down at least as fast as a velocity servo at landing_speed_mps
            # asks (the lower of the two accelerations) until it touches.
            lin[2] = min(lin[2], self.kd * (-self.config.landing_speed_mps - float(self._jac.jacp[2] @ qd)))
        err = _rotation_error(s[self.body + ".quat"], d.xquat[b], d.xmat[b].reshape(3, 3))
        ang = (s[self.body + ".ang_acc"] + self.kp * err
               + self.kd * (s[self.body + ".ang"] - self._jac.jacr @ qd))
        return [TaskRows(self.name + "_position", self.weight, lin - self._jac.dotp @ qd, jac=self._jac.jacp.copy()),
                TaskRows(self.name + "_orientation", self.weight, ang - self._jac.dotr @ qd, jac=self._jac.jacr.copy())]


class StanceFootTask:
    """A foot on the floor: its tilt follows the reference foot (flat, or rolling at heel / toe off).

    The contact rows hold only the corners that touch; without this a foot standing on two
    corners is free to roll, the cheapest way for the QP to serve the other tasks. Only the
    rotation about the two horizontal world axes is asked for: a yaw of the reference foot on
    the floor (a pivot, or mocap drift) would need the planted corners to slide.
    """

    def __init__(self, side: int, kp: float, kd: float, weight: float, nv: int):
        self.side, self.body = side, FOOT_BODIES[side]
        self.kp, self.kd, self.weight = kp, kd, weight
        self.name = f"{self.body}_stance_orientation"
        self._jac = _BodyJacobians(nv)

    def rows(self, ctx: StepContext) -> TaskRows | None:
        if not ctx.feet_down[self.side] or self.weight <= 0:
            return None
        m, d, ref, s = ctx.model, ctx.data, ctx.ref, ctx.s
        b = ref.body_ids[self.body]
        self._jac.body(m, d, b, position=False)
        # Feedback only: the reference's roll acceleration announces a heel lift that the contact
        # rows do not allow until the schedule releases the heel; asking for it earlier only fights them.
        err = _rotation_error(s[self.body + ".quat"], d.xquat[b], d.xmat[b].reshape(3, 3))
        ang = self.kp * err + self.kd * (s[self.body + ".ang"] - self._jac.jacr @ d.qvel)
        return TaskRows(self.name, self.weight, (ang - self._jac.dotr @ d.qvel)[:2], jac=self._jac.jacr[:2].copy())


class LandingTask:
    """Corners the reference has on the floor but the body does not yet: brought down to it.

    A foot that lands on one edge counts as down (its touching corners carry force), so the
    swing task lets go of it; without this the rest of the sole may hover a centimetre up
    while the other foot lifts, leaving the body on a line of support.
    """

    name = "landing"

    def __init__(self, kp: float, kd: float, weight: float, nv: int, target_m: float = -0.001):
        self.kp, self.kd, self.weight, self.target_m = kp, kd, weight, target_m
        self._jacp, self._dotp = np.zeros((3, nv)), np.zeros((3, nv))

    def rows(self, ctx: StepContext) -> TaskRows | None:
        if self.weight <= 0 or ctx.landing_points.shape[0] == 0:
            return None
        m, d = ctx.model, ctx.data
        n = ctx.landing_points.shape[0]
        jac = np.zeros((n, m.nv))
        target = np.zeros(n)
        for k in range(n):
            p, b = ctx.landing_points[k], ctx.landing_body[k]
            mujoco.mj_jac(m, d, self._jacp, None, p, b)
            mujoco.mj_jacDot(m, d, self._dotp, None, p, b)
            jac[k] = self._jacp[2]
            target[k] = self.kp * (self.target_m - p[2]) - self.kd * (self._jacp[2] @ d.qvel) - self._dotp[2] @ d.qvel
        return TaskRows(self.name, self.weight, target, jac=jac)


class ContactTask:
    """Stance contact points stay still: J_c qdd + Jdot_c qd = -kd J_c qd."""

    name = "contact"

    def __init__(self, kd: float, weight: float):
        self.kd, self.weight = kd, weight

    def rows(self, ctx: StepContext) -> TaskRows | None:
        if ctx.points.shape[0] == 0:
            return None
        vel = ctx.jc @ ctx.data.qvel
        return TaskRows(self.name, self.weight, -self.kd * vel - ctx.jc_dot_qd, jac=ctx.jc)
