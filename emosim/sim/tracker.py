"""Tracking a reference motion in MuJoCo: kinematic playback, PD servos, assisted PD, balance control.

pd: the position actuators of assets/humanoid.xml are the controllers; every physics step
their targets are the reference joint angles, linearly interpolated between reference frames.
assist: the same plus a residual wrench on the pelvis (a soft weld to the reference root pose),
recorded: the help a motion needs measures how implausible it is (Yuan & Kitani 2020).
balance: the inverse-dynamics balance controller (emosim.sim.balance) drives a motor-actuated
variant of the same humanoid; nothing acts on the root but gravity and the floor.

Every physics rollout starts from the reference pose and velocity (reference state
initialisation), is judged by one rule (TrackConfig: fell, lost tracking, diverged or
completed) and never changes the model it is given.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from emosim.constants import HUMANOID_FOOT_GEOMS, HUMANOID_KEYPOINT_SITES, HUMANOID_ROOT_BODY, HUMANOID_TOUCH_SENSORS, NUM_JOINTS
from emosim.errors import ShapeError, SimulationError
from emosim.humanoid import finite_difference_qvel, interpolate_qpos
from emosim.sim.config import TrackConfig
from emosim.sim.rollout import Rollout, tracking_outcome

__all__ = ["ASSIST_BODY", "ASSIST_WELD", "assist_model", "model_and_spec", "track", "track_arrays",
           "reference_keypoints", "same_humanoid", "tracking_outcome"]

_TILT_BODY = "thorax"
ASSIST_BODY = "assist_target"
ASSIST_WELD = "assist_weld"
_BAD_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)


def _ids(model, kind, names):
    out = []
    for name in names:
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise SimulationError(f"the model has no {kind.name[6:].lower()} named {name!r}; is it assets/humanoid.xml?")
        out.append(i)
    return np.array(out, dtype=int)


def assist_model(spec=None, timeconst_s: float = 0.05, dampratio: float = 1.0):
    """The humanoid plus a mocap body welded (softly) to the pelvis: the `assist` helper.

    The weld is a constraint, so the solver applies it implicitly and it stays
    stable at any stiffness; its force on the pelvis is the residual wrench.
    Same nq / nv / nu as the plain model (a mocap body has no degrees of freedom).
    """
    if spec is None:
        from emosim.humanoid import load_spec

        spec = load_spec()
    spec = spec.copy()
    target = spec.worldbody.add_body(name=ASSIST_BODY, mocap=True)
    target.add_site(name=f"{ASSIST_BODY}_site", size=[0.01, 0.01, 0.01], group=5)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name=ASSIST_WELD, name1=HUMANOID_ROOT_BODY, name2=ASSIST_BODY,
                      objtype=mujoco.mjtObj.mjOBJ_BODY, solref=[timeconst_s, dampratio])
    return spec.compile()


def reference_keypoints(model, qpos: np.ndarray) -> np.ndarray:
    """Keypoint site positions (T, 26, 3) of each reference pose (forward kinematics)."""
    return _reference_kinematics(model, qpos)[0]


def _reference_kinematics(model, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keypoint sites (T, 26, 3) and whole-body centre of mass (T, 3) of each reference pose."""
    sites = _ids(model, mujoco.mjtObj.mjOBJ_SITE, HUMANOID_KEYPOINT_SITES)
    root = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [HUMANOID_ROOT_BODY])[0]
    data = mujoco.MjData(model)
    out = np.empty((qpos.shape[0], NUM_JOINTS, 3))
    com = np.empty((qpos.shape[0], 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        out[t] = data.site_xpos[sites]
        com[t] = data.subtree_com[root]
    return out, com


def model_and_spec(reference=None):
    """The compiled humanoid and its MjSpec that a reference was made for.

    A reference with a `spec()` method (retarget.Reference: the humanoid scaled and
    fitted to the performer) supplies it; one with only `bone_scales` gets the
    scaled humanoid; anything else the stock assets/humanoid.xml.
    """
    from emosim.humanoid import load_spec, scaled_spec

    if callable(getattr(reference, "spec", None)):
        spec = reference.spec()
    elif getattr(reference, "bone_scales", None) is not None:
        spec = scaled_spec(np.asarray(reference.bone_scales))
    else:
        spec = load_spec()
    return spec.copy().compile(), spec


def same_humanoid(model, built) -> bool:
    """Whether `built` (compiled from a spec, perhaps with bodies appended) has `model`'s joints and bodies."""
    n = model.nbody
    return ((model.nq, model.nv) == (built.nq, built.nv) and built.nbody >= n
            and np.allclose(built.body_mass[:n], model.body_mass) and np.allclose(built.body_pos[:n], model.body_pos))


def track(reference, config: TrackConfig = TrackConfig(), model=None, spec=None) -> Rollout:
    """Run a Reference (anything with qpos (T, nq), fps and optionally qvel, contacts, bone_scales) in physics.

    Args:
        reference: e.g. a retarget.Reference (its stance flags `contacts` feed the balance controller).
        config: mode, fall and tracking criteria.
        model, spec: the humanoid to simulate and its MjSpec; default: the one the
            reference was retargeted to (assets/humanoid.xml scaled by its bone_scales).
    """
    if model is None:
        model, spec = model_and_spec(reference)
    return track_arrays(model, np.asarray(reference.qpos), float(reference.fps),
                        qvel_ref=getattr(reference, "qvel", None), config=config, spec=spec,
                        contacts=getattr(reference, "contacts", None))


def _body_up_axes(model, qpos: np.ndarray, body: int) -> np.ndarray:
    """(T, 3) world direction of a body's local Z axis at each pose."""
    data = mujoco.MjData(model)
    out = np.empty((qpos.shape[0], 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.xmat[body].reshape(3, 3)[:, 2]
    return out


class _Recorder:
    """Per-frame arrays of a rollout: state, keypoints, actuators, contacts, centre of mass, foot boxes."""

    _SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)

    def __init__(self, model):
        self.sites = _ids(model, mujoco.mjtObj.mjOBJ_SITE, HUMANOID_KEYPOINT_SITES)
        self.touch_adr = model.sensor_adr[_ids(model, mujoco.mjtObj.mjOBJ_SENSOR, HUMANOID_TOUCH_SENSORS)]
        self.feet = _ids(model, mujoco.mjtObj.mjOBJ_GEOM, HUMANOID_FOOT_GEOMS)
        self.local = self._SIGNS[None] * model.geom_size[self.feet][:, None, :]
        self.root = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [HUMANOID_ROOT_BODY])[0]
        self.rows: dict[str, list] = {k: [] for k in ("qpos", "qvel", "kp", "ctrl", "force", "wrench", "push", "touch", "com", "corners")}

    def __call__(self, data, wrench=np.zeros(6), push=np.zeros(3)) -> None:
        r = self.rows
        r["qpos"].append(data.qpos.copy())
        r["qvel"].append(data.qvel.copy())
        r["kp"].append(data.site_xpos[self.sites].copy())
        r["ctrl"].append(data.ctrl.copy())
        r["force"].append(data.actuator_force.copy())
        r["wrench"].append(np.array(wrench, dtype=float))
        r["push"].append(np.array(push, dtype=float))
        r["touch"].append(data.sensordata[self.touch_adr].copy())
        r["com"].append(data.subtree_com[self.root].copy())
        rot = data.geom_xmat[self.feet].reshape(-1, 3, 3)
        r["corners"].append(data.geom_xpos[self.feet][:, None, :] + np.einsum("gij,gcj->gci", rot, self.local))

    def __len__(self) -> int:
        return len(self.rows["qpos"])

    def array(self, key: str) -> np.ndarray:
        return np.array(self.rows[key])


class _Physics:
    """The shared stepping loop of the physics modes: timing, recording, falls, divergence, pushes.

    Subclasses set up the model and override `before_step(s)` (controls at physics step s)
    and `wrench()` (the residual wrench to record).
    """

    def __init__(self, model, qpos_ref, qvel_ref, fps, config: TrackConfig, contacts=None):
        self.model, self.qpos_ref, self.qvel_ref, self.fps, self.config = model, qpos_ref, qvel_ref, fps, config
        self.data = mujoco.MjData(model)
        self.dt = model.opt.timestep
        self.pelvis = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [HUMANOID_ROOT_BODY])[0]
        self.tilt_body = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [_TILT_BODY])[0]
        self.ref_up = _body_up_axes(model, qpos_ref, self.tilt_body)
        self.cos_limit = np.cos(np.radians(config.tilt_limit_deg))
        push = config.push
        self.push_body = None if push is None else _ids(model, mujoco.mjtObj.mjOBJ_BODY, [push.body])[0]
        self.qp_failures = 0
        self.qp_seconds = 0.0

    def initial_state(self) -> None:
        d = self.data
        d.qpos[:] = self.qpos_ref[0]
        d.qvel[:] = self.qvel_ref[0]
        mujoco.mj_forward(self.model, d)

    def before_step(self, s: int) -> None:
        raise NotImplementedError

    def wrench(self) -> np.ndarray:
        return np.zeros(6)

    def step(self, s: int) -> None:
        mujoco.mj_step(self.model, self.data)

    def push_now(self, s: int) -> np.ndarray:
        push = self.config.push
        if push is None:
            return np.zeros(3)
        t = s * self.dt
        force = np.array(push.force_n) if push.start_s <= t < push.start_s + push.duration_s else np.zeros(3)
        self.data.xfrc_applied[self.push_body, :3] = force
        return force

    def clock(self, steps: int) -> float | None:
        """The reference time reached after `steps` physics steps, or None when it is simulation time."""
        return None

    def run(self, record: _Recorder) -> tuple[int, bool, float | None, str]:
        """Steps to the end (or a stop); returns steps done, fell, time to fall, stop reason.

        Frame k is recorded when simulation time reaches k / fps, or, for a controller with a warped
        reference clock (`clock`), when that clock does: the rollout then covers the whole reference
        in however much simulation time the clock took (its bounded lead or lag), and
        `self.sim_times` holds the simulation time of every recorded frame.
        """
        T, fps, dt, cfg = self.qpos_ref.shape[0], self.fps, self.dt, self.config
        n_steps = int(round((T - 1) / fps / dt))
        warped = self.clock(0) is not None
        if warped:  # the clock's lag is bounded: this many more steps always reach the end
            n_steps += int(np.ceil(self.max_clock_lag_s() / dt)) + 2
        record_at = np.round(np.arange(1, T) / fps / dt).astype(int)
        d = self.data
        record(d, self.wrench())
        self.sim_times = [0.0]
        fell, time_to_fall, reason = False, None, "completed"
        k, steps, push = 1, 0, np.zeros(3)
        for s in range(n_steps):
            if k >= T:
                break
            push = self.push_now(s)
            self.before_step(s)
            self.step(s)
            steps += 1
            # The step whose clock is nearest frame k (as record_at rounds simulation time).
            due = self.clock(steps) >= k / fps - 0.5 * dt if warped else steps >= record_at[k - 1]
            if due:
                bad = self.bad_state()
                if bad is not None:
                    reason = f"diverged at {k / fps:.3f} s: {bad}"
                    break
                record(d, self.wrench(), push)
                self.sim_times.append(steps * dt)
                if not fell and self.fallen(k):
                    fell, time_to_fall = True, k / fps
                    if cfg.stop_on_fall:
                        break
                k += 1
        if fell and not reason.startswith("diverged"):
            reason = "fell"
        elif warped and k < T and reason == "completed":  # cannot happen with a bounded clock; never called completed
            reason = f"did not reach the end of the reference ({k} of {T} frames)"
        return steps, fell, time_to_fall, reason

    def max_clock_lag_s(self) -> float:
        return 0.0

    def bad_state(self) -> str | None:
        """What is wrong with the state if the simulation diverged (MuJoCo's bad-state warnings, or non-finite qpos), else None."""
        d = self.data
        names = [w.name[7:] for w in _BAD_WARNINGS if d.warning[w].number > 0]
        if names:
            return ", ".join(names)
        return None if np.isfinite(d.qpos).all() else "non-finite state"

    def fallen(self, k: int) -> bool:
        """Whether the body, recorded as frame k, has fallen: pelvis below `fall_height_ratio` of the reference's,
        or the thorax tilted past `tilt_limit_deg` from the reference thorax's (a bowed, sad posture is not a fall)."""
        d, cfg = self.data, self.config
        low = d.xpos[self.pelvis, 2] < cfg.fall_height_ratio * self.qpos_ref[k, 2]
        return bool(low or d.xmat[self.tilt_body].reshape(3, 3)[:, 2] @ self.ref_up[k] < self.cos_limit)


