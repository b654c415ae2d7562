"""Rig inference: skeletons in 15 naming styles convert with no map; inference agrees with the shipped maps;
with the names gone the hierarchy decides; fuzzed hierarchies give a clip or a typed error."""

from __future__ import annotations

import collections
import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from emosim.constants import FOOT_INDICES, JOINT_INDEX, JOINT_NAMES
from emosim.data.bvh import format_bvh, parse_bvh, read_bvh, write_bvh
from emosim.data.loaders import bvh_to_clip, load_bvh_with_rig, resolved_bvh_to_clip
from emosim.data.rigresolve import find_shipped_rig, resolve_rig
from emosim.data.rigtree import RigTree
from emosim.data.skeleton import bone_lengths, heading_angles
from emosim.errors import EmosimError
from rig_specs import CONVENTIONS, bone_along_x, from_named_ends, spec_bvh
from test_bandai import BANDAI_SPEC
from test_rigmap import CMU_SPEC, XSENS_SPEC

I = JOINT_INDEX
# The source joint each convention's key joints must read (None: interpolated, as its hierarchy has none there).
KEYS = ("T8", "Neck", "Head", "HeadTop", "LeftShoulder", "LeftUpperArm", "LeftHand", "RightHand", "LeftUpperLeg",
        "LeftFoot", "LeftToe")
EXPECT = {
    "mixamo": ["mixamorig:" + n for n in ("Spine2", "Neck", "Head", "HeadTop_End", "LeftShoulder", "LeftArm",
                                            "LeftHand", "RightHand", "LeftUpLeg", "LeftFoot", "LeftToeBase")],
    "cmu": ["Spine1", "Neck1", "Head", "Head_End", None, "LeftArm", "LeftHand", "RightHand", "LeftUpLeg", "LeftFoot",
            "LeftToeBase"],
    "lafan1": ["Spine2", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftHand", "RightHand", "LeftUpLeg",
               "LeftFoot", "LeftToe"],
    "xsens": ["T8", "Neck", "Head", "Head_End", "LeftShoulder", "LeftUpperArm", "LeftHand", "RightHand",
              "LeftUpperLeg", "LeftFoot", "LeftToe"],
    "rokoko": ["Spine4", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftHand", "RightHand", "LeftThigh",
               "LeftFoot", "LeftToe"],
    "neuron": ["Spine2", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftHand", "RightHand", "LeftUpLeg",
               "LeftFoot", "LeftFoot_End"],
    "motive": ["Skeleton1_" + n for n in ("Chest", "Neck", "Head", "Head_End", "LShoulder", "LUArm", "LHand", "RHand",
                                            "LThigh", "LFoot", "LToe")],
    "vicon": ["Actor1:" + n for n in ("Spine3", "Neck", "Head", "HeadEnd", "LeftShoulder", "LeftArm", "LeftHand",
                                        "RightHand", "LeftUpLeg", "LeftFoot", "LeftToeBase")],
    "truebones": ["chest", "neck", "head", "head_End", "lCollar", "lShldr", "lHand", "rHand", "lThigh", "lFoot", "lToe"],
    "sfu": ["Spine1", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftHand", "RightHand", "LeftUpLeg",
            "LeftFoot", "LeftToe"],
    "motionbuilder19": ["Chest", "Neck", "Head", "Head_End", "LeftCollar", "LeftShoulder", "LeftWrist", "RightWrist",
                        "LeftHip", "LeftAnkle", "LeftAnkle_End"],
    "blender": ["chest", "neck", "head", "head_End", "shoulder.L", "upper_arm.L", "hand.L", "hand.R", "thigh.L",
                "foot.L", "toe.L"],
    "biped": ["Bip01 Neck", None, "Bip01 Head", "Bip01 HeadNub", "Bip01 L Clavicle", "Bip01 L UpperArm",
              "Bip01 L Hand", "Bip01 R Hand", "Bip01 L Thigh", "Bip01 L Foot", "Bip01 L Toe0"],
    "humanik": ["Character1_" + n for n in ("Spine3", "Neck", "Head", "Head_End", "LeftShoulder", "LeftArm",
                                              "LeftHand", "RightHand", "LeftUpLeg", "LeftFoot", "LeftToeBase")],
    "unreal": ["spine_03", "neck_01", "head", "head_End", "clavicle_l", "upperarm_l", "hand_l", "hand_r", "thigh_l",
               "foot_l", "ball_l"],
}


