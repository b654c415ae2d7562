"""The balance controller's optional mechanisms (all off by default): sensed landing,
late-landing depth and touch-down speed, stance-gap bridging, capture-point stepping, the trunk
let go at the sole's edge, capture-point (DCM) feedback and
the reference clock (phase adaptation ahead and behind, its return, waiting for a landing)
with the rollouts it warps. Each test checks the
behaviour the option exists for, against the same state without it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from emosim.sim.balance import BalanceConfig, BalanceController, ControlReference, balance_model
from emosim.sim.balance.reference import FOOT_BODIES
from emosim.sim.balance.tasks import clip_to_support


@pytest.fixture(scope="module")
def motor():
    return balance_model()


def _standing(model, frames):
    return np.tile(model.qpos0, (frames, 1))


def _state(model, qpos=None, qvel=None):
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 if qpos is None else qpos
    if qvel is not None:
        data.qvel[:] = qvel
    mujoco.mj_forward(model, data)
    return data


def test_clip_to_support_keeps_inside_points_and_pulls_outside_ones_in():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    np.testing.assert_allclose(clip_to_support(np.array([0.3, 0.6]), square, 0.1), [0.3, 0.6])
    out = clip_to_support(np.array([2.0, 0.5]), square, 0.1)
    np.testing.assert_allclose(out, [0.9, 0.5])  # nearest edge point, moved 0.1 toward the centre
    corner = clip_to_support(np.array([-1.0, -1.0]), square, 0.1)
    assert 0 < corner[0] < 0.1 and corner[0] == pytest.approx(corner[1])
    np.testing.assert_allclose(clip_to_support(np.array([0.5, 3.0]), square[:2], 0.1), [0.5, 0.0])  # a line of support


def _left_foot_in_the_air_schedule(model, frames):
    """A stand whose schedule has the left foot in swing for the whole clip (its sole stays on the floor)."""
    contacts = np.zeros((frames, 4), dtype=bool)
    contacts[:, :2] = True
    # stance_height_m=0: only the flags schedule a box, so the left foot is a swing that ends at the clip's end;
    # com_plan off: the centre of mass stays between the feet (a plan would move it over the right foot).
    return contacts, dict(stance_height_m=0.0, com_plan=False)


def _left_load(ctl, data, t):
    ctl.compute(data, t)
    left = ctl.model.body(FOOT_BODIES[1]).id
    forces, points = ctl.last["forces"], ctl.last["points"]
    ctx = ctl.context(data, t)
    on_left = np.isin(ctx.point_body, [b for b in range(ctl.model.nbody) if ctl.model.body_parentid[b] == left or b == left])
    assert points.shape[0] == on_left.shape[0]
    return float(forces[on_left, 2].sum()) / (ctl.mass * 9.81), bool(ctx.feet_down[1])


def test_a_foot_that_lands_early_takes_load_at_once(motor):
    frames = 60
    contacts, kw = _left_foot_in_the_air_schedule(motor, frames)
    late_t = 0.8 * (frames - 1) / 120.0  # swing phase 0.8: past sensed_phase
    early_t = 0.2 * (frames - 1) / 120.0  # phase 0.2: a scuff, not a landing
    data = _state(motor)
    for sensed in (False, True):
        cfg = BalanceConfig(**kw, sensed_landing=sensed)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
        load, down = _left_load(ctl, data, late_t)
        if sensed:
            assert down and load > 0.2, (down, load)  # it carries a share of the weight this very step
        else:
            assert not down and load == 0.0  # the schedule alone: the touching foot is still swing
        load_early, down_early = _left_load(ctl, data, early_t)
        assert not down_early and load_early == 0.0


def test_a_late_foot_is_aimed_below_the_floor(motor):
    # The whole body 1 cm up: the schedule has both feet down, neither touches, both are swing.
    q = motor.qpos0.copy()
    q[2] += 0.01
    data = _state(motor, q)
    target = {}
    for depth in (0.0, 0.03):
        cfg = BalanceConfig(late_depth_m=depth)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, 30), 120.0, None, cfg), cfg)
        ctx = ctl.context(data, 0.05)
        assert not ctx.feet_down.any()
        rows = {r.name: r for r in ctl.task_rows(ctx)}
        target[depth] = rows["right_foot_swing_position"].target
    # The asked vertical acceleration is swing_kp * depth lower; the horizontal rows are unchanged.
    assert target[0.03][2] == pytest.approx(target[0.0][2] - BalanceConfig().swing_kp * 0.03)
    np.testing.assert_allclose(target[0.03][:2], target[0.0][:2])
    # A foot in its scheduled swing (phase defined) is not aimed lower.
    contacts, kw = _left_foot_in_the_air_schedule(motor, 60)
    swing = {}
    for depth in (0.0, 0.03):
        cfg = BalanceConfig(**kw, late_depth_m=depth)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, 60), 120.0, contacts, cfg), cfg)
        ctx = ctl.context(data, 0.2)
        swing[depth] = {r.name: r for r in ctl.task_rows(ctx)}["left_foot_swing_position"].target
    np.testing.assert_allclose(swing[0.03], swing[0.0])


def test_dcm_and_clipped_feedback_never_ask_for_a_centre_of_pressure_outside_the_feet(motor):
    from emosim.contact import convex_hull
    from emosim.sim.balance.complan import halfplanes

    qvel = np.zeros(motor.nv)
    qvel[0] = 0.8  # the whole body sliding forward at 0.8 m/s over a stand reference
    data = _state(motor, qvel=qvel)
    implied = {}
    for name, kw in (("pd", {}), ("dcm", dict(dcm_gain=3.0)), ("clipped pd", dict(com_clip_cop=True))):
        cfg = BalanceConfig(**kw)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, 30), 120.0, None, cfg), cfg)
        ctx = ctl.context(data, 0.05)
        acc = ctl.com_task.desired(ctx)
        w2 = 9.81 / ctx.com[2]
        cop = ctx.com[:2] - acc[:2] / w2  # the centre of pressure that acceleration needs (inverted pendulum)
        A, b = halfplanes(convex_hull(ctx.points[:, :2]), 0.0)
        implied[name] = float(np.max(A @ cop - b))  # > 0: outside the support by that much
        assert acc[0] < 0  # both brake
    assert implied["pd"] > 0.05  # PD feedback asks for a centre of pressure far past the toes
    for name in ("dcm", "clipped pd"):
        assert -0.011 < implied[name] < -0.002, name  # inside the feet, by about the margin


def _plan_zmp_excess(motor, plan, fps, ldot, margin):
    """Per frame, how far (m) the plan's whole ZMP (cart table + angular-momentum part) lies outside
    the standing feet shrunk by `margin` (negative: inside)."""
    from emosim.contact import convex_hull
    from emosim.sim.balance.complan import halfplanes
    from emosim.sim.balance.model import box_bottom_corners

    data = _state(motor)
    geoms, corners = box_bottom_corners(motor)
    rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
    world = data.geom_xpos[geoms][:, None, :] + np.einsum("gij,gcj->gci", rot, corners)
    A, b = halfplanes(convex_hull(world[..., :2].reshape(-1, 2)), margin)
    acc = np.gradient(np.gradient(plan, 1.0 / fps, axis=0), 1.0 / fps, axis=0)
    g = 9.81 + acc[:, 2]
    zmp = plan[:, :2] - plan[:, 2:3] * acc[:, :2] / g[:, None] + np.column_stack([-ldot[:, 1], ldot[:, 0]]) / g[:, None]
    return np.max(zmp @ A.T - b, axis=1)


def test_the_com_plan_counts_the_references_angular_momentum_and_stays_nearest_when_infeasible(motor):
    from emosim.sim.balance.complan import plan_com

    fps, T = 120.0, 361
    qpos = _standing(motor, T)
    stance = np.ones((T, 4), dtype=bool)
    data = _state(motor)
    com = np.tile(data.subtree_com[1], (T, 1))  # a still stand, its centre of mass over the feet
    # A constant pitching angular-momentum rate: it moves the ZMP 8 cm back, past the heels' margin.
    ldot = np.zeros((T, 3))
    ldot[:, 1] = 0.08 * 9.81
    inner = slice(int(0.3 * fps), T - int(0.3 * fps))
    point_mass = plan_com(motor, qpos, fps, stance, com)
    np.testing.assert_allclose(point_mass, com, atol=1e-6)  # as a point mass the stand needs no change
    assert _plan_zmp_excess(motor, com, fps, ldot, 0.02)[inner].max() > 0.01  # with the rate it is past the margin
    plan = plan_com(motor, qpos, fps, stance, com, angmom_rate_per_kg=ldot)
    assert _plan_zmp_excess(motor, plan, fps, ldot, 0.02)[inner].max() < 2e-3  # re-planned: inside again
    assert plan[inner, 0].mean() > com[0, 0] + 0.005  # by moving the centre of mass forward
    # A support shrunk to nothing (a 20 cm margin on a 27 cm wide pair of feet): no path holds it.
    # Without the slack the window keeps the reference; with it, the path is the nearest to feasible.
    kept = plan_com(motor, qpos, fps, stance, com, margin_m=0.2, angmom_rate_per_kg=ldot, w_slack=0.0)
    np.testing.assert_allclose(kept, com, atol=1e-12)
    nearest = plan_com(motor, qpos, fps, stance, com, margin_m=0.2, angmom_rate_per_kg=ldot)
    assert np.isfinite(nearest).all() and np.abs(nearest - com).max() > 0.01
    worst = lambda path: _plan_zmp_excess(motor, path, fps, ldot, 0.2)[inner].max()  # noqa: E731
    assert worst(nearest) < worst(com) - 0.02


@pytest.fixture(scope="module")
def short_walk():
    import torch

    from emosim.data.synth import synth_clip
    from retarget import RetargetConfig, retarget

    torch.set_num_threads(1)
    return retarget(synth_clip("neutral", "walk", subject="s1", duration_s=1.5, fps=60.0), config=RetargetConfig.fast())


@pytest.mark.parametrize("slow", [False, True])
def test_phase_adaptation_runs_the_clock_ahead_while_the_body_leads_and_behind_only_if_allowed(short_walk, slow):
    walk = short_walk
    m = balance_model(walk.spec())
    cfg = BalanceConfig(phase_gain=2.0, phase_max_rate=0.3, phase_max_lead_s=0.005,
                        phase_slow_rate=0.3 if slow else 0.0)
    cref = ControlReference(m, walk.qpos, walk.fps, walk.contacts, cfg)
    t0 = 0.5
    k = cref.frame(t0)
    heading = cref.com_vel[k, :2] / np.linalg.norm(cref.com_vel[k, :2])
    dt = 1.0 / cfg.control_hz
    for shift, leads in ((0.4, True), (-0.4, False)):
        ctl = BalanceController(m, cref, cfg)
        q = cref.qpos[k].copy()
        q[:2] += shift * heading  # the body 40 cm ahead of (or behind) the reference along its path
        data = _state(m, q, cref.qvel[k])
        for i in range(20):
            ctl.compute(data, t0 + i * dt)
        if leads:
            # The clock ran at its capped rate until it was the capped lead ahead.
            assert ctl.rate_max == pytest.approx(1.3) and ctl.lead_max_s == pytest.approx(0.005)
            assert ctl.lag_max_s == 0.0
        elif slow:
            # Behind: the slowest rate until the capped lag.
            assert ctl.rate_min == pytest.approx(0.7) and ctl.lag_max_s == pytest.approx(0.005)
            assert ctl.lead_max_s == 0.0 and ctl.reference_time(t0 + 20 * dt) == pytest.approx(t0 + 20 * dt - 0.005)
        else:
            assert ctl.rate_max == 1.0 and ctl.rate_min == 1.0 and ctl.lag_max_s == 0.0  # never slower than real time
    off = BalanceConfig(phase_gain=0.0, phase_slow_rate=0.0)
    assert BalanceController(m, cref, off).reference_time(0.7) == 0.7  # off: simulation time


def test_the_clock_waits_while_a_scheduled_foot_has_not_landed(motor):
    cfg = BalanceConfig(phase_wait_landing=True, phase_gain=0.0, phase_slow_rate=0.3, phase_max_lead_s=0.3)
    cref = ControlReference(motor, _standing(motor, 120), 120.0, None, cfg)
    dt = 1.0 / cfg.control_hz
    for lift, late in ((0.0, False), (0.01, True)):
        q = motor.qpos0.copy()
        q[2] += lift  # 1 cm up: the schedule has both feet down, neither touches
        data = _state(motor, q)
        ctl = BalanceController(motor, cref, cfg)
        for i in range(10):
            ctl.compute(data, 0.1 + i * dt)
        tau = ctl.reference_time(0.1 + 10 * dt)
        if late:
            assert ctl.late_steps == 10 and ctl.rate_min == pytest.approx(0.7)
            assert tau == pytest.approx(0.1 + 10 * dt * 0.7)  # started at 0.1, then 0.7 s of reference per second
        else:
            assert ctl.late_steps == 0 and ctl.rate_min == 1.0 and tau == pytest.approx(0.1 + 10 * dt)


def test_the_clock_returns_toward_simulation_time_only_with_a_return_rate(motor):
    cref = ControlReference(motor, _standing(motor, 240), 120.0, None, BalanceConfig())
    dt = 1.0 / BalanceConfig().control_hz
    lifted = motor.qpos0.copy()
    lifted[2] += 0.01
    lag = {}
    for ret in (0.0, 2.0):
        cfg = BalanceConfig(phase_wait_landing=True, phase_gain=0.0, phase_slow_rate=0.3, phase_return_rate=ret)
        ctl = BalanceController(motor, cref, cfg)
        t = 0.1
        for q in (lifted, motor.qpos0):  # 0.1 s of a late landing (the clock falls behind), then on the floor
            data = _state(motor, q)
            for _ in range(50):
                ctl.compute(data, t)
                t += dt
            lag.setdefault(ret, []).append(t - ctl.reference_time(t))
    assert lag[0.0][0] == pytest.approx(0.3 * 50 * dt, rel=0.05)  # 0.7x for 0.1 s: 0.03 s behind
    assert lag[0.0][1] == pytest.approx(lag[0.0][0])  # landed: real time again, the lag stays
    assert lag[2.0][0] == pytest.approx(lag[0.0][0])  # waiting for a landing comes first
    assert 0 < lag[2.0][1] < 0.85 * lag[2.0][0]  # and shrinks it once the foot is down


def test_a_late_foot_comes_down_at_least_at_the_landing_speed(motor):
    # Both feet scheduled down and not touching (the body lifted): both are late.
    for lift, vz, servo_wins in ((0.01, 0.0, True), (0.01, -0.3, True), (0.05, 0.0, False)):
        q = motor.qpos0.copy()
        q[2] += lift
        qvel = np.zeros(motor.nv)
        qvel[2] = vz
        data = _state(motor, q, qvel)
        rows = {}
        for speed in (0.0, 0.2):
            cfg = BalanceConfig(landing_speed_mps=speed)
            ctl = BalanceController(motor, ControlReference(motor, _standing(motor, 30), 120.0, None, cfg), cfg)
            ctx = ctl.context(data, 0.05)
            rows[speed] = {r.name: r for r in ctl.task_rows(ctx)}["right_foot_swing_position"]
        ctl.tasks[2]._jac.body(motor, data, ctl.ref.body_ids[FOOT_BODIES[0]])
        servo = BalanceConfig().swing_kd * (-0.2 - vz) - float(ctl.tasks[2]._jac.dotp[2] @ data.qvel)
        height = rows[0.0].target[2]
        # The lower of the floor-height target's and the velocity servo's kd (-0.2 - vz) accelerations:
        # 1 cm up the height target asks little (or brakes hard), 5 cm up it asks more than the servo.
        assert rows[0.2].target[2] == pytest.approx(min(height, servo), abs=1e-6)
        assert (servo < height - 1.0) if servo_wins else (height < servo - 1.0)
        np.testing.assert_allclose(rows[0.2].target[:2], rows[0.0].target[:2])  # horizontal rows unchanged


def test_a_warped_rollout_covers_the_whole_reference_and_reports_its_clock(short_walk, tmp_path):
    from emosim.evaluate.report import clock_summary
    from emosim.sim import TrackConfig, track
    from emosim.sim.rollout import Rollout

    plain = track(short_walk, TrackConfig(mode="balance", balance=BalanceConfig(phase_gain=0.0, phase_slow_rate=0.0)))
    lag = 0.05
    warped = track(short_walk, TrackConfig(mode="balance", balance=BalanceConfig(
        phase_wait_landing=True, phase_gain=2.0, phase_slow_rate=0.3, phase_max_lead_s=lag)))
    T = short_walk.qpos.shape[0]
    assert plain.sim_time_s is None and plain.clock_warp_mean() == 1.0
    for roll in (plain, warped):
        assert roll.n_frames == T
    st = warped.sim_time_s
    assert st.shape == (T,) and st[0] == 0.0 and np.all(np.diff(st) > 0)
    clock_lag = warped.clock_lag_s()
    assert np.all(np.abs(clock_lag) <= lag + 0.01) and np.abs(clock_lag).max() > 1e-3  # bounded, and it did warp
    s = clock_summary(warped)
    assert s["clock_lag_max_s"] == pytest.approx(max(0.0, clock_lag.max()))
    assert s["clock_warp_mean"] == pytest.approx((T - 1) / warped.fps / st[-1])
    assert s["mpjpe_sim_time_mm"] != pytest.approx(float(warped.error_mm().mean()))  # two different reference times
    p = clock_summary(plain)
    assert p["clock_warp_mean"] == 1.0 and p["clock_lag_max_s"] == 0.0
    assert p["mpjpe_sim_time_mm"] == pytest.approx(float(plain.error_mm().mean()))
    back = Rollout.load(warped.save(tmp_path / "warped.npz"))
    np.testing.assert_array_equal(back.sim_time_s, st)
    np.testing.assert_array_equal(back.error_sim_time_mm(), warped.error_sim_time_mm())
    assert Rollout.load(plain.save(tmp_path / "plain.npz")).sim_time_s is None


def test_short_stance_gaps_are_bridged_and_long_ones_kept(motor):
    frames = 120
    q = _standing(motor, frames)
    q[40:45, 2] += 0.015  # lifted 1.5 cm for 5 frames (0.04 s): every box lets go briefly
    q[70:100, 2] += 0.015  # ... and for 30 frames (0.25 s)
    plain = ControlReference(motor, q, 120.0, None, BalanceConfig(cutoff_hz=50.0))
    assert not plain.stance[41:44].any() and not plain.stance[75:95].any()  # both gaps exist without the option
    cref = ControlReference(motor, q, 120.0, None, BalanceConfig(cutoff_hz=50.0, stance_gap_s=0.1))
    assert cref.stance[38:47].all()  # the short one is bridged, on the corners that were down before it
    np.testing.assert_array_equal(cref.corner_down[42], plain.corner_down[38])
    assert not cref.stance[75:95].any()  # the long one is a swing
    np.testing.assert_array_equal(cref.stance[:38], plain.stance[:38])


def test_option_ranges_are_checked():
    from emosim.errors import ConfigError

    for bad in (dict(sensed_phase=1.5), dict(phase_max_rate=2.0), dict(late_depth_m=-0.01), dict(dcm_gain=-1.0),
                dict(landing_speed_mps=-0.1), dict(phase_slow_rate=1.0), dict(step_max_m=-0.1),
                dict(step_deadband_m=-0.01), dict(hip_edge_m=-0.005),
                dict(phase_wait_landing=True, phase_slow_rate=0.0)):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            BalanceConfig(**bad)


def test_balance_settings_from_key_value_texts():
    from emosim.errors import ConfigError
    from emosim.sim.balance import parse_balance_settings

    assert parse_balance_settings([" mu = 0.9", "com_plan=off", "bridge_flight=YES", "control_hz=250"]) == {
        "mu": 0.9, "com_plan": False, "bridge_flight": True, "control_hz": 250.0}
    config = BalanceConfig.from_settings(["com_margin_m=0.03"])
    assert config == BalanceConfig().replace(com_margin_m=0.03)
    assert BalanceConfig.from_settings([]) == BalanceConfig()
    for text, words in (("mu", ["'mu'", "KEY=VALUE"]), ("mux=0.9", ["'mux'", "did you mean mu"]),
                        ("mu=abc", ["'mu=abc'", "finite number", "default 0.7"]), ("mu=-1", ["'mu=-1'", ">= 0"]),
                        ("mu=inf", ["'mu=inf'", "finite"]), ("com_plan=2", ["'com_plan=2'", "true or false"]),
                        ("=1", ["KEY=VALUE"])):
        with pytest.raises(ConfigError) as err:
            parse_balance_settings([text], where="--balance")
        assert all(w in str(err.value) for w in ["--balance", *words]), str(err.value)
    with pytest.raises(ConfigError, match="set twice"):
        parse_balance_settings(["mu=0.9", "mu=0.8"])
    with pytest.raises(ConfigError, match=r"--balance: BalanceConfig.mu = 3.0"):  # the config's own checks, named
        BalanceConfig.from_settings(["mu=3"])


def test_the_control_rate_must_divide_the_physics_rate():
    from emosim.errors import ConfigError
    from emosim.sim.balance.config import control_substeps

    assert [control_substeps(hz, 0.002) for hz in (500, 250, 125)] == [1, 2, 4]
    for hz in (1000, 300):  # once rounded silently to 500 and 250 Hz
        with pytest.raises(ConfigError, match=rf"control_hz = {hz}: the physics steps at 500 Hz"):
            control_substeps(hz, 0.002)


def test_capture_point_stepping_moves_the_landing_foot_toward_the_predicted_capture_point(motor):
    frames = 60
    contacts, kw = _left_foot_in_the_air_schedule(motor, frames)
    t = 0.5 * (frames - 1) / 120.0  # mid-swing of the left foot (its swing lasts the whole clip)
    rows, steps = {}, {}
    for vy in (0.0, 0.05, 3.0):  # the whole body drifting left (+Y, over the swing foot) at vy
        qvel = np.zeros(motor.nv)
        qvel[1] = vy
        data = _state(motor, qvel=qvel)
        for cap in (0.0, 0.1):
            cfg = BalanceConfig(**kw, step_max_m=cap, step_tau_s=1e-9)  # no low-pass: the step at once
            ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
            ctx = ctl.context(data, t)
            assert ctx.feet_down.tolist() == [True, False]
            # A swing that lasts to the clip's end lands on its last frame; a foot down has none.
            assert np.all(ctl.ref.landing_frame[:, 1] == ctl.ref.T - 1) and np.all(ctl.ref.landing_frame[:, 0] == -1)
            rows[vy, cap] = {r.name: r for r in ctl.task_rows(ctx)}["left_foot_swing_position"].target
            steps[vy, cap] = ctl.tasks[3].step.copy()
            phase = ctl.ref.swing_phase[ctx.frame, 1]
    share = (3 - 2 * phase) * phase**2
    # At rest over the reference: the predicted capture point is the reference's, no step.
    np.testing.assert_allclose(steps[0.0, 0.1], 0.0, atol=1e-12)
    np.testing.assert_allclose(rows[0.0, 0.1], rows[0.0, 0.0])
    # Drifting left: the left foot's target moves left (outward), its share of the step at this phase.
    small = steps[0.05, 0.1]
    assert small[1] > 0.005 and abs(small[0]) < 0.2 * small[1]
    assert np.linalg.norm(small) < 0.1 * share - 1e-3  # under the cap
    np.testing.assert_allclose(rows[0.05, 0.1] - rows[0.05, 0.0], [*(BalanceConfig().swing_kp * small), 0.0], atol=1e-9)
    # Fast: the step is capped at step_max_m (times the phase share), still leftward.
    big = steps[3.0, 0.1]
    assert np.linalg.norm(big) == pytest.approx(0.1 * share) and big[1] > 0.9 * np.linalg.norm(big)
    # Off: no step whatever the drift.
    np.testing.assert_allclose(steps[3.0, 0.0], 0.0)
    # A dead band takes its width off the step (here all of the small drift's).
    qvel = np.zeros(motor.nv)
    qvel[1] = 0.05
    data = _state(motor, qvel=qvel)
    for band, expect in ((0.5 * np.linalg.norm(small) / share, 0.5 * small), (np.linalg.norm(small) / share + 0.01, 0 * small)):
        cfg = BalanceConfig(**kw, step_max_m=0.1, step_tau_s=1e-9, step_deadband_m=band)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
        ctl.task_rows(ctl.context(data, t))
        np.testing.assert_allclose(ctl.tasks[3].step, expect, atol=1e-9)
    # Drifting right, over the stance foot: the left foot steps inward (right), unless that is capped.
    qvel[1] = -0.05
    data = _state(motor, qvel=qvel)
    inward = {}
    for cap in (1.0, 0.01):
        cfg = BalanceConfig(**kw, step_max_m=0.1, step_tau_s=1e-9, step_inward_max_m=cap)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
        ctl.task_rows(ctl.context(data, t))
        inward[cap] = -ctl.tasks[3].step[1]  # the pelvis's left is +Y at the stand's pose
    assert inward[1.0] > 0.01 and inward[0.01] == pytest.approx(0.01 * share, abs=1e-6)
    # Without the sole test the step is the capture-point error as the pendulum grows it by touch-down.
    cfg = BalanceConfig(**kw, step_max_m=0.5, step_tau_s=1e-9, step_sole=False)
    ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
    ctx = ctl.context(data, t)
    ctl.task_rows(ctx)
    w = np.sqrt(9.81 / ctx.s["com"][2])
    left_s = (ctl.ref.landing_frame[ctx.frame, 1] - ctx.frame) / ctl.ref.fps
    error = ctx.com[:2] + ctx.com_vel[:2] / w - ctx.s["com"][:2] - ctx.s["com_vel"][:2] / w
    assert error[1] == pytest.approx(-0.05 / w, rel=0.05)  # the drift's own capture-point offset
    np.testing.assert_allclose(ctl.tasks[3].step, share * error * np.exp(w * left_s), atol=1e-9)
    # A shorter prediction horizon grows it less.
    cfg = cfg.replace(step_horizon_s=0.05)
    ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
    ctl.task_rows(ctl.context(data, t))
    assert left_s > 0.1
    np.testing.assert_allclose(ctl.tasks[3].step, share * error * np.exp(w * 0.05), atol=1e-9)


def test_a_centre_of_pressure_at_the_sole_edge_lets_the_trunk_go(motor):
    cref = ControlReference(motor, _standing(motor, 30), 120.0, None, BalanceConfig())
    qvel = np.zeros(motor.nv)
    qvel[0] = 0.8  # sliding forward at 0.8 m/s over a stand: braking needs the toes' edge and more
    for vx, edge in ((0.0, False), (0.8, True)):
        qvel[0] = vx
        data = _state(motor, qvel=qvel)
        spin = {}
        for hip in (0.0, 0.005):
            cfg = BalanceConfig(hip_edge_m=hip, hip_weight_scale=0.1)
            ctl = BalanceController(motor, cref, cfg)
            ctl.compute(data, 0.05)  # the first solve finds the centre of pressure
            assert ctl.cop_at_edge() == (edge and hip > 0)  # within hip_edge_m of the edge (0: never)
            ctl.compute(data, 0.05)
            assert ctl.tasks[0].weight == pytest.approx(cfg.w_orient * (0.1 if edge and hip else 1.0))
            assert ctl.edge_steps == (1 if edge and hip else 0)
            spin[hip] = float(np.linalg.norm(ctl.last["qdd"][3:6]))  # the pelvis's planned angular acceleration
        if edge:
            assert spin[0.005] > 1.5 * spin[0.0]  # the QP now buys braking by turning the trunk
        else:
            assert spin[0.005] == pytest.approx(spin[0.0])


def test_each_swing_frame_knows_its_touch_down(motor):
    frames = 120
    q = _standing(motor, frames)
    q[30:50, 2] += 0.03  # both feet up for 20 frames (a hop): a swing from 30 to 49, down again at 50
    cref = ControlReference(motor, q, 120.0, None, BalanceConfig(cutoff_hz=50.0))
    for side in range(2):
        up = np.flatnonzero(np.isfinite(cref.swing_phase[:, side]))
        assert up.size and np.all(np.diff(up) == 1)  # one swing
        assert np.all(cref.landing_frame[up, side] == up[-1] + 1)  # it lands on the first frame down again
        down = np.setdiff1d(np.arange(frames), up)
        assert np.all(cref.landing_frame[down, side] == -1)


def test_a_lasting_centre_of_mass_error_is_integrated_and_stepped_against(motor):
    frames = 60
    contacts, kw = _left_foot_in_the_air_schedule(motor, frames)
    t = 0.5 * (frames - 1) / 120.0  # mid-swing of the left foot
    q = motor.qpos0.copy()
    q[1] += 0.03  # the whole body 3 cm left of its reference, at rest: a drift that lasts
    data = _state(motor, q)
    calls = 200
    targets, drifts, coms = {}, {}, {}
    for name, extra in (("off", {}), ("lat", dict(place_int_lat=1.0)), ("capped", dict(place_int_lat=10.0)),
                        ("fwd", dict(place_int_fwd=1.0)), ("com", dict(com_int=0.5))):
        cfg = BalanceConfig(**kw, drift_tau_s=0.5, drift_max_m=0.05, **extra)
        ctl = BalanceController(motor, ControlReference(motor, _standing(motor, frames), 120.0, contacts, cfg), cfg)
        for _ in range(calls):  # one context per control step, as compute() makes them
            ctx = ctl.context(data, t)
        targets[name] = {r.name: r for r in ctl.task_rows(ctx)}["left_foot_swing_position"].target
        drifts[name], coms[name] = ctx.drift, ctx.s["com"][:2].copy()
        ref_com = ctl.ref.sample(t)["com"][:2]
    a = (1.0 / BalanceConfig().control_hz) / 0.5
    expect = 0.03 * (1 - (1 - a) ** calls)  # the leaky integrator's step response
    np.testing.assert_allclose(drifts["off"], 0.0)  # nothing integrates unless an option reads it
    assert drifts["lat"][1] == pytest.approx(expect, rel=0.02) and abs(drifts["lat"][0]) < 0.1 * expect
    kp = BalanceConfig().swing_kp
    # Stepped against: the swing target moves left by the drift (gain 1), at most drift_max_m.
    lift = (targets["lat"] - targets["off"]) / kp
    assert lift[1] == pytest.approx(drifts["lat"][1], rel=0.05) and abs(lift[0]) < 0.1 * lift[1]
    assert (targets["capped"] - targets["off"])[1] / kp == pytest.approx(0.05, rel=0.05)
    # Along the heading the drift is ~nothing, so forward integral placement moves little.
    assert abs((targets["fwd"] - targets["off"])[:2]).max() / kp < 0.1 * lift[1]
    # The COM target moves against the drift (to the right) by com_int of it; without the option it is the reference's.
    np.testing.assert_allclose(coms["off"], ref_com)
    np.testing.assert_allclose(coms["com"], ref_com - 0.5 * drifts["com"], atol=1e-12)
    assert drifts["com"][1] == pytest.approx(expect, rel=0.02)