class _PD(_Physics):
    """Position servos on the reference angles, interpolated per physics step."""

    def __init__(self, model, qpos_ref, qvel_ref, fps, config, contacts=None):
        super().__init__(model, qpos_ref, qvel_ref, fps, config)
        self.act_qadr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        T = qpos_ref.shape[0]
        n_steps = int(round((T - 1) / fps / self.dt))
        #: (n_steps, nq) the reference pose at every physics step
        self.qpos_steps = interpolate_qpos(model, qpos_ref, np.clip(np.arange(n_steps) * self.dt * fps, 0, T - 1 - 1e-9))
        self.ctrl_steps = self.qpos_steps[:, self.act_qadr]

    def initial_state(self) -> None:
        self.data.ctrl[:] = self.qpos_ref[0, self.act_qadr]
        super().initial_state()

    def before_step(self, s: int) -> None:
        self.data.ctrl[:] = self.ctrl_steps[s]


class _Assist(_PD):
    """PD plus a soft weld of the pelvis to the reference root pose (its force is recorded)."""

    def __init__(self, model, qpos_ref, qvel_ref, fps, config, contacts=None):
        super().__init__(model, qpos_ref, qvel_ref, fps, config)
        self.weld = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, ASSIST_WELD)
        self.mocap = model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ASSIST_BODY)]
        # `model` is track_arrays' private copy (_simulation_model): these gains never reach the caller's.
        model.eq_solref[self.weld] = (1.0 / (2 * np.pi * config.assist_freq_hz), config.assist_damping_ratio)
        # The weld holds the pelvis where it is relative to the target: start them together.
        model.eq_data[self.weld, :] = 0.0
        model.eq_data[self.weld, 6] = 1.0  # relative pose: identity quaternion
        model.eq_data[self.weld, 10] = 1.0  # torquescale
        self.pos_steps, self.quat_steps = self.qpos_steps[:, :3], self.qpos_steps[:, 3:7]

    def initial_state(self) -> None:
        self.data.eq_active[self.weld] = 1
        self.data.mocap_pos[self.mocap] = self.qpos_ref[0, :3]
        self.data.mocap_quat[self.mocap] = self.qpos_ref[0, 3:7]
        super().initial_state()

    def before_step(self, s: int) -> None:
        super().before_step(s)
        self.data.mocap_pos[self.mocap] = self.pos_steps[s]
        self.data.mocap_quat[self.mocap] = self.quat_steps[s]

    def wrench(self) -> np.ndarray:
        """World-frame force and torque the weld puts on the pelvis (from the constraint forces)."""
        m, d = self.model, self.data
        if d.nefc == 0:
            return np.zeros(6)
        forces = np.where(d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY, d.efc_force[:d.nefc], 0.0)
        qfrc = np.zeros(m.nv)
        mujoco.mj_mulJacTVec(m, d, qfrc, forces)
        rot = d.xmat[self.pelvis].reshape(3, 3)
        return np.concatenate([qfrc[:3], rot @ qfrc[3:6]])


