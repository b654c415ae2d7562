"""The 26-joint layout is a consistent tree with the documented views."""

import pytest

from emosim import constants as C


def test_layout_sizes():
    assert C.NUM_JOINTS == 26 and C.FLAT_DIM == 78
    assert len(C.PARENTS) == 26 and len(C.BONES) == 25
    assert len(C.UPPER_BODY_JOINTS) == 9 and len(C.UPPER_BODY_BONES) == 8


def test_parents_form_a_tree_rooted_at_pelvis():
    assert C.PARENTS[0] == -1 and C.JOINT_NAMES[0] == "Pelvis"
    for child, parent in enumerate(C.PARENTS[1:], start=1):
        assert 0 <= parent < child, f"{C.JOINT_NAMES[child]} must come after its parent"


def test_end_points_are_leaves():
    parents = set(C.PARENTS)
    for name in ("HeadTop", "RightHandTip", "LeftHandTip", "RightToe", "LeftToe"):
        assert C.joint_index(name) not in parents


def test_upper_body_parents_are_consistent_with_full_tree():
    # Each upper-body bone joins an ancestor to a descendant in the full tree, except
    # the shoulders, which hang from the neck as in the Kinect skeleton.
    kinect_style = {("Neck", "RightUpperArm"), ("Neck", "LeftUpperArm")}
    for parent, child in C.UPPER_BODY_BONES:
        names = (C.UPPER_BODY_JOINTS[parent], C.UPPER_BODY_JOINTS[child])
        if names in kinect_style:
            continue
        c = C.UPPER_BODY_INDICES[child]
        p = C.UPPER_BODY_INDICES[parent]
        while c != -1 and c != p:
            c = C.PARENTS[c]
        assert c == p, names


def test_joint_index_error_lists_valid_names():
    with pytest.raises(KeyError, match="expected one of Pelvis"):
        C.joint_index("Hips")


def test_view_index_maps_names_into_each_view():
    from emosim.constants import JOINT_INDEX, ROOT_JOINT, UPPER_BODY_INDICES, UPPER_BODY_JOINTS, view_index

    for name in UPPER_BODY_JOINTS:
        assert UPPER_BODY_INDICES[view_index("upper", name)] == JOINT_INDEX[name] == view_index("full", name)
    assert view_index("upper", ROOT_JOINT["upper"]) == 2 and view_index("full", ROOT_JOINT["full"]) == JOINT_INDEX["Pelvis"]
    with pytest.raises(KeyError, match="'Pelvis' is not in the 'upper' view"):
        view_index("upper", "Pelvis")


def test_swap_side_in_each_naming_convention():
    from emosim.constants import JOINT_NAMES, swap_side

    assert swap_side("RightHand") == "LeftHand" and swap_side("LeftToe") == "RightToe"
    assert swap_side("RIGHT_ELBOW", "RIGHT_", "LEFT_") == "LEFT_ELBOW"
    assert swap_side("left_hip_x", "right_", "left_") == "right_hip_x"
    assert swap_side("Pelvis") == "Pelvis" and swap_side("TORSO", "RIGHT_", "LEFT_") == "TORSO"
    # every sided joint has its twin in the skeleton, and swapping twice is the identity
    for name in JOINT_NAMES:
        assert swap_side(name) in JOINT_NAMES and swap_side(swap_side(name)) == name
    assert sum(swap_side(n) != n for n in JOINT_NAMES) == 18  # 9 per side; 8 on the midline
