"""Rig maps: validation of the JSON files, the rules, and the CMU / Xsens maps on files we write."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from emosim.constants import BONES, JOINT_INDEX, JOINT_NAMES
from emosim.data.bvh import UNIT_TO_M, Bvh, BvhJoint, read_bvh, to_world_m, write_bvh
from emosim.data.loaders import RIGS, bvh_to_clip, detect_rig, load_clip
from emosim.data.rigmap import RIGS_DIR, RigMap, load_rig, load_rig_file, rig_names
from emosim.data.skeleton import bone_length_cv, bone_lengths, heading_angles
from emosim.errors import ConfigError, DataError

# ------------------------------------------------------------- test skeletons
# (name, parent, offset) in metres, Y up, the actor facing +Z with its left at
# +X (BVH's usual layout). A name ending in "_End" is an End Site.
CMU_SPEC = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (0.1, -0.08, 0.02)),
    ("LeftLeg", "LeftUpLeg", (0, -0.42, 0)), ("LeftFoot", "LeftLeg", (0, -0.41, 0)),
    ("LeftToeBase", "LeftFoot", (0, -0.06, 0.13)), ("LeftToeBase_End", "LeftToeBase", (0, 0, 0.05)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightUpLeg", "RHipJoint", (-0.1, -0.08, 0.02)),
    ("RightLeg", "RightUpLeg", (0, -0.42, 0)), ("RightFoot", "RightLeg", (0, -0.41, 0)),
    ("RightToeBase", "RightFoot", (0, -0.06, 0.13)), ("RightToeBase_End", "RightToeBase", (0, 0, 0.05)),
    ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 0.11, 0)), ("Spine1", "Spine", (0, 0.12, 0)),
    ("Neck", "Spine1", (0, 0.2, 0)), ("Neck1", "Neck", (0, 0.05, 0)), ("Head", "Neck1", (0, 0.05, 0)),
    ("Head_End", "Head", (0, 0.2, 0)),
    ("LeftShoulder", "Spine1", (0.03, 0.15, 0)), ("LeftArm", "LeftShoulder", (0.15, 0, 0)),
    ("LeftForeArm", "LeftArm", (0.28, 0, 0)), ("LeftHand", "LeftForeArm", (0.26, 0, 0)),
    ("LeftFingerBase", "LeftHand", (0.05, 0, 0)), ("LeftHandIndex1", "LeftFingerBase", (0.05, 0, 0)),
    ("LeftHandIndex1_End", "LeftHandIndex1", (0.04, 0, 0)),
    ("LThumb", "LeftHand", (0.02, 0, 0.03)), ("LThumb_End", "LThumb", (0.03, 0, 0.03)),
    ("RightShoulder", "Spine1", (-0.03, 0.15, 0)), ("RightArm", "RightShoulder", (-0.15, 0, 0)),
    ("RightForeArm", "RightArm", (-0.28, 0, 0)), ("RightHand", "RightForeArm", (-0.26, 0, 0)),
    ("RightFingerBase", "RightHand", (-0.05, 0, 0)), ("RightHandIndex1", "RightFingerBase", (-0.05, 0, 0)),
    ("RightHandIndex1_End", "RightHandIndex1", (-0.04, 0, 0)),
    ("RThumb", "RightHand", (-0.02, 0, 0.03)), ("RThumb_End", "RThumb", (-0.03, 0, 0.03)),
]
XSENS_SPEC = [
    ("Hips", None, (0, 0, 0)),
    ("Chest", "Hips", (0, 0.1, 0)), ("Chest2", "Chest", (0, 0.1, 0)), ("Chest3", "Chest2", (0, 0.1, 0)),
    ("Chest4", "Chest3", (0, 0.1, 0)), ("Neck", "Chest4", (0, 0.14, 0)), ("Head", "Neck", (0, 0.09, 0)),
    ("Head_End", "Head", (0, 0.17, 0)),
    ("RightCollar", "Chest4", (-0.03, 0.08, 0)), ("RightShoulder", "RightCollar", (-0.14, 0, 0)),
    ("RightElbow", "RightShoulder", (-0.3, 0, 0)), ("RightWrist", "RightElbow", (-0.25, 0, 0)),
    ("RightWrist_End", "RightWrist", (-0.18, 0, 0)),
    ("LeftCollar", "Chest4", (0.03, 0.08, 0)), ("LeftShoulder", "LeftCollar", (0.14, 0, 0)),
    ("LeftElbow", "LeftShoulder", (0.3, 0, 0)), ("LeftWrist", "LeftElbow", (0.25, 0, 0)),
    ("LeftWrist_End", "LeftWrist", (0.18, 0, 0)),
    ("RightHip", "Hips", (-0.09, 0, 0)), ("RightKnee", "RightHip", (0, -0.42, 0)),
    ("RightAnkle", "RightKnee", (0, -0.41, 0)), ("RightToe", "RightAnkle", (0, -0.07, 0.13)),
    ("RightToe_End", "RightToe", (0, 0, 0.05)),
    ("LeftHip", "Hips", (0.09, 0, 0)), ("LeftKnee", "LeftHip", (0, -0.42, 0)),
    ("LeftAnkle", "LeftKnee", (0, -0.41, 0)), ("LeftToe", "LeftAnkle", (0, -0.07, 0.13)),
    ("LeftToe_End", "LeftToe", (0, 0, 0.05)),
]
# Y-up -> Z-up file: renaming the axes of every channel and offset gives a
# file whose forward kinematics is the Y-up one seen in the project frame.
_Y_TO_Z = {"X": "Y", "Y": "Z", "Z": "X"}


def skeleton_bvh(spec, unit: str = "cm", up: str = "y", seed: int = 0, n_frames: int = 60, fps: float = 30.0,
                 rotation_order: str = "ZYX", amplitude_deg: float = 12.0, speed_mps: float = 1.2,
                 all_six: bool = False, root_height_m: float = 0.95) -> Bvh:
    """A BVH of `spec` walking towards its front at `speed_mps`, joints swinging smoothly.

    `all_six`: every joint has 6 channels, the translations constant and equal
    to the offsets (as Bandai writes them).
    """
    rng = np.random.default_rng(seed)
    scale = 1.0 / UNIT_TO_M[unit]
    names = [s[0] for s in spec]
    t = (np.arange(n_frames) / fps)[:, None]
    joints, cols = [], []
    for name, parent, offset in spec:
        p = -1 if parent is None else names.index(parent)
        off = tuple(float(v) * scale for v in offset)
        if name.endswith("_End"):
            joints.append(BvhJoint(name, p, off, (), True))
            continue
        rot = tuple(f"{a}rotation" for a in rotation_order)
        wave = amplitude_deg * np.sin(2 * np.pi * (rng.uniform(0.4, 1.0, 3) * t + rng.uniform(0, 1, 3)))
        if p < 0:
            joints.append(BvhJoint(name, p, off, ("Xposition", "Yposition", "Zposition") + rot))
            root = np.concatenate([0 * t, 0 * t + root_height_m, speed_mps * t], axis=1) * scale
            cols.append(np.concatenate([root, 0.2 * wave], axis=1))
        elif all_six:
            joints.append(BvhJoint(name, p, off, ("Xposition", "Yposition", "Zposition") + rot))
            cols.append(np.concatenate([np.broadcast_to(off, (n_frames, 3)), wave], axis=1))
        else:
            joints.append(BvhJoint(name, p, off, rot))
            cols.append(wave)
    if up == "z":
        perm = [2, 0, 1]  # new (x, y, z) = old (z, x, y)
        joints = [dataclasses.replace(j, offset=tuple(j.offset[k] for k in perm),
                                       channels=tuple(_Y_TO_Z[c[0]] + c[1:] for c in j.channels)) for j in joints]
    return Bvh(tuple(joints), 1.0 / fps, np.concatenate(cols, axis=1), "synthetic")


# ---------------------------------------------------------------- shipped rigs
def test_the_shipped_rigs_are_the_known_ones():
    assert RIGS and set(RIGS) == set(rig_names())


@pytest.mark.parametrize("name", sorted(RIGS))
def test_every_shipped_rig_loads_with_a_rule_per_joint(name):
    rig = load_rig(name)
    assert isinstance(rig, RigMap) and rig.name == name
    assert len(rig.rules) == len(JOINT_NAMES)
    assert rig.detect, f"rig {name} has no detection names"
    # a skeleton with the names the rig reads and detects by is matched; one without a detection name is not
    names = sorted(set(rig.source_names) | set(rig.detect))
    assert rig.matches(names) and not rig.matches([n for n in names if n != rig.detect[0]])


def test_rigs_are_frozen():
    rig = load_rig("bandai")
    with pytest.raises(AttributeError):
        rig.name = "x"  # type: ignore[misc]


def test_unknown_rig_name():
    with pytest.raises(ConfigError, match="unknown rig 'mixamo'; expected one of bandai, cmu, emosim, xsens"):
        load_rig("mixamo")


@pytest.mark.parametrize("spec,rig,unit,up", [
    (CMU_SPEC, "cmu", "cmu", "y"), (CMU_SPEC, "cmu", "cm", "z"), (CMU_SPEC, "cmu", "inch", "y"),
    (XSENS_SPEC, "xsens", "cm", "y"), (XSENS_SPEC, "xsens", "m", "z"), (XSENS_SPEC, "xsens", "mm", "y"),
])
def test_cmu_and_xsens_maps_on_written_files(tmp_path, spec, rig, unit, up):
    bvh = skeleton_bvh(spec, unit=unit, up=up, seed=len(spec), rotation_order="ZYX" if rig == "cmu" else "YXZ")
    path = write_bvh(tmp_path / f"{rig}.bvh", bvh)
    parsed = read_bvh(path)
    assert detect_rig(parsed).name == rig
    clip, unit_used, up_used = bvh_to_clip(parsed)
    assert (unit_used, up_used) == (unit, up)
    # Joints mapped by name are exactly the source joints, in metres, Z up.
    fk = to_world_m(parsed.positions(), unit, up)
    names = load_rig(rig)
    for j, rule in zip(JOINT_NAMES, names.rules):
        if rule.kind == "name":
            np.testing.assert_allclose(clip.positions[:, JOINT_INDEX[j]], fk[:, parsed.index(rule.sources[0])], atol=1e-6)
    # Rules keep a rigid skeleton rigid, except where one emosim bone spans
    # several source bones: CMU's neck (Neck > Neck1 > Head). Its hand tips
    # are "rigid" rules, so finger motion does not bend the hand.
    lengths = bone_lengths(clip.positions)
    cv = lengths.std(axis=0) / lengths.mean(axis=0)
    flexible = [k for k, (_, c) in enumerate(BONES) if rig == "cmu" and JOINT_NAMES[c] == "Head"]
    assert np.delete(cv, flexible).max() < 1e-6
    assert bone_length_cv(clip.positions) < 0.01
    head_z = clip.positions[:, JOINT_INDEX["Head"], 2] - clip.positions[:, JOINT_INDEX["LeftFoot"], 2]
    assert 1.0 < head_z.mean() < 1.6
    # The actor walks towards its front: after canonicalising, that is +X.
    canon = load_clip(path)
    assert abs(heading_angles(canon.positions[:1])[0]) < 1e-6
    travel = canon.positions[-1, 0] - canon.positions[0, 0]
    assert travel[0] > 0.5 and abs(travel[1]) < travel[0]  # frame 0 heading includes the spine twist


def test_unit_and_up_overrides_win(tmp_path):
    path = write_bvh(tmp_path / "x.bvh", skeleton_bvh(XSENS_SPEC, unit="cm"))
    auto = load_clip(path)
    forced = load_clip(path, unit="m")  # wrong on purpose: 100x larger
    assert np.ptp(forced.positions[..., 2]) == pytest.approx(100 * np.ptp(auto.positions[..., 2]), rel=1e-6)
    with pytest.raises(DataError, match="expected one of"):
        load_clip(path, unit="furlong")


def test_unknown_skeleton_lists_known_rigs(tmp_path):
    spec = [("root", None, (0, 0, 0)), ("a", "root", (0, 0.5, 0)), ("a_End", "a", (0, 0.5, 0))]
    path = write_bvh(tmp_path / "odd.bvh", skeleton_bvh(spec))
    with pytest.raises(DataError, match=r"unknown BVH rig .*known rigs are bandai, cmu, xsens, emosim"):
        load_clip(path)


def test_rig_missing_joints_named(tmp_path):
    spec = [s for s in XSENS_SPEC if not s[0].startswith("LeftToe")]
    path = write_bvh(tmp_path / "x.bvh", skeleton_bvh(spec))
    with pytest.raises(DataError, match="rig 'xsens' needs joints LeftToe that the file lacks; it has Hips, "):
        load_clip(path, rig="xsens")


# --------------------------------------------------------------------- rules
def _emosim_rig_with(tmp_path, **rules) -> RigMap:
    data = json.loads((RIGS_DIR / "emosim.json").read_text())
    data["joints"].update(rules)
    path = tmp_path / "custom.json"
    path.write_text(json.dumps(data))
    return load_rig_file(path)


def _pose(T: int = 5, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(T, len(JOINT_NAMES), 3))
    rot = np.broadcast_to(np.eye(3), (T, len(JOINT_NAMES), 3, 3))
    return pos, rot


def test_extend_rules(tmp_path):
    pos, rot = _pose()
    i = JOINT_INDEX
    rig = _emosim_rig_with(tmp_path, HeadTop={"extend": ["Neck", "Head"], "k": 0.5})
    out = rig.apply(pos, rot, JOINT_NAMES, 0.01)
    np.testing.assert_allclose(out[:, i["HeadTop"]], pos[:, i["Head"]] + 0.5 * (pos[:, i["Head"]] - pos[:, i["Neck"]]))
    rig = _emosim_rig_with(tmp_path, HeadTop={"extend": ["Neck", "Head"], "length_m": 0.2})
    out = rig.apply(pos, rot, JOINT_NAMES, 0.01)  # file in cm: 0.2 m = 20 units
    np.testing.assert_allclose(np.linalg.norm(out[:, i["HeadTop"]] - pos[:, i["Head"]], axis=-1), 20.0)


def test_along_rule_is_arc_length_fraction(tmp_path):
    pos, rot = _pose()
    i = JOINT_INDEX
    pos[:, i["Pelvis"]], pos[:, i["L3"]], pos[:, i["T8"]] = [0, 0, 0], [0, 0, 1], [0, 3, 1]  # lengths 1 then 3
    rig = _emosim_rig_with(tmp_path, L5={"along": ["Pelvis", "L3", "T8"], "t": 0.5},
                           T12={"along": ["Pelvis", "L3", "T8"], "t": 0.125})
    out = rig.apply(pos, rot, JOINT_NAMES, 1.0)
    np.testing.assert_allclose(out[:, i["L5"]], np.broadcast_to([0, 1, 1], (5, 3)), atol=1e-12)
    np.testing.assert_allclose(out[:, i["T12"]], np.broadcast_to([0, 0, 0.5], (5, 3)), atol=1e-12)


def test_local_rule_follows_the_joint_rotation(tmp_path):
    pos, _ = _pose()
    i = JOINT_INDEX
    rot = np.broadcast_to(np.eye(3), pos.shape[:2] + (3, 3)).copy()
    rot[:, i["Head"]] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 deg about Z: local +X -> world +Y
    rig = _emosim_rig_with(tmp_path, HeadTop={"local": "Head", "offset_m": [0.2, 0, 0]})
    out = rig.apply(pos, rot, JOINT_NAMES, 0.01)
    np.testing.assert_allclose(out[:, i["HeadTop"]] - pos[:, i["Head"]], np.broadcast_to([0, 20, 0], (5, 3)), atol=1e-12)


def test_rigid_rule_is_the_rest_offset_carried_by_the_joint(tmp_path):
    pos, _ = _pose()
    i = JOINT_INDEX
    rest = np.zeros((len(JOINT_NAMES), 3))
    rest[i["Head"]], rest[i["HeadTop"]] = [0, 0, 10], [0, 3, 14]  # 3 forward, 4 up of the head at rest
    rot = np.broadcast_to(np.eye(3), pos.shape[:2] + (3, 3)).copy()
    rot[:, i["Head"]] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 deg about Z: local +Y -> world -X
    rig = _emosim_rig_with(tmp_path, HeadTop={"rigid": ["Head", "HeadTop"]})
    out = rig.apply(pos, rot, JOINT_NAMES, 0.01, rest_positions=rest)
    np.testing.assert_allclose(out[:, i["HeadTop"]] - pos[:, i["Head"]], np.broadcast_to([-3, 0, 4], (5, 3)), atol=1e-12)
    with pytest.raises(DataError, match="'rigid' rules, which need the rest pose"):
        rig.apply(pos, rot, JOINT_NAMES, 0.01)


# ---------------------------------------------------------------- validation
BAD_RIGS = [
    ({"joints": {**{n: n for n in JOINT_NAMES}, "Tail": "x"}}, "unknown joint 'Tail'; expected one of Pelvis"),
    ({"joints": {n: n for n in JOINT_NAMES if n != "L5"}}, "no rule for joint(s) L5"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "L5": {"along": ["a", "b"], "t": 1.5}}}, "'L5': t = 1.5; expected a number in [0.0, 1.0]"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "L5": {"along": ["a"], "t": 0.5}}}, "along lists 1 names; expected at least 2"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "L5": {"along": ["a", "b"]}}}, "'along' rule needs 't'"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": {"extend": ["a", "b"], "k": 1, "length_m": 1}}},
     "exactly one of 'k', 'length_m'"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": {"extend": ["a", "b"], "kk": 1}}}, "unknown key 'kk'"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": {"local": "a", "offset_m": [1, 2]}}}, "offset_m = [1, 2]; expected [x, y, z]"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": {"mirror": "a"}}}, "expected exactly one of 'along', 'extend', 'local', 'rigid'"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": {"rigid": ["a"]}}}, "rigid lists 1 names; expected 2"),
    ({"joints": {**{n: n for n in JOINT_NAMES}, "HeadTop": 3}}, "'HeadTop': 3; expected a source joint name"),
    ({"unit": "furlong", "joints": {n: n for n in JOINT_NAMES}}, "unit = 'furlong'; expected one of m, cm, mm, inch, cmu"),
    ({"up": "x", "joints": {n: n for n in JOINT_NAMES}}, "up = 'x'; expected one of y, z"),
    ({"joint": {}}, "unknown key 'joint'"),
    ({}, "missing 'joints'"),
]


@pytest.mark.parametrize("data,words", BAD_RIGS, ids=[w[:30] for _, w in BAD_RIGS])
def test_bad_rig_files_name_file_key_and_options(tmp_path, data, words):
    path = tmp_path / "bad_rig.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError) as info:
        load_rig_file(path)
    assert str(path) in str(info.value) and words in str(info.value), str(info.value)


def test_rig_file_not_json(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"joints": ')
    with pytest.raises(ConfigError, match=r"broken.json: invalid JSON at line 1"):
        load_rig_file(path)