class _Balance(_Physics):
    """The inverse-dynamics balance controller on the motor-driven variant of the humanoid."""

    def __init__(self, model, qpos_ref, qvel_ref, fps, config, contacts=None):
        super().__init__(model, qpos_ref, qvel_ref, fps, config)
        self.contacts = contacts
        self.use_settings(config.balance)

    def use_settings(self, cfg) -> None:
        """Prepare the reference and the controller for BalanceConfig `cfg` (the state is left as it is)."""
        from emosim.sim.balance import BalanceController, ControlReference
        from emosim.sim.balance.config import control_substeps

        self.balance = cfg  # the settings in use (a search pass may change them from config.balance)
        self.substeps = control_substeps(cfg.control_hz, self.dt)
        self.reference = ControlReference(self.model, self.qpos_ref, self.fps, self.contacts, cfg)
        self.controller = BalanceController(self.model, self.reference, cfg)

    def initial_state(self) -> None:
        d = self.data
        d.qpos[:] = self.qpos_ref[0]
        d.qvel[:] = self.reference.qvel[0]  # the filtered reference's: no frame-to-frame jitter
        mujoco.mj_forward(self.model, d)

    def before_step(self, s: int) -> None:
        pass

    def clock(self, steps: int) -> float | None:
        ctl = self.controller
        return ctl.clock_at(steps * self.dt) if ctl.warped else None

    def max_clock_lag_s(self) -> float:
        return self.balance.phase_max_lead_s

    def step(self, s: int) -> None:
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        if s % self.substeps == 0:
            d.ctrl[:] = self.controller.compute(d, s * self.dt)
        mujoco.mj_step2(m, d)
        self.qp_failures = self.controller.qp_failures
        self.qp_seconds = self.controller.solve_seconds


