"""PD tracking in MuJoCo: modes, reference state initialisation, falls, assist, divergence."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from emosim.errors import ConfigError, ShapeError, SimulationError
from emosim.sim import MODES, TrackConfig, assist_model, track, track_arrays
from emosim.sim.tracker import ASSIST_WELD


@pytest.fixture(scope="module")
def model():
    from emosim.humanoid import load_model

    return load_model()


def _standing(model, frames=240):
    return np.tile(model.qpos0, (frames, 1))


def _gliding(model, frames=240, speed=1.3):
    """The standing pose carried forward at `speed` with no steps: physics cannot do this."""
    q = _standing(model, frames)
    q[:, 0] += np.arange(frames) / 120.0 * speed
    return q


def test_standing_pose_holds_in_pd(model):
    roll = track_arrays(model, _standing(model, 600), fps=120.0, config=TrackConfig(mode="pd"))
    assert roll.stop_reason == "completed" and not roll.fell
    assert roll.n_frames == 600
    assert abs(roll.qpos[-1, 2] - model.qpos0[2]) < 0.03
    # position actuators hold the pose: joint angles stay near the targets
    assert np.abs(roll.qpos[-1, 7:] - model.qpos0[7:]).max() < 0.1


def test_reference_state_initialisation(model):
    q = _gliding(model, 60)
    roll = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="pd"))
    np.testing.assert_allclose(roll.qpos[0], q[0])
    assert roll.qvel[0, 0] == pytest.approx(1.3, rel=1e-6), "starts with the reference velocity"


def test_kinematic_mode_is_exact_playback(model):
    q = _gliding(model, 50)
    roll = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="kinematic"))
    np.testing.assert_allclose(roll.qpos, q)
    np.testing.assert_allclose(roll.keypoints_world_m, roll.keypoints_ref_world_m)
    assert roll.physics_steps == 0


@pytest.mark.slow
def test_gliding_falls_in_pd_and_is_not_tracked_in_assist_though_helped(model):
    q = _gliding(model, 360)
    pd = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="pd"))
    assert pd.fell and pd.stop_reason == "fell" and 0 < pd.time_to_fall_s < 3.0
    assist = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="assist"))
    assert not assist.fell and assist.n_frames == 360
    assert np.abs(assist.qpos[:, 0] - q[:, 0]).max() < 0.3, "assist keeps the root with the reference"
    # Dragged by the pelvis, the feet trail on the floor: the pose is not the reference's, and
    # the rollout says so instead of "completed".
    assert assist.stop_reason.startswith("lost tracking at ") and not assist.completed
    assert assist.error_mm(root_relative=True)[-120:].mean() > assist.tracking_threshold_mm
    help_gliding = np.linalg.norm(assist.residual_wrench[:, :3], axis=1).mean() / assist.body_weight_n
    still = track_arrays(model, _standing(model, 360), fps=120.0, config=TrackConfig(mode="assist"))
    help_still = np.linalg.norm(still.residual_wrench[:, :3], axis=1).mean() / still.body_weight_n
    assert help_gliding > 3 * help_still and help_gliding > 0.2


def test_assist_model_keeps_dimensions(model):
    assisted = assist_model()
    assert (assisted.nq, assisted.nv, assisted.nu) == (model.nq, model.nv, model.nu)
    assert assisted.nmocap == 1 and assisted.neq == model.neq + 1


def test_divergence_is_detected_with_a_reason():
    from emosim.humanoid import load_model

    unstable = load_model()
    # Servo stiffness far past what a 2 ms explicit step can integrate: the state blows up.
    unstable.actuator_gainprm[:, 0] *= 1e6
    unstable.actuator_biasprm[:, 1] *= 1e6
    unstable.actuator_forcerange[:] *= 1e9
    q = _standing(unstable, 240)
    q[:, 7:] += 0.3
    roll = track_arrays(unstable, q, fps=120.0, config=TrackConfig(mode="pd", tilt_limit_deg=180, fall_height_ratio=1e-6))
    assert roll.stop_reason.startswith("diverged at"), roll.stop_reason
    assert roll.n_frames < 240 and np.isfinite(roll.qpos).all()


def test_reference_object_api(model):
    class Ref:
        qpos = _standing(model, 30)
        fps = 60.0

    roll = track(Ref(), TrackConfig(mode="pd"))
    assert roll.n_frames == 30 and roll.fps == 60.0
    assert roll.foot_touch_n.shape == (30, 4) and (roll.foot_touch_n[-1] > 0).any(), "feet carry the weight"
    assert roll.foot_corners_world_m.shape == (30, 4, 8, 3)


def test_bad_inputs(model):
    with pytest.raises(ConfigError, match="unknown tracking mode 'walk'; expected one of kinematic, pd, assist"):
        TrackConfig(mode="walk")
    with pytest.raises(ShapeError, match="reference qpos"):
        track_arrays(model, np.zeros((10, 5)), fps=30.0)
    q = _standing(model, 10)
    q[3, 9] = np.nan
    with pytest.raises(SimulationError, match="NaN"):
        track_arrays(model, q, fps=30.0)


def test_same_input_same_rollout(model):
    q = _gliding(model, 120)
    a = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="assist"))
    b = track_arrays(model, q, fps=120.0, config=TrackConfig(mode="assist"))
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.residual_wrench, b.residual_wrench)


def test_assist_on_a_scaled_model_needs_its_spec():
    from emosim.constants import BONES
    from emosim.humanoid import scaled_spec

    spec = scaled_spec(np.full(len(BONES), 1.1))
    scaled = spec.copy().compile()
    q = _standing(scaled, 30)
    with pytest.raises(SimulationError, match="pass the spec"):
        track_arrays(scaled, q, fps=120.0, config=TrackConfig(mode="assist"))  # would weld the stock humanoid
    roll = track_arrays(scaled, q, fps=120.0, config=TrackConfig(mode="assist"), spec=spec)
    assert roll.stop_reason == "completed"


def _model_arrays(model) -> dict[str, np.ndarray]:
    """Every numeric array of an MjModel (gains, equality data, masses, ...), copied."""
    return {k: np.array(getattr(model, k)) for k in dir(model)
            if not k.startswith("_") and isinstance(getattr(model, k), np.ndarray)}


@pytest.mark.parametrize("mode, given", [(m, "plain") for m in MODES] + [("assist", "variant"), ("balance", "variant")])
def test_the_callers_model_is_unchanged_by_a_rollout(mode, given):
    """Every mode simulates a copy: the model given, even one with the assist weld or motors, keeps every value."""
    from emosim.humanoid import load_model
    from emosim.sim.balance import balance_model

    model = {"assist": assist_model, "balance": balance_model}[mode]() if given == "variant" else load_model()
    before = _model_arrays(model)
    q = _gliding(model, 24)
    q[:, 7:] += 0.2 * np.sin(np.arange(24) / 5.0)[:, None]
    roll = track_arrays(model, q, fps=120.0, config=TrackConfig(mode=mode, stop_on_fall=False))
    assert roll.n_frames == 24
    after = _model_arrays(model)
    assert before.keys() == after.keys()
    changed = [k for k in before if not np.array_equal(before[k], after[k], equal_nan=True)]
    assert changed == [], f"{mode} on a {given} model changed {changed}"
    if mode == "assist" and given == "variant":
        # The rollout sets its own weld gains (TrackConfig.assist_freq_hz), which differ from the model's:
        # had it written them into the model given, the check above would have seen it.
        weld = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, ASSIST_WELD)
        assert model.eq_solref[weld, 0] != pytest.approx(1.0 / (2 * np.pi * TrackConfig().assist_freq_hz))