def _write(tmp_path, name: str, **kwargs):
    build, unit, up, yaw = CONVENTIONS[name]
    return write_bvh(tmp_path / f"{name}.bvh", spec_bvh(build(), unit, up, yaw, **kwargs)), unit, up


def test_the_conventions_cover_what_the_issue_asks():
    assert len(CONVENTIONS) >= 8 and set(EXPECT) == set(CONVENTIONS)
    joints = {n: sum(1 for j in spec_bvh(CONVENTIONS[n][0]()).joints if not j.end_site) for n in CONVENTIONS}
    assert joints["motionbuilder19"] == 19 and joints["mixamo"] >= 60
    assert all(n.startswith("mixamorig:") for n, _, _ in CONVENTIONS["mixamo"][0]() if n)
    assert not any("Toe" in (n or "") for n, _, _ in CONVENTIONS["motionbuilder19"][0]())


@pytest.mark.parametrize("name", list(CONVENTIONS))
def test_convention_converts_with_no_map(tmp_path, name):
    path, unit, up = _write(tmp_path, name, seed=1)
    bvh = read_bvh(path)
    # CMU has a shipped map (it wins when nothing is asked); ask for inference to test it here too.
    assert (find_shipped_rig(bvh) is not None) == (name == "cmu")
    clip, resolved = load_bvh_with_rig(path, rig="infer" if name == "cmu" else None)
    assert resolved.origin == "inferred" and (resolved.unit, resolved.up) == (unit, up)
    got = [resolved.rig.rules[I[k]].sources[0] if resolved.rig.rules[I[k]].kind == "name" else None for k in KEYS]
    assert dict(zip(KEYS, got)) == dict(zip(KEYS, EXPECT[name]))
    pos = clip.positions
    lengths = bone_lengths(pos)
    assert (lengths.std(axis=0) / lengths.mean(axis=0)).max() < 1e-6  # every bone rigid
    assert lengths.min() > 0.02  # no joint collapsed onto another
    # Frame 0 is the rest T-pose: facing +X, the left hand at +Y, feet on the floor.
    assert abs(heading_angles(pos[:1])[0]) < 1e-9
    assert pos[0, I["LeftHand"], 1] > 0.5 > -0.5 > pos[0, I["RightHand"], 1]
    assert pos[0, I["LeftFoot"], 1] > 0.03 > -0.03 > pos[0, I["RightFoot"], 1]
    assert abs(pos[0, I["LeftHand"], 2] - pos[0, I["LeftUpperArm"], 2]) < 0.05  # arms level, as posed
    feet = pos[0, list(FOOT_INDICES), 2]
    assert -0.02 < feet.min() and feet.max() < 0.15
    assert 0.05 < pos[0, I["LeftToe"], 0] - pos[0, I["LeftFoot"], 0] < 0.2  # toes point forward
    assert 1.35 < pos[0, I["Head"], 2] < 1.7 and 0.85 < pos[0, I["Pelvis"], 2] < 1.05
    travel = pos[-1, I["Pelvis"]] - pos[0, I["Pelvis"]]
    assert travel[0] > 0.4 and abs(travel[1]) < 0.5 * travel[0]  # it walked towards its front
    lines = resolved.report_lines()
    assert len(lines) == 1 + len(resolved.notes) + 26 and all(" <- " in l for l in lines[-26:])