#: The physics modes (TrackConfig.mode): each one's setup and per-step control.
_PHYSICS: dict[str, type[_Physics]] = {"pd": _PD, "assist": _Assist, "balance": _Balance}


def track_arrays(model, qpos_ref: np.ndarray, fps: float, qvel_ref: np.ndarray | None = None,
                 config: TrackConfig = TrackConfig(), spec=None, contacts: np.ndarray | None = None) -> Rollout:
    """`track` on plain arrays: qpos_ref (T, nq) at `fps`, optional qvel_ref (T, nv) and stance flags (T, 4).

    `spec` (the model's MjSpec) builds the assist and balance variants of the humanoid (default
    assets/humanoid.xml; a scaled or fitted model needs its own spec). Every mode simulates a
    copy: `model` itself is never modified.
    """
    start_wall = time.perf_counter()
    qpos_ref, qvel_ref = _checked_reference(model, qpos_ref, fps, qvel_ref)
    sim_model = _simulation_model(model, config.mode, spec)
    record = _Recorder(sim_model)
    if config.mode == "kinematic":
        _play_kinematic(sim_model, qpos_ref, qvel_ref, record)
        outcome, physics = (0, False, None, "completed"), None
    else:
        physics = _PHYSICS[config.mode](sim_model, qpos_ref, qvel_ref, fps, config, contacts)
        physics.initial_state()
        if config.search is not None:  # TrackConfig allows it with mode "balance" only
            from emosim.sim.search import CorrectionSearch

            physics.search = CorrectionSearch(physics, config.search, reference_keypoints(sim_model, qpos_ref))
            outcome = physics.search.run(record)
        else:
            outcome = physics.run(record)
    return _rollout(sim_model, qpos_ref, fps, config, record, outcome, physics, time.perf_counter() - start_wall)


