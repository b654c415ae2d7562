"""Joint-name reading for rig inference: prefixes, sides, end points, the vocabulary and its ambiguities."""

from __future__ import annotations

import pytest

from emosim.data.rignames import ROLES, parse_joint_names, split_words

# (the names of one skeleton, then per name: side, role, end point)
CASES = [
    (["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:RightForeArm", "mixamorig:LeftHandIndex1",
      "mixamorig:HeadTop_End", "mixamorig:LeftShoulder", "mixamorig:LeftToe_End"],
     [(None, "pelvis", False), ("left", "thigh", False), ("right", "forearm", False), ("left", "finger", False),
      (None, "head", True), ("left", "shoulder", False), ("left", "toe", True)]),
    (["Bip01", "Bip01 Pelvis", "Bip01 L Thigh", "Bip01 R Calf", "Bip01 HeadNub", "Bip01 L Clavicle",
      "Bip01 R UpperArm", "Bip01 L Finger0Nub"],
     [(None, None, False), (None, "pelvis", False), ("left", "thigh", False), ("right", "shin", False),
      (None, "head", True), ("left", "collar", False), ("right", "upperarm", False), ("left", "finger", True)]),
    (["Skeleton1_Hip", "Skeleton1_Ab", "Skeleton1_LUArm", "Skeleton1_RFArm", "Skeleton1_LShin", "Skeleton1_RToe"],
     [(None, "pelvis", False), (None, "spine", False), ("left", "upperarm", False), ("right", "forearm", False),
      ("left", "shin", False), ("right", "toe", False)]),
    (["Hips", "LHipJoint", "LowerBack", "Neck1", "LThumb", "RightHandIndex1", "joint_Root", "UpperArm_L", "Toes_R"],
     [(None, "pelvis", False), ("left", "hipjoint", False), (None, "spine", False), (None, "neck", False),
      ("left", "finger", False), ("right", "finger", False), (None, "root", False), ("left", "upperarm", False),
      ("right", "toe", False)]),
    (["pelvis", "thigh.L", "shin.R", "upper_arm.L", "forearm.R", "spine.001", "shoulder.L", "DEF-neck"],
     [(None, "pelvis", False), ("left", "thigh", False), ("right", "shin", False), ("left", "upperarm", False),
      ("right", "forearm", False), (None, "spine", False), ("left", "shoulder", False), (None, "neck", False)]),
    (["Pelvis", "L5", "T12", "C7", "RightUpperLeg", "LeftLowerLeg"],  # vertebrae are not sides
     [(None, "pelvis", False), (None, "spine", False), (None, "spine", False), (None, "neck", False),
      ("right", "thigh", False), ("left", "shin", False)]),
    (["Hips", "LeftCollar", "LeftElbow", "RightWrist", "LeftHip", "RightKnee", "LeftAnkle", "LeftEye", "Jaw",
      "LeftArmRoll", "lefthand", "upperarm_twist_01_l", "lShldr"],
     [(None, "pelvis", False), ("left", "collar", False), ("left", "forearm", False), ("right", "hand", False),
      ("left", "thigh", False), ("right", "shin", False), ("left", "foot", False), ("left", "face", False),
      (None, "face", False), ("left", "twist", False), ("left", "hand", False), ("left", "twist", False),
      ("left", "shoulder", False)]),
]


@pytest.mark.parametrize("names,expected", CASES, ids=[c[0][1] for c in CASES])
def test_names_read_as_side_role_and_end(names, expected):
    got = [(j.side, j.role, j.is_end) for j in parse_joint_names(names)]
    assert got == expected
    assert all(j.role is None or j.role in ROLES for j in parse_joint_names(names))


def test_end_sites_are_end_points_of_their_joint():
    names = parse_joint_names(["Hips", "Head", "Head_End", "LeftHand", "LeftHand_End2"], [False, False, True, False, True])
    assert [(j.role, j.is_end) for j in names] == [("pelvis", False), ("head", False), ("head", True),
                                                    ("hand", False), ("hand", True)]


def test_no_shared_prefix_is_dropped_when_names_differ_from_the_start():
    # "Left" starts several names, but not all: it is a side, not a prefix.
    names = parse_joint_names(["LeftHand", "LeftFoot", "Hips"])
    assert [j.side for j in names] == ["left", "left", None]
    assert [j.role for j in names] == ["hand", "foot", "pelvis"]


def test_split_words():
    assert split_words("LeftUpLeg") == ["left", "up", "leg"]
    assert split_words("RHipJoint") == ["r", "hip", "joint"]
    assert split_words("LUArm") == ["l", "u", "arm"]
    assert split_words("spine.001") == ["spine", "001"]
    assert split_words("Bip01 L Finger0Nub") == ["bip", "01", "l", "finger", "0", "nub"]
