"""PD tracking of a reference motion in MuJoCo.

The position actuators of assets/humanoid.xml are the PD controllers: every
physics step their targets are the reference joint angles, linearly
interpolated between reference frames (control at the reference rate with
interpolation). The rollout starts from the reference pose and velocity
(reference state initialisation). In `assist` mode a residual wrench on the
pelvis, a PD on the root pose, keeps the body up and is recorded: the help a
motion needs measures how implausible it is (residual force control, Yuan &
Kitani 2020).
"""

from __future__ import annotations

import time

import numpy as np

from emosim.constants import HUMANOID_FOOT_GEOMS, HUMANOID_KEYPOINT_SITES, HUMANOID_ROOT_BODY, HUMANOID_TOUCH_SENSORS, NUM_JOINTS
from emosim.humanoid import finite_difference_qvel

from emosim.errors import ShapeError, SimulationError
from emosim.sim.config import TrackConfig
from emosim.sim.rollout import Rollout

__all__ = ["ASSIST_BODY", "ASSIST_WELD", "assist_model", "model_and_spec", "track", "track_arrays", "reference_keypoints"]

_TILT_BODY = "thorax"


def _ids(model, kind, names):
    import mujoco

    out = []
    for name in names:
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise SimulationError(f"the model has no {kind.name[6:].lower()} named {name!r}; is it assets/humanoid.xml?")
        out.append(i)
    return np.array(out, dtype=int)


ASSIST_BODY = "assist_target"
ASSIST_WELD = "assist_weld"


def assist_model(spec=None, timeconst_s: float = 0.05, dampratio: float = 1.0):
    """The humanoid plus a mocap body welded (softly) to the pelvis: the `assist` helper.

    The weld is a constraint, so the solver applies it implicitly and it stays
    stable at any stiffness; its force on the pelvis is the residual wrench.
    Same nq / nv / nu as the plain model (a mocap body has no degrees of freedom).
    """
    import mujoco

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
    import mujoco

    sites = _ids(model, mujoco.mjtObj.mjOBJ_SITE, HUMANOID_KEYPOINT_SITES)
    data = mujoco.MjData(model)
    out = np.empty((qpos.shape[0], NUM_JOINTS, 3))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[sites]
    return out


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
    """Run a Reference (anything with qpos (T, nq), fps and optionally qvel, bone_scales) in physics.

    Args:
        reference: e.g. a retarget.Reference.
        config: mode and fall criteria.
        model, spec: the humanoid to simulate and its MjSpec; default: the one the
            reference was retargeted to (assets/humanoid.xml scaled by its bone_scales).
    """
    if model is None:
        model, spec = model_and_spec(reference)
    return track_arrays(model, np.asarray(reference.qpos), float(reference.fps),
                        qvel_ref=getattr(reference, "qvel", None), config=config, spec=spec)