def _checked_reference(model, qpos_ref, fps: float, qvel_ref) -> tuple[np.ndarray, np.ndarray]:
    """qpos_ref (T, nq) and qvel_ref (T, nv) as float64, checked; qvel by finite differences when None."""
    qpos_ref = np.asarray(qpos_ref, dtype=np.float64)
    if qpos_ref.ndim != 2 or qpos_ref.shape[1] != model.nq or qpos_ref.shape[0] < 2:
        raise ShapeError("reference qpos", f"(T >= 2, {model.nq})", qpos_ref.shape)
    if not np.isfinite(qpos_ref).all():
        raise SimulationError("reference qpos contains NaN or inf")
    if not (np.isfinite(fps) and fps > 0):
        raise SimulationError(f"reference fps {fps!r}: expected a positive frame rate")
    T = qpos_ref.shape[0]
    qvel_ref = finite_difference_qvel(model, qpos_ref, fps) if qvel_ref is None else np.asarray(qvel_ref, dtype=np.float64)
    if qvel_ref.shape != (T, model.nv):
        raise ShapeError("reference qvel", f"({T}, {model.nv})", qvel_ref.shape)
    return qpos_ref, qvel_ref


def _simulation_model(model, mode: str, spec):
    """The model a mode simulates, never `model` itself: a copy, or the assist / balance variant built from `spec`."""
    if mode == "assist":
        has_weld = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ASSIST_BODY) >= 0
        sim_model = _copy_model(model) if has_weld else assist_model(spec)
    elif mode == "balance":
        from emosim.sim.balance import balance_model, is_balance_model

        sim_model = _copy_model(model) if is_balance_model(model) else balance_model(spec)
    else:
        sim_model = _copy_model(model)
    # Without a spec the variants are built on the stock humanoid: a scaled or fitted model has the
    # same nq/nv but other bodies, so compare what was built with what was given.
    if not same_humanoid(model, sim_model):
        raise SimulationError(f"{mode} mode: the model given is not the one its spec builds (nq {model.nq} vs "
                              f"{sim_model.nq}, or other body masses/offsets): pass the spec the reference was made "
                              "with (Reference.spec())")
    return sim_model