# ------------------------------------------------------- inference vs the maps
def _clips(bvh, rigs=("infer",)):
    fk = bvh.forward_kinematics()
    tree = RigTree.from_bvh(bvh, fk)
    return [resolved_bvh_to_clip(bvh, resolve_rig(bvh, r, tree=tree), fk).positions for r in rigs]


@pytest.mark.parametrize("spec,rig,unit", [
    (from_named_ends(CMU_SPEC), "cmu", "cmu"),
    (CONVENTIONS["cmu"][0](), "cmu", "inch"),
    (from_named_ends(XSENS_SPEC), "xsens", "cm"),
], ids=["cmu-test-spec", "cmu-zero-offsets", "xsens"])
def test_inference_gives_the_maps_joints(spec, rig, unit):
    bvh = parse_bvh(format_bvh(spec_bvh(spec, unit, seed=5)), rig)
    by_map, inferred = _clips(bvh, (rig, "infer"))
    np.testing.assert_allclose(inferred, by_map, atol=1e-9)


def test_inference_gives_the_bandai_map_on_bandai_bone_axes():
    # Bandai's rest pose has every bone along local +X (-X on the right); its map puts HeadTop and the
    # hand tips along those axes, so a test file must have them too.
    bvh = parse_bvh(format_bvh(bone_along_x(spec_bvh(from_named_ends(BANDAI_SPEC), "cm", seed=6))), "bandai-axes")
    assert find_shipped_rig(bvh).name == "bandai"
    by_map, inferred = _clips(bvh, ("bandai", "infer"))
    np.testing.assert_allclose(inferred, by_map, atol=1e-9)
    assert "rest pose is no standing pose" in " ".join(resolve_rig(bvh, "infer").notes)


@pytest.mark.slow
def test_real_bandai_files_give_the_same_clip_by_inference(bandai_dir):
    worst = {}
    for path in sorted(bandai_dir.glob("*.bvh")):
        by_map, inferred = _clips(read_bvh(path), ("bandai", "infer"))
        worst[path.name] = float(np.abs(inferred - by_map).max())
    name = max(worst, key=worst.get)
    print(f"\ninference vs the Bandai map over {len(worst)} files: max {worst[name] * 1000:.2e} mm ({name})")
    assert worst and worst[name] < 1e-3  # cm files: 1e-3 m = 1 mm


# ------------------------------------------------ the hierarchy where names fail
def _renamed(spec):
    new = {n: f"j{k}" for k, (n, _, _) in enumerate(spec) if n is not None}
    return [(new.get(n), new.get(p), o) for n, p, o in spec]


@pytest.mark.parametrize("name", ["lafan1", "xsens", "neuron", "motionbuilder19", "truebones", "unreal", "rokoko"])
def test_without_names_the_hierarchy_gives_the_same_clip(name):
    build, unit, up, yaw = CONVENTIONS[name]
    named = spec_bvh(build(), unit, up, yaw, seed=2)
    nameless = dataclasses.replace(spec_bvh(_renamed(build()), unit, up, yaw), motion=named.motion)
    a, b = bvh_to_clip(named, "infer")[0], bvh_to_clip(nameless, "infer")[0]
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9)
    notes = " ".join(resolve_rig(nameless).notes)
    assert "limbs from the hierarchy" in notes and "forward is where the feet point" in notes


def test_without_names_end_joints_are_read_as_the_last_joint():
    # Mixamo's HeadTop_End is a joint; only its name says it is the top of the head, not the head.
    build, unit, up, yaw = CONVENTIONS["mixamo"]
    named = spec_bvh(build(), unit, up, yaw, seed=2)
    nameless = dataclasses.replace(spec_bvh(_renamed(build()), unit, up, yaw), motion=named.motion)
    a, b = bvh_to_clip(named, "infer")[0].canonicalise(), bvh_to_clip(nameless, "infer")[0].canonicalise()
    differ = {JOINT_NAMES[k] for k in np.flatnonzero(np.abs(a.positions - b.positions).max(axis=(0, 2)) > 1e-6)}
    assert differ == {"Head", "HeadTop"}
    assert b.positions[0, I["LeftHand"], 1] > 0.5  # sides still right