def track_arrays(model, qpos_ref: np.ndarray, fps: float, qvel_ref: np.ndarray | None = None,
                 config: TrackConfig = TrackConfig(), spec=None) -> Rollout:
    """`track` on plain arrays: qpos_ref (T, nq) at `fps`, optional qvel_ref (T, nv).

    `spec` (the model's MjSpec) is needed in `assist` mode to add the pelvis weld,
    unless `model` already has it (see `assist_model`); default assets/humanoid.xml.
    """
    import mujoco

    if config.mode == "assist" and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ASSIST_BODY) < 0:
        plain = model
        model = assist_model(spec)
        # Without a spec the weld goes on the stock humanoid: a scaled or fitted model has the
        # same nq/nv but other bodies, so compare what was built with what was given.
        if not same_humanoid(plain, model):
            raise SimulationError("assist mode: the model given is not the one its spec builds (nq "
                                  f"{plain.nq} vs {model.nq}, or other body masses/offsets): pass the spec the "
                                  "reference was made with (Reference.spec()), or a model from assist_model(spec)")

    start_wall = time.perf_counter()
    qpos_ref = np.asarray(qpos_ref, dtype=np.float64)
    if qpos_ref.ndim != 2 or qpos_ref.shape[1] != model.nq or qpos_ref.shape[0] < 2:
        raise ShapeError("reference qpos", f"(T >= 2, {model.nq})", qpos_ref.shape)
    if not np.isfinite(qpos_ref).all():
        raise SimulationError("reference qpos contains NaN or inf")
    T = qpos_ref.shape[0]
    qvel_ref = finite_difference_qvel(model, qpos_ref, fps) if qvel_ref is None else np.asarray(qvel_ref, dtype=np.float64)
    if qvel_ref.shape != (T, model.nv):
        raise ShapeError("reference qvel", f"({T}, {model.nv})", qvel_ref.shape)

    sites = _ids(model, mujoco.mjtObj.mjOBJ_SITE, HUMANOID_KEYPOINT_SITES)
    touch = _ids(model, mujoco.mjtObj.mjOBJ_SENSOR, HUMANOID_TOUCH_SENSORS)
    touch_adr = model.sensor_adr[touch]
    feet = _ids(model, mujoco.mjtObj.mjOBJ_GEOM, HUMANOID_FOOT_GEOMS)
    corner_signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    foot_half = model.geom_size[feet]  # boxes: half sizes
    pelvis = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [HUMANOID_ROOT_BODY])[0]
    tilt_body = _ids(model, mujoco.mjtObj.mjOBJ_BODY, [_TILT_BODY])[0]
    act_qadr = model.jnt_qposadr[model.actuator_trnid[:, 0]]
    nu = model.nu
    data = mujoco.MjData(model)
    dt = model.opt.timestep
    mass = float(model.body_subtreemass[0])
    gravity = float(np.linalg.norm(model.opt.gravity))

    # Reference state initialisation.
    data.qpos[:] = qpos_ref[0]
    data.qvel[:] = qvel_ref[0]
    data.ctrl[:] = qpos_ref[0, act_qadr]
    mujoco.mj_forward(model, data)

    weld = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, ASSIST_WELD)
    if weld >= 0:
        data.eq_active[weld] = config.mode == "assist"
        if config.mode == "assist":
            model.eq_solref[weld] = (1.0 / (2 * np.pi * config.assist_freq_hz), config.assist_damping_ratio)
            mocap = model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ASSIST_BODY)]
            # The weld holds the pelvis where it is relative to the target: start them together.
            model.eq_data[weld, :] = 0.0
            model.eq_data[weld, 6] = 1.0  # relative pose: identity quaternion
            model.eq_data[weld, 10] = 1.0  # torquescale
            data.mocap_pos[mocap] = qpos_ref[0, :3]
            data.mocap_quat[mocap] = qpos_ref[0, 3:7]
            mujoco.mj_forward(model, data)

    def assist_wrench() -> np.ndarray:
        """World-frame force and torque the weld puts on the pelvis (from the constraint forces)."""
        if data.nefc == 0:
            return np.zeros(6)
        forces = np.where(data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY, data.efc_force[: data.nefc], 0.0)
        qfrc = np.zeros(model.nv)
        mujoco.mj_mulJacTVec(model, data, qfrc, forces)
        rot = data.xmat[pelvis].reshape(3, 3)
        return np.concatenate([qfrc[:3], rot @ qfrc[3:6]])

    # Per-step targets, linearly interpolated between reference frames.
    n_steps = int(round((T - 1) / fps / dt))
    t_steps = np.arange(n_steps) * dt
    pos = np.clip(t_steps * fps, 0, T - 1 - 1e-9)
    i0 = pos.astype(int)
    w = (pos - i0)[:, None]
    ctrl_steps = (1 - w) * qpos_ref[i0][:, act_qadr] + w * qpos_ref[i0 + 1][:, act_qadr]
    if config.mode == "assist":
        mocap_pos_steps = (1 - w) * qpos_ref[i0, :3] + w * qpos_ref[i0 + 1, :3]
        mocap_quat_steps = (1 - w) * qpos_ref[i0, 3:7] + w * qpos_ref[i0 + 1, 3:7]
        mocap_quat_steps /= np.linalg.norm(mocap_quat_steps, axis=1, keepdims=True)
    record_at = np.round(np.arange(1, T) / fps / dt).astype(int)  # step count at which frame k is due

    rec = {k: [] for k in ("qpos", "qvel", "kp", "ctrl", "force", "wrench", "touch", "com", "corners")}

    def record(wrench):
        rec["qpos"].append(data.qpos.copy())
        rec["qvel"].append(data.qvel.copy())
        rec["kp"].append(data.site_xpos[sites].copy())
        rec["ctrl"].append(data.ctrl.copy())
        rec["force"].append(data.actuator_force.copy())
        rec["wrench"].append(wrench.copy())
        rec["touch"].append(data.sensordata[touch_adr].copy())
        rec["com"].append(data.subtree_com[0].copy())
        rot = data.geom_xmat[feet].reshape(-1, 3, 3)
        local = corner_signs[None] * foot_half[:, None, :]
        rec["corners"].append(data.geom_xpos[feet][:, None, :] + np.einsum("gij,gcj->gci", rot, local))

    wrench = np.zeros(6)
    record(wrench)
    fell, time_to_fall, stop_reason = False, None, "completed"
    steps_done = 0
    mode = config.mode
    cos_limit = np.cos(np.radians(config.tilt_limit_deg))
    bad_warnings = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)

    if mode == "kinematic":
        for k in range(1, T):
            data.qpos[:] = qpos_ref[k]
            data.qvel[:] = qvel_ref[k]
            data.ctrl[:] = qpos_ref[k, act_qadr]
            mujoco.mj_forward(model, data)
            record(wrench)
    else:
        k = 1
        for s in range(n_steps):
            data.ctrl[:nu] = ctrl_steps[s]
            if mode == "assist":
                data.mocap_pos[mocap] = mocap_pos_steps[s]
                data.mocap_quat[mocap] = mocap_quat_steps[s]
            mujoco.mj_step(model, data)
            steps_done += 1
            if k < T and steps_done >= record_at[k - 1]:
                if any(data.warning[wi].number > 0 for wi in bad_warnings) or not np.isfinite(data.qpos).all():
                    names = [wi.name[7:] for wi in bad_warnings if data.warning[wi].number > 0]
                    stop_reason = f"diverged at {k / fps:.3f} s: " + (", ".join(names) if names else "non-finite state")
                    break
                record(assist_wrench() if mode == "assist" else wrench)
                if mode == "pd" and not fell:
                    low = data.xpos[pelvis, 2] < config.fall_height_ratio * qpos_ref[k, 2]
                    tilted = data.xmat[tilt_body, 8] < cos_limit
                    if low or tilted:
                        fell, time_to_fall = True, k / fps
                        if config.stop_on_fall:
                            stop_reason = "fell"
                            break
                k += 1
        if fell and stop_reason == "completed":
            stop_reason = "fell"

    K = len(rec["qpos"])
    qpos_arr = np.array(rec["qpos"])
    return Rollout(
        mode=mode,
        fps=float(fps),
        qpos=qpos_arr,
        qvel=np.array(rec["qvel"]),
        keypoints_world_m=np.array(rec["kp"]),
        qpos_ref=qpos_ref[:K].copy(),
        keypoints_ref_world_m=reference_keypoints(model, qpos_ref[:K]),
        ctrl=np.array(rec["ctrl"]),
        actuator_force=np.array(rec["force"]),
        forcerange=model.actuator_forcerange.copy(),
        residual_wrench=np.array(rec["wrench"]),
        foot_touch_n=np.array(rec["touch"]),
        com_world_m=np.array(rec["com"]),
        foot_corners_world_m=np.array(rec["corners"]),
        body_weight_n=mass * gravity,
        fell=fell,
        time_to_fall_s=time_to_fall,
        stop_reason=stop_reason,
        physics_steps=steps_done,
        wall_time_s=time.perf_counter() - start_wall,
    )