def _play_kinematic(model, qpos_ref: np.ndarray, qvel_ref: np.ndarray, record: _Recorder) -> None:
    """Kinematic playback: every reference frame set and recorded, no physics."""
    data = mujoco.MjData(model)
    for k in range(qpos_ref.shape[0]):
        data.qpos[:] = qpos_ref[k]
        data.qvel[:] = qvel_ref[k]
        mujoco.mj_forward(model, data)
        record(data)


def _rollout(sim_model, qpos_ref: np.ndarray, fps: float, config: TrackConfig, record: _Recorder,
             outcome: tuple[int, bool, float | None, str], physics: _Physics | None, wall_time_s: float) -> Rollout:
    """The Rollout of a recorded run: arrays, the reference's keypoints, and the outcome (lost tracking judged here)."""
    steps, fell, time_to_fall, reason = outcome
    K = len(record)
    keypoints = record.array("kp")
    keypoints_ref, com_ref = _reference_kinematics(sim_model, qpos_ref[:K])
    if reason == "completed" and config.mode != "kinematic":
        lost = tracking_outcome(keypoints, keypoints_ref, fps, config.tracking_threshold_mm, config.tracking_window_s)
        if lost is not None:
            reason = f"lost tracking at {lost:.2f} s"
    mass = float(sim_model.body_subtreemass[0])
    search = getattr(physics, "search", None)  # the CorrectionSearch that ran it (TrackConfig.search), if any
    sim_time = kp_sim_time = None
    if physics is not None and physics.clock(0) is not None:
        # A warped reference clock: frame k is the reference at k / fps, reached at simulation time
        # sim_time[k]; the reference at that simulation time (held at its end) is kept beside it.
        sim_time = np.array(physics.sim_times[:K])
        at_sim_time = interpolate_qpos(sim_model, qpos_ref, np.clip(sim_time * fps, 0.0, qpos_ref.shape[0] - 1))
        kp_sim_time = reference_keypoints(sim_model, at_sim_time)
    return Rollout(
        mode=config.mode,
        fps=float(fps),
        qpos=record.array("qpos"),
        qvel=record.array("qvel"),
        keypoints_world_m=keypoints,
        qpos_ref=qpos_ref[:K].copy(),
        keypoints_ref_world_m=keypoints_ref,
        ctrl=record.array("ctrl"),
        actuator_force=record.array("force"),
        forcerange=sim_model.actuator_forcerange.copy(),
        residual_wrench=record.array("wrench"),
        push_force_n=record.array("push"),
        foot_touch_n=record.array("touch"),
        com_world_m=record.array("com"),
        com_ref_world_m=com_ref,
        foot_corners_world_m=record.array("corners"),
        body_weight_n=mass * float(np.linalg.norm(sim_model.opt.gravity)),
        fell=fell,
        time_to_fall_s=time_to_fall,
        stop_reason=reason,
        physics_steps=steps,
        wall_time_s=wall_time_s,
        qp_failures=physics.qp_failures if physics is not None else 0,
        qp_seconds=physics.qp_seconds if physics is not None else 0.0,
        tracking_threshold_mm=config.tracking_threshold_mm,
        tracking_window_s=config.tracking_window_s,
        sim_time_s=sim_time,
        keypoints_ref_sim_time_m=kp_sim_time,
        search_candidates=search.candidates if search is not None else 0,
        search_repairs=search.repairs if search is not None else 0,
        search_sim_s=search.candidate_steps * sim_model.opt.timestep if search is not None else 0.0,
        search_settings=search.settings if search is not None else "",
    )


def _copy_model(model):
    """A private copy, so a rollout's settings (weld gains, ...) never leak into the caller's model."""
    import copy

    return copy.deepcopy(model)
