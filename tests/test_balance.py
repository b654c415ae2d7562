"""The balance controller: its model variant, its dynamics, its tasks, and what it does in physics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from emosim.sim import Push, TrackConfig, track, track_arrays
from emosim.sim.balance import (
    PASSIVE_DAMPING,
    BalanceConfig,
    BalanceController,
    ControlReference,
    balance_model,
    is_balance_model,
)
from emosim.sim.balance.feasibility import reference_feasibility


@pytest.fixture(scope="module")
def model():
    from emosim.humanoid import load_model

    return load_model()


@pytest.fixture(scope="module")
def motor():
    return balance_model()


def _standing(model, frames=240):
    return np.tile(model.qpos0, (frames, 1))


def test_motor_variant_has_the_same_body_and_applies_torque(model, motor):
    assert (motor.nq, motor.nv, motor.nu) == (model.nq, model.nv, model.nu)
    assert is_balance_model(motor) and not is_balance_model(model)
    np.testing.assert_array_equal(motor.body_mass, model.body_mass)
    np.testing.assert_array_equal(motor.dof_armature, model.dof_armature)
    np.testing.assert_array_equal(motor.dof_frictionloss, model.dof_frictionloss)
    np.testing.assert_array_equal(motor.actuator_ctrlrange, model.actuator_forcerange)
    for a in range(model.nu):
        assert motor.actuator(a).name == model.actuator(a).name
    knee = motor.joint("right_knee_flexion").dofadr[0]
    assert motor.dof_damping[knee] == PASSIVE_DAMPING["knee"] < model.dof_damping[knee]
    data = mujoco.MjData(motor)
    data.ctrl[:] = np.linspace(-50, 50, motor.nu)
    mujoco.mj_forward(motor, data)
    np.testing.assert_allclose(data.actuator_force, data.ctrl)  # ctrl is torque, N m
    data.ctrl[:] = 1e6
    mujoco.mj_forward(motor, data)
    np.testing.assert_allclose(data.actuator_force, motor.actuator_ctrlrange[:, 1])  # clipped to the range


def test_contact_jacobian_and_its_rate_match_finite_differences(motor):
    rng = np.random.default_rng(0)
    ref = ControlReference(motor, _standing(motor, 10), 120.0)
    ctl = BalanceController(motor, ref)
    data = mujoco.MjData(motor)
    data.qpos[:] = motor.qpos0
    data.qpos[7:] += rng.normal(scale=0.05, size=motor.nq - 7)
    data.qvel[:] = rng.normal(scale=0.5, size=motor.nv)
    mujoco.mj_forward(motor, data)
    ctx = ctl.context(data, 0.0)
    assert ctx.points.shape[0] >= 8 and ctx.feet_down.all(), "both flat feet touch at the standing pose"
    qacc = rng.normal(scale=2.0, size=motor.nv)
    # Move the state along qvel + t qacc and track the contact points as body-fixed points.
    local = [data.xmat[b].reshape(3, 3).T @ (p - data.xpos[b]) for p, b in zip(ctx.points, ctx.point_body)]

    def points_at(h):
        d = mujoco.MjData(motor)
        q = data.qpos.copy()
        mujoco.mj_integratePos(motor, q, data.qvel + 0.5 * h * qacc, h)
        d.qpos[:] = q
        mujoco.mj_kinematics(motor, d)
        return np.concatenate([d.xpos[b] + d.xmat[b].reshape(3, 3) @ l for l, b in zip(local, ctx.point_body)])

    h = 1e-4
    p_minus, p0, p_plus = points_at(-h), points_at(0.0), points_at(h)
    velocity = (p_plus - p_minus) / (2 * h)
    acceleration = (p_plus - 2 * p0 + p_minus) / h**2
    np.testing.assert_allclose(ctx.jc @ data.qvel, velocity, atol=1e-5)
    np.testing.assert_allclose(ctx.jc @ qacc + ctx.jc_dot_qd, acceleration, atol=5e-3)


def test_planned_accelerations_are_what_physics_does(motor):
    """The QP's model (inertia with implicit damping, bias, contact forces) predicts MuJoCo's step."""
    q = _standing(motor, 600)
    wave = np.sin(np.arange(600) / 120.0 * 2 * np.pi)
    # Upper-body motion away from every joint limit (a limit's constraint force is not in the plan);
    # the legs and the contact forces must react to it.
    for name, offset, amplitude in (("lumbar_flexion", 0.1, 0.15), ("thorax_rotation", 0.0, 0.2),
                                    ("right_shoulder_flexion", 0.3, 0.5), ("left_shoulder_flexion", 0.3, -0.5),
                                    ("right_elbow_flexion", 0.8, 0.4), ("neck_rotation", 0.0, 0.3)):
        q[:, motor.jnt_qposadr[motor.joint(name).id]] = offset + amplitude * wave
    ref = ControlReference(motor, q, 120.0)
    ctl = BalanceController(motor, ref)
    data = mujoco.MjData(motor)
    data.qpos[:] = ref.qpos[0]
    data.qvel[:] = ref.qvel[0]
    mujoco.mj_forward(motor, data)
    errors, sizes = [], []
    for s in range(400):
        mujoco.mj_step1(motor, data)
        data.ctrl[:] = ctl.compute(data, s * motor.opt.timestep)
        before = data.qvel.copy()
        mujoco.mj_step2(motor, data)
        if s > 100:  # after the feet settle into the floor
            realized = (data.qvel - before) / motor.opt.timestep
            errors.append(np.linalg.norm(realized[6:] - ctl.last["qdd"][6:]))
            sizes.append(np.linalg.norm(ctl.last["qdd"][6:]))
    assert np.median(sizes) > 0.5, "the reference moves the joints"
    assert np.median(errors) < 0.2 * np.median(sizes)


@pytest.mark.slow
def test_a_stand_survives_a_push_of_a_fifth_of_body_weight(model):
    weight = float(model.body_subtreemass[0] * 9.81)
    q = _standing(model, 480)  # 4 s at 120 Hz
    for direction in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        push = Push(force_n=tuple(0.2 * weight * direction), start_s=1.0, duration_s=0.1)
        roll = track_arrays(model, q, 120.0, config=TrackConfig(mode="balance", push=push))
        assert roll.completed, roll.stop_reason
        assert np.abs(roll.qpos[:, 2] - q[:, 2]).max() < 0.05
        assert roll.external_force_bw().max() == pytest.approx(0.2, rel=1e-6), "the push is counted as outside force"
        assert roll.qp_failures == 0
        # Not a fluke of the push being too weak: without a controller the same push topples the body.
        pd = track_arrays(model, q, 120.0, config=TrackConfig(mode="pd", push=Push(tuple(1.0 * weight * direction), 1.0, 0.1)))
        assert pd.fell


def test_feasibility_of_standing_and_floating(motor):
    stand = ControlReference(motor, _standing(motor, 30), 120.0)
    ok = reference_feasibility(motor, stand)
    assert ok.summary()["required_residual_bw_max"] < 1e-3 and ok.summary()["feasible_frac"] == 1.0
    lifted = _standing(motor, 30)
    lifted[:, 2] += 0.1  # no corner near the floor: the whole weight is outside help
    high = reference_feasibility(motor, ControlReference(motor, lifted, 120.0))
    np.testing.assert_allclose(high.force_bw, 1.0, rtol=1e-6)
    assert high.summary()["feasible_frac"] == 0.0


def test_a_failed_qp_keeps_the_previous_torques_and_is_counted(motor, monkeypatch):
    import daqp

    ref = ControlReference(motor, _standing(motor, 10), 120.0)
    ctl = BalanceController(motor, ref)
    data = mujoco.MjData(motor)
    data.qpos[:] = motor.qpos0
    mujoco.mj_forward(motor, data)
    good = ctl.compute(data, 0.0).copy()
    assert ctl.qp_failures == 0 and np.abs(good).max() > 1.0
    real = daqp.solve
    monkeypatch.setattr(daqp, "solve", lambda *a, **k: (lambda x: (x[0], x[1], -1, x[3]))(real(*a, **k)))
    held = ctl.compute(data, 0.0)
    assert ctl.qp_failures == 1
    np.testing.assert_array_equal(held, good)


@pytest.mark.slow
def test_balance_rollouts_are_deterministic(model):
    q = _standing(model, 120)
    a = track_arrays(model, q, 120.0, config=TrackConfig(mode="balance"))
    b = track_arrays(model, q, 120.0, config=TrackConfig(mode="balance"))
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.ctrl, b.ctrl)


def test_config_is_validated():
    from emosim.errors import ConfigError

    with pytest.raises(ConfigError, match="w_com"):
        BalanceConfig(w_com=-1.0)
    with pytest.raises(ConfigError, match="mu"):
        BalanceConfig(mu=5.0)
    with pytest.raises(ConfigError, match="Push.force_n"):
        Push(force_n=(1.0, 2.0), start_s=0.0, duration_s=0.1)


@pytest.fixture(scope="module")
def synthetic_walk():
    import torch

    from emosim.data.synth import synth_clip
    from retarget import RetargetConfig, retarget

    torch.set_num_threads(1)
    clip = synth_clip("sadness", "walk", subject="s2", duration_s=2.5, fps=60.0)
    return retarget(clip, config=RetargetConfig.fast())


@pytest.mark.slow
def test_a_walk_completes_in_balance_with_no_outside_force(synthetic_walk):
    roll = track(synthetic_walk, TrackConfig(mode="balance"))
    assert roll.completed, roll.stop_reason
    assert roll.n_frames == synthetic_walk.n_frames and not roll.fell
    assert roll.external_force_bw().max() == 0.0 and not roll.residual_wrench.any()
    assert roll.qp_failures == 0
    assert roll.error_mm(root_relative=True).mean() < 40.0
    assert roll.error_mm().mean() < 100.0
    # It walked: the pelvis covered the reference's distance, the feet took turns.
    travel, ref_travel = roll.qpos[-1, 0] - roll.qpos[0, 0], roll.qpos_ref[-1, 0] - roll.qpos_ref[0, 0]
    assert ref_travel > 1.0 and travel == pytest.approx(ref_travel, abs=0.15)
    touch = roll.foot_touch_n
    right_only = (touch[:, :2].sum(1) > 50) & (touch[:, 2:].sum(1) < 1)
    left_only = (touch[:, 2:].sum(1) > 50) & (touch[:, :2].sum(1) < 1)
    assert right_only.mean() > 0.1 and left_only.mean() > 0.1


def test_pd_falls_and_assist_is_not_completed_on_the_same_walk(synthetic_walk):
    pd = track(synthetic_walk, TrackConfig(mode="pd"))
    assert pd.fell and not pd.completed
    assist = track(synthetic_walk, TrackConfig(mode="assist"))
    assert not assist.completed and assist.stop_reason.startswith("lost tracking at ")
    assert assist.external_force_bw().mean() > 0.05


def test_bridged_schedule_never_has_flight_while_a_corner_is_down(synthetic_walk):
    # A strict speed rule drops boxes whose reference corners are still on the floor; bridging
    # keeps a box in stance wherever the reference has a corner down and no box would be.
    m = balance_model(synthetic_walk.spec())
    strict = dict(stance_speed_mps=0.05, stance_height_m=0.005)
    loose = ControlReference(m, synthetic_walk.qpos, synthetic_walk.fps, None, BalanceConfig(**strict, bridge_flight=False))
    bridged = ControlReference(m, synthetic_walk.qpos, synthetic_walk.fps, None, BalanceConfig(**strict, bridge_flight=True))
    down = loose.corner_down.any(axis=(1, 2))
    gaps = down & ~loose.stance.any(axis=1)
    assert gaps.sum() > 0  # the strict rule does open gaps on this walk
    assert not (down & ~bridged.stance.any(axis=1)).any()
    # Bridged boxes are exactly the ones with a corner down; elsewhere the schedule is unchanged.
    assert np.array_equal(bridged.stance[gaps], loose.corner_down[gaps].any(axis=2))
    assert np.array_equal(bridged.stance[~gaps], loose.stance[~gaps])