# --------------------------------------------------------------------- fuzzing
_WORDS = ("LeftHand", "RightFoot", "Spine", "Head", "Neck", "LeftArm", "Hips", "RightUpLeg", "LeftShoulder", "Toe",
          "Twist", "End", "L", "R", "Chest", "q")


def _mutate(spec, rng: np.random.Generator, extra: int, rename: float, shuffle: bool = True):
    """Extra joints (splits, zero-offset joints, twigs, a root above), names replaced, siblings reordered."""
    spec = list(spec)
    for _ in range(extra):
        k = int(rng.integers(len(spec)))
        n, p, o = spec[k]
        new, kind = f"x{k}_{len(spec)}", int(rng.integers(4))
        if kind == 0 and p is not None:  # a joint in the middle of a bone
            f = float(rng.uniform(0, 1))
            spec[k] = (n, new, tuple(f * v for v in o))
            spec.insert(k, (new, p, tuple((1 - f) * v for v in o)))
        elif kind == 1 and p is not None and n is not None:  # a zero-offset joint in a chain
            spec[k] = (n, new, o)
            spec.insert(k, (new, p, (0.0, 0.0, 0.0)))
        elif kind == 2 and n is not None:  # a twig: twist bone, prop, helper
            spec.append((new, n, tuple(rng.uniform(-0.3, 0.3, 3) * rng.uniform(0, 1))))
        elif kind == 3:  # a root above the root
            spec[0] = (spec[0][0], new, tuple(rng.uniform(-0.5, 0.5, 3)))
            spec.insert(0, (new, None, (0.0, 0.0, 0.0)))
    names = {n: (str(rng.choice(_WORDS)) + f"_{k}") for k, (n, _, _) in enumerate(spec) if n and rng.random() < rename}
    spec = [(names.get(n, n) if n else None, names.get(p, p), o) for n, p, o in spec]
    children = collections.defaultdict(list)
    for entry in spec:
        children[entry[1]].append(entry)
    out = []

    def emit(parent):
        kids = children[parent]
        for i in (rng.permutation(len(kids)) if shuffle else range(len(kids))):
            out.append(kids[i])
            if kids[i][0] is not None:
                emit(kids[i][0])

    emit(None)
    return out


@pytest.mark.slow
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(CONVENTIONS)), st.integers(0, 2**31 - 1), st.integers(0, 12), st.floats(0.0, 1.0),
       st.sampled_from([0.0, 20.0, 90.0]))
def test_fuzzed_hierarchies_give_a_clip_or_a_typed_error(name, seed, extra, rename, amplitude):
    build, unit, up, yaw = CONVENTIONS[name]
    rng = np.random.default_rng(seed)
    bvh = spec_bvh(_mutate(build(), rng, extra, rename), unit, up, yaw, seed=seed % 97, n_frames=6,
                   amplitude_deg=amplitude)
    try:
        clip = bvh_to_clip(bvh)[0].canonicalise()
    except EmosimError:
        return
    assert clip.positions.shape == (6, 26, 3) and np.isfinite(clip.positions).all()


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(sorted(CONVENTIONS)), st.integers(0, 2**31 - 1))
def test_sibling_order_does_not_change_the_clip(name, seed):
    build, unit, up, yaw = CONVENTIONS[name]
    spec = build()
    shuffled = _mutate(spec, np.random.default_rng(seed), extra=0, rename=0.0)
    a = bvh_to_clip(spec_bvh(spec, unit, up, yaw, seed=3, n_frames=6), "infer")[0]
    b = bvh_to_clip(spec_bvh(shuffled, unit, up, yaw, seed=3, n_frames=6), "infer")[0]
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9)
