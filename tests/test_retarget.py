"""The retarget package: torch FK vs MuJoCo, joint maps, the whole-sequence solve, Reference I/O, CLI."""

from __future__ import annotations

import importlib
import json

import mujoco
import numpy as np
import pytest
import torch

import retarget
from emosim import humanoid
from emosim.constants import HUMANOID_JOINTS, JOINT_NAMES, UPPER_BODY_JOINTS
from emosim.data.clip import Clip
from emosim.data.synth import synth_clip
from emosim.errors import ConfigError, DataError, RetargetError
from retarget import Reference, RetargetConfig, TorchKinematics, evaluate, load_joint_map
from retarget.fk import matrix_to_quat, quat_to_matrix
from emosim.contact import skate_mps
from retarget.pipeline import finite_difference_qvel

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return humanoid.load_model()


def _random_qpos(model: mujoco.MjModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    qpos = np.tile(model.qpos0, (n, 1))
    qpos[:, :3] = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    lo, hi = model.jnt_range[1:].T
    qpos[:, 7:] = rng.uniform(lo, hi, size=(n, len(lo)))
    return qpos


def _mujoco_sites(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    out = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out.append(data.site_xpos.copy())
    return np.array(out)


# ---------------------------------------------------------------------------- FK
def test_public_api_imports():
    for name in retarget.__all__:
        assert getattr(retarget, name) is not None
    importlib.import_module("emosim.cli.retarget_cmd")


def test_torch_fk_matches_mujoco(model):
    qpos = _random_qpos(model, 32, seed=0)
    fk = TorchKinematics(model)
    ours = fk.positions_from_qpos(torch.as_tensor(qpos)).numpy()
    np.testing.assert_allclose(ours, _mujoco_sites(model, qpos), atol=1e-6)


def test_torch_fk_axes_match_mujoco(model):
    qpos = _random_qpos(model, 4, seed=1)
    fk = TorchKinematics(model)
    q = torch.as_tensor(qpos)
    _, _, axis, anchor = fk.frames_and_axes(q[:, :3], quat_to_matrix(q[:, 3:7]), q[:, 7:])
    data = mujoco.MjData(model)
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(axis[t].numpy(), data.xaxis[1:], atol=1e-9)
        np.testing.assert_allclose(anchor[t].numpy(), data.xanchor[1:], atol=1e-9)


def test_torch_fk_matches_a_scaled_model():
    scales = np.random.default_rng(2).uniform(0.8, 1.2, 25)
    scaled = humanoid.scaled_model(scales)
    qpos = _random_qpos(scaled, 8, seed=3)
    ours = TorchKinematics(scaled).positions_from_qpos(torch.as_tensor(qpos)).numpy()
    np.testing.assert_allclose(ours, _mujoco_sites(scaled, qpos), atol=1e-6)


def test_quaternion_round_trip():
    rng = np.random.default_rng(4)
    quat = rng.normal(size=(16, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat *= np.sign(quat[:, :1])
    back = matrix_to_quat(quat_to_matrix(torch.as_tensor(quat)).numpy())
    np.testing.assert_allclose(back, quat, atol=1e-9)


# ----------------------------------------------------------------- joint maps
def test_packaged_maps_load():
    full = load_joint_map("full")
    upper = load_joint_map("upper")
    assert tuple(k.joint for k in full.keypoints) == JOINT_NAMES
    assert tuple(k.joint for k in upper.keypoints) == UPPER_BODY_JOINTS
    assert set(upper.held_joints) <= set(HUMANOID_JOINTS) and "right_knee_flexion" in upper.held_joints
    assert all(w > 0 for w in full.weights)


def _write_map(tmp_path, **changes):
    raw = json.loads((retarget.joint_map.MAPS_DIR / "full.json").read_text())
    raw.update(changes)
    path = tmp_path / "map.json"
    path.write_text(json.dumps(raw))
    return path, raw


def test_bad_maps_are_refused(tmp_path):
    path, raw = _write_map(tmp_path)
    raw["keypoints"][0]["site"] = "kp_nowhere"
    path.write_text(json.dumps(raw))
    with pytest.raises(ConfigError, match="unknown site 'kp_nowhere'"):
        load_joint_map(path)
    raw["keypoints"][0]["site"] = "kp_pelvis"
    raw["keypoints"] = raw["keypoints"][1:]
    path.write_text(json.dumps(raw))
    with pytest.raises(ConfigError, match="joints must be the full view"):
        load_joint_map(path)
    path.write_text('{"name": "x",\n "view": }')
    with pytest.raises(ConfigError, match=r"map.json:2: invalid JSON"):
        load_joint_map(path)
    with pytest.raises(ConfigError, match="no such map"):
        load_joint_map("sideways")


def test_config_is_validated():
    with pytest.raises(ConfigError, match="unknown calibration mode 'scale'"):
        RetargetConfig(calibrate="scale")
    with pytest.raises(ConfigError, match="w_smooth"):
        RetargetConfig(w_smooth=-1.0)
    with pytest.raises(ConfigError, match="w_sole_flat"):
        RetargetConfig(w_sole_flat=-1.0)
    assert RetargetConfig.fast().iterations < RetargetConfig().iterations


# ------------------------------------------------------------------- solving
def _own_keypoint_clip(model: mujoco.MjModel, n: int = 12) -> tuple[Clip, np.ndarray]:
    """The model's own keypoints over a small standing motion (arms and trunk move, feet planted)."""
    t = np.arange(n) / 120.0
    qpos = np.tile(model.qpos0, (n, 1))
    names = list(HUMANOID_JOINTS)
    qpos[:, 7 + names.index("right_elbow_flexion")] = 0.6 + 0.3 * np.sin(2 * np.pi * t)
    qpos[:, 7 + names.index("left_shoulder_flexion")] = 0.4 * np.sin(2 * np.pi * t)
    qpos[:, 7 + names.index("thorax_flexion")] = 0.15
    qpos[:, 7 + names.index("neck_flexion")] = 0.2
    sites = _mujoco_sites(model, qpos)[:, humanoid.keypoint_site_ids(model)]
    return Clip(positions=sites, fps=120.0, source="own-keypoints"), qpos


def test_recovers_the_models_own_pose(model):
    clip, qpos = _own_keypoint_clip(model)
    ref = retarget.retarget(clip, config=RetargetConfig(calibrate="none"))
    assert ref.keypoint_error_m.max() < 2e-3
    names = list(HUMANOID_JOINTS)
    for joint in ("right_elbow_flexion", "left_shoulder_flexion", "thorax_flexion", "right_knee_flexion"):
        k = names.index(joint)
        np.testing.assert_allclose(ref.hinge_qpos[:, k], qpos[:, 7 + k], atol=0.03, err_msg=joint)
    np.testing.assert_allclose(ref.qpos[:, :3], qpos[:, :3], atol=3e-3)


@pytest.fixture(scope="module")
def walk_reference() -> tuple[Clip, Reference]:
    clip = synth_clip("joy", "walk", duration_s=0.5, seed=0)
    return clip, retarget.retarget(clip)


def test_synthetic_walk_meets_the_targets(walk_reference):
    clip, ref = walk_reference
    figures = evaluate(ref)
    assert ref.qpos.shape == (clip.n_frames, 47) and ref.qvel.shape == (clip.n_frames, 46)
    assert ref.site_positions_m.shape == (clip.n_frames, 26, 3)
    assert ref.contacts.shape == (clip.n_frames, 4) and ref.contacts.any()
    assert figures["mean_error_mm"] < 30.0
    assert figures["joints_out_of_range"] == 0
    assert figures["foot_skate_mps_mean"] < 0.02
    assert figures["penetration_mm_max"] < 5.0
    assert np.all(np.isfinite(ref.qpos)) and np.allclose(np.linalg.norm(ref.qpos[:, 3:7], axis=1), 1.0)


def test_reference_model_reproduces_the_sites(walk_reference):
    _, ref = walk_reference
    fitted = ref.model()
    sites = _mujoco_sites(fitted, ref.qpos[::7])[:, humanoid.keypoint_site_ids(fitted)]
    np.testing.assert_allclose(sites, ref.site_positions_m[::7], atol=1e-6)


def test_whole_sequence_is_smoother_than_frame_by_frame():
    clip = synth_clip("anger", "walk", duration_s=0.4, seed=1)
    smooth = retarget.retarget(clip, config=RetargetConfig.fast())
    per_frame = retarget.retarget(clip, config=RetargetConfig.fast(iterations=0))
    assert evaluate(smooth)["jitter_rad_s2_mean"] < evaluate(per_frame)["jitter_rad_s2_mean"]


def test_same_clip_same_result():
    clip = synth_clip("sadness", "stand", duration_s=0.2, seed=3)
    a = retarget.retarget(clip, config=RetargetConfig.fast())
    b = retarget.retarget(clip, config=RetargetConfig.fast())
    np.testing.assert_array_equal(a.qpos, b.qpos)


def test_upper_body_view_holds_the_legs():
    clip = synth_clip("pride", "stand", duration_s=0.3, seed=2).upper()
    ref = retarget.retarget(clip, config=RetargetConfig.fast())
    figures = evaluate(ref)
    legs = [HUMANOID_JOINTS.index(j) for j in load_joint_map("upper").held_joints]
    assert np.all(ref.hinge_qpos[:, legs] == 0.0)
    assert figures["mean_error_mm"] < 30.0 and figures["penetration_mm_max"] < 5.0
    up = quat_to_matrix(torch.as_tensor(np.array(ref.qpos[:, 3:7]))).numpy()[:, :, 2]
    assert np.all(up[:, 2] > 0.999)


def test_view_and_map_must_agree():
    clip = synth_clip("joy", "stand", duration_s=0.1).upper()
    with pytest.raises(RetargetError, match="for the full view"):
        retarget.retarget(clip, config=RetargetConfig.fast(joint_map="full"))


# ------------------------------------------------------------ reference + qvel
def test_reference_round_trip(tmp_path, walk_reference):
    _, ref = walk_reference
    path = ref.save(tmp_path / "ref.npz")
    back = Reference.load(path)
    for name in ("qpos", "qvel", "site_positions_m", "contacts", "keypoint_error_m", "bone_scales", "body_pos_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ref, name))
    assert back.fps == ref.fps and back.view == ref.view and back.config == ref.config
    with pytest.raises(DataError, match="no such reference"):
        Reference.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(DataError, match="not an emosim reference"):
        Reference.load(tmp_path / "other.npz")


def test_qvel_is_a_central_difference(model):
    qpos = np.tile(model.qpos0, (5, 1))
    qpos[:, 7] = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    qpos[:, 0] = np.linspace(0, 0.4, 5)
    qvel = finite_difference_qvel(model, qpos, fps=10.0)
    np.testing.assert_allclose(qvel[2, 6], (0.6 - 0.1) / 0.2)
    np.testing.assert_allclose(qvel[2, 0], 1.0)
    np.testing.assert_allclose(qvel[0, 6], (0.1 - 0.0) / 0.1)


def test_stance_skate_counts_only_planted_pairs():
    pts = np.zeros((4, 4, 3))
    pts[:, 0, 0] = [0.0, 0.1, 0.2, 0.3]  # moving at 1 m/s at fps 10
    contacts = np.zeros((4, 4), dtype=bool)
    assert skate_mps(pts, contacts, 10.0) == 0.0
    contacts[:, 0] = True
    contacts[:, 1] = True  # a still point in contact
    assert skate_mps(pts, contacts, 10.0) == pytest.approx(0.5)


# ------------------------------------------------------------------------ CLI
def test_cli_prints_the_figures(tmp_path, capsys):
    from emosim.cli.main import main

    clip_path = synth_clip("fear", "walk", duration_s=0.25).save(tmp_path / "clip.npz")
    out = tmp_path / "ref.npz"
    assert main(["retarget", str(clip_path), "--out", str(out), "--json", "--fast"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in ("frames", "mean_error_mm", "max_error_mm", "jitter_rad_s2_mean", "foot_skate_mps_mean", "penetration_mm_max", "frames_per_s"):
        assert key in figures
    assert Reference.load(out).n_frames == figures["frames"]
    assert json.loads(out.with_suffix(".json").read_text())["config"]["calibrate"] == "model"
    assert main(["retarget", str(tmp_path / "nope.npz"), "--out", str(out)]) == 2


# ------------------------------------------------------------------ real data
@pytest.mark.slow
@pytest.mark.realdata
def test_bandai_walk_meets_the_targets(bandai_dir):
    from emosim.data.loaders import load_clip

    clip = load_clip(bandai_dir / "dataset-1_walk_normal_001.bvh")
    figures = evaluate(retarget.retarget(clip))
    assert figures["mean_error_mm"] < 30.0
    assert figures["joints_out_of_range"] == 0
    assert figures["foot_skate_mps_mean"] < 0.02
    assert figures["penetration_mm_max"] < 5.0


def test_floor_height_is_calibrated_away():
    clip = synth_clip("neutral", "stand", duration_s=0.1, seed=4)
    raised = clip.replace(positions=clip.positions + np.array([0.0, 0.0, 0.3]))
    a = retarget.retarget(clip, config=RetargetConfig.fast())
    b = retarget.retarget(raised, config=RetargetConfig.fast())
    assert b.config["ground_z_m"] == pytest.approx(a.config["ground_z_m"] + 0.3, abs=1e-9)
    np.testing.assert_allclose(b.qpos, a.qpos, atol=1e-6)


def test_short_stance_runs_are_dropped():
    flags = np.array([[1, 0], [1, 1], [0, 0], [1, 1], [1, 1], [1, 1]], dtype=bool)
    out = retarget.contacts.drop_short_runs(flags, 3)
    np.testing.assert_array_equal(out[:, 0], [False, False, False, True, True, True])
    np.testing.assert_array_equal(out[:, 1], [False, False, False, True, True, True])


def test_a_clip_s_own_contacts_replace_stance_detection():
    clip = synth_clip("joy", "walk", duration_s=0.3, fps=30.0)
    detected = retarget.detect_stance(clip)
    own = ~detected  # labels the detector would never give: the clip's own must be what is used
    ref = retarget.retarget(clip.replace(contacts=own), config=RetargetConfig.fast(iterations=0, offset_rounds=0))
    np.testing.assert_array_equal(ref.contacts, own)
    plain = retarget.retarget(clip, config=RetargetConfig.fast(iterations=0, offset_rounds=0))
    np.testing.assert_array_equal(plain.contacts, detected)


@pytest.mark.parametrize("frames", [1, 2])
def test_very_short_clips(frames):
    clip = synth_clip("joy", "walk", duration_s=0.1)
    short = clip.replace(positions=clip.positions[:frames])
    ref = retarget.retarget(short, config=RetargetConfig.fast())
    assert ref.qpos.shape == (frames, 47) and np.all(np.isfinite(ref.qvel))
    assert evaluate(ref)["mean_error_mm"] < 30.0


def _sole_corner_heights(ref: Reference) -> np.ndarray:
    """(T, 16) heights of the foot and toe box bottom corners (solve.sole_points order), m."""
    from retarget.solve import sole_points

    fitted = ref.model()
    data = mujoco.MjData(fitted)
    points = sole_points(fitted)
    out = np.empty((ref.n_frames, len(points)))
    for t, q in enumerate(ref.qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(fitted, data)
        out[t] = [(data.xpos[b] + data.xmat[b].reshape(3, 3) @ local)[2] for b, local in points]
    return out


@pytest.mark.parametrize("emotion", ["sadness", "fear"])
def test_stance_feet_lie_flat(emotion):
    # Standing: every stance foot's eight sole corners (foot and toe box) sit on the floor,
    # not pitched about the heel and toe contact points (a pitched foot rocks in physics).
    clip = synth_clip(emotion, "stand", duration_s=1.0, fps=30.0)
    ref = retarget.retarget(clip, config=RetargetConfig.fast())
    assert ref.contacts.all()
    heights = _sole_corner_heights(ref)
    assert heights.max() < 4e-3 and heights.min() > -5e-3


def test_fitted_toes_stay_in_the_sole_plane():
    # The calibration offsets may move the toes along the foot, never below its sole: the
    # fitted model's toe box bottom and toe keypoint stay level with the foot box bottom.
    clip = synth_clip("sadness", "stand", duration_s=0.5, fps=30.0)
    ref = retarget.retarget(clip, config=RetargetConfig.fast())
    fitted = ref.model()
    data = mujoco.MjData(fitted)
    mujoco.mj_kinematics(fitted, data)  # qpos0: hinges at zero, sole level
    sole_z = []
    for side in ("right", "left"):
        for geom in (f"{side}_foot", f"{side}_toe"):
            g = fitted.geom(geom).id
            sole_z.append(data.geom_xpos[g, 2] - fitted.geom_size[g, 2])
        sole_z.append(data.site_xpos[fitted.site(f"kp_{side}_toe").id, 2])
    np.testing.assert_allclose(sole_z, sole_z[0], atol=1e-6)


def test_swing_clearance_ramps_from_stance():
    from retarget.solve import swing_clearance

    flags = np.zeros((10, 4), dtype=bool)
    flags[:3, 0] = True  # right heel down for frames 0-2
    flags[7:, 1] = True  # right toe down from frame 7
    flags[:, 2] = True  # left heel down throughout
    flags[5, 2] = False  # ... but for one frame: no foot in stance there, no clearance asked
    h = swing_clearance(flags, fps=10.0, clearance_m=0.012, lift_mps=0.04)
    np.testing.assert_allclose(h[:, 0], [0, 0, 0, 0.004, 0.008, 0, 0.004, 0, 0, 0])
    assert (h[:, :8] == h[:, :1]).all()  # all eight corners of the right foot and toe boxes
    assert not h[:, 8:].any()  # the left foot is in stance wherever the right one is


def test_swing_feet_clear_the_floor():
    # A walk whose toe targets are dragged down to the floor while the foot swings: without the
    # clearance rows the fitted toe boxes brush the floor (a corner within 5 mm, which the report
    # counts as touching) while moving; with them every corner of a swinging foot stays up.
    from emosim.constants import JOINT_INDEX
    from emosim.contact import CONTACT_TOL_M
    from retarget.solve import swing_clearance

    clip = synth_clip("sadness", "walk", duration_s=2.0, fps=30.0)
    flags = retarget.detect_stance(clip)
    pos = np.array(clip.positions)
    floor = np.percentile(pos[:, [JOINT_INDEX["RightToe"], JOINT_INDEX["LeftToe"]], 2], 2.0)
    for side, col in (("Right", 1), ("Left", 3)):
        swing = ~flags[:, col - 1] & ~flags[:, col]
        j = JOINT_INDEX[f"{side}Toe"]
        pos[swing, j, 2] = floor
    low = clip.replace(positions=pos, contacts=flags)
    cfg = RetargetConfig.fast()
    far = swing_clearance(flags, clip.fps, cfg.swing_clearance_m, cfg.swing_lift_mps) >= cfg.swing_clearance_m
    assert far.any()
    with_rows = _sole_corner_heights(retarget.retarget(low, config=cfg))
    without = _sole_corner_heights(retarget.retarget(low, config=cfg.replace(w_swing_clearance=0.0)))
    assert without[far].min() < CONTACT_TOL_M  # the dragged toes brush the floor
    assert with_rows[far].min() > CONTACT_TOL_M


def test_swing_clearance_auto_follows_the_clips_own_labels():
    # "auto": the rows are on for a clip that brings its stance labels (generated, feet locked to
    # them) and off where the retargeter detects stance on raw mocap; "on" / "off" everywhere.
    clip = synth_clip("joy", "walk", duration_s=0.3, fps=30.0)
    labelled = clip.replace(contacts=retarget.detect_stance(clip))
    fast = RetargetConfig.fast(iterations=0, offset_rounds=0)
    used = lambda c, mode: retarget.retarget(c, config=fast.replace(swing_clearance=mode)).config["w_swing_clearance"]  # noqa: E731
    assert used(labelled, "auto") == fast.w_swing_clearance > 0
    assert used(clip, "auto") == 0.0
    assert used(clip, "on") == fast.w_swing_clearance
    assert used(labelled, "off") == 0.0
    with pytest.raises(ConfigError, match="swing_clearance"):
        RetargetConfig(swing_clearance="sometimes")
