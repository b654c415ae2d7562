"""The humanoid model (assets/humanoid.xml) and its scaling builder (emosim.humanoid)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from emosim import humanoid
from emosim.constants import (
    BONES,
    HUMANOID_ACTUATORS,
    HUMANOID_BODIES,
    HUMANOID_CAMERA,
    HUMANOID_GEOMS,
    HUMANOID_JOINTS,
    HUMANOID_KEYPOINT_SITES,
    HUMANOID_ROOT_JOINT,
    HUMANOID_TOUCH_SENSORS,
    HUMANOID_TOUCH_SITES,
    JOINT_NAMES,
    SKELETON_TO_SITE,
)
from emosim.errors import ConfigError, RetargetError


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return humanoid.load_model()


def _names(model, n, accessor):
    return tuple(accessor(i).name for i in range(n))


def test_sizes_are_the_golden_ones(model):
    # Free root (7 qpos, 6 dof) + 40 hinges, one position actuator per hinge.
    assert (model.nq, model.nv, model.nu) == (47, 46, 40)
    assert model.nbody == 22 and model.nsite == 30 and model.nsensor == 4
    assert model.opt.timestep <= 0.002


def test_every_element_is_named_and_matches_constants(model):
    assert _names(model, model.nbody, model.body)[1:] == HUMANOID_BODIES
    assert _names(model, model.njnt, model.joint) == (HUMANOID_ROOT_JOINT,) + HUMANOID_JOINTS
    assert _names(model, model.nu, model.actuator) == HUMANOID_ACTUATORS
    assert _names(model, model.ngeom, model.geom) == HUMANOID_GEOMS
    assert _names(model, model.nsensor, model.sensor) == HUMANOID_TOUCH_SENSORS
    assert _names(model, model.ncam, model.camera) == (HUMANOID_CAMERA,)
    sites = set(_names(model, model.nsite, model.site))
    assert sites == set(HUMANOID_KEYPOINT_SITES) | set(HUMANOID_TOUCH_SITES)
    for kind, n, acc in [("light", model.nlight, model.light)]:
        assert all(acc(i).name for i in range(n)), kind
    assert list(SKELETON_TO_SITE) == list(JOINT_NAMES)


def test_actuators_drive_their_own_hinge(model):
    for i in range(model.nu):
        joint = model.joint(int(model.actuator_trnid[i, 0])).name
        assert model.actuator(i).name == f"act_{joint}"
        assert model.actuator_forcelimited[i] and model.actuator_forcerange[i, 1] > 0


def test_total_mass_and_height(model):
    assert model.body_mass.sum() == pytest.approx(70.0, abs=0.5)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    kp = data.site_xpos[humanoid.keypoint_site_ids(model)]
    assert kp[JOINT_NAMES.index("HeadTop"), 2] == pytest.approx(1.75, abs=0.02)
    toes = [JOINT_NAMES.index("RightToe"), JOINT_NAMES.index("LeftToe")]
    assert np.allclose(kp[toes, 2], 0.0, atol=1e-9)
    # Canonical convention: facing +X, the subject's left is +Y.
    assert kp[JOINT_NAMES.index("LeftUpperArm"), 1] > 0 > kp[JOINT_NAMES.index("RightUpperArm"), 1]


def test_joint_ranges_contain_the_neutral_pose(model):
    hinges = np.arange(1, model.njnt)
    lo, hi = model.jnt_range[hinges].T
    assert np.all(model.jnt_limited[hinges])
    assert np.all(lo < 0.0) and np.all(hi > 0.0), "qpos0 (all hinges 0) must lie strictly inside every range"
    assert np.all(hi - lo > np.radians(30))


def test_standing_holds_for_ten_seconds(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    z0 = data.qpos[2]
    data.ctrl[:] = data.qpos[7:]  # hold qpos0
    for _ in range(int(round(10.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
    up = data.xmat[model.body("pelvis").id].reshape(3, 3)[:, 2]
    assert abs(data.qpos[2] - z0) < 0.02
    assert up[2] > np.cos(np.radians(5.0))
    assert np.linalg.norm(data.qvel) < 0.05
    touch = data.sensordata
    assert touch.sum() == pytest.approx(model.body_mass.sum() * 9.81, rel=0.05)


def test_scaled_model_has_the_requested_bones(model):
    rng = np.random.default_rng(0)
    scales = rng.uniform(0.85, 1.15, len(BONES))
    scaled = humanoid.scaled_model(scales)
    assert (scaled.nq, scaled.nv, scaled.nu) == (model.nq, model.nv, model.nu)
    np.testing.assert_allclose(humanoid.model_bone_lengths(scaled), scales * humanoid.model_bone_lengths(model), rtol=1e-9)
    data = mujoco.MjData(scaled)
    mujoco.mj_kinematics(scaled, data)
    assert data.site_xpos[humanoid.keypoint_site_ids(scaled)][:, 2].min() == pytest.approx(0.0, abs=1e-9)


def test_uniform_scale_scales_mass_by_volume(model):
    scaled = humanoid.scaled_model(np.full(len(BONES), 1.1))
    assert scaled.body_mass.sum() == pytest.approx(model.body_mass.sum() * 1.1**3, rel=1e-6)
    assert scaled.body_inertia[1:].sum() == pytest.approx(model.body_inertia[1:].sum() * 1.1**5, rel=1e-6)


def test_bone_scales_from_the_models_own_keypoints(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    kp = data.site_xpos[humanoid.keypoint_site_ids(model)][None]
    np.testing.assert_allclose(humanoid.bone_scales_from_positions(kp * 1.08, model), 1.08, rtol=1e-9)
    with pytest.raises(RetargetError, match="expected 0.5..2.0x"):
        humanoid.bone_scales_from_positions(kp * 100.0, model)  # centimetres


def test_bad_inputs_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        humanoid.load_model(tmp_path / "missing.xml")
    with pytest.raises(ConfigError, match="bone scales"):
        humanoid.scaled_model(np.ones(3))


def test_interpolate_qpos_is_linear_between_frames_with_unit_quaternions(model):
    q = np.tile(model.qpos0, (3, 1))
    q[:, 3:7] = [1.0, 0.0, 0.0, 0.0]
    q[1, 3:7] = [0.0, 0.0, 0.0, 1.0]  # half a turn about z from frame 0's identity
    q[:, 7] = [0.0, 0.4, -0.2]
    out = humanoid.interpolate_qpos(model, q, np.array([0.0, 0.5, 1.25, 2.0]))
    np.testing.assert_array_equal(out[[0, 3]], q[[0, 2]])  # whole frames come back exactly
    assert out[1, 7] == pytest.approx(0.2) and out[2, 7] == pytest.approx(0.4 - 0.25 * 0.6)
    # the plain average of the two quaternions has norm 0.71: renormalised it is a unit quaternion again
    np.testing.assert_allclose(out[1, 3:7], [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:7], axis=1), 1.0)
