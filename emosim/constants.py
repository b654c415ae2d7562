"""The 26-joint skeleton layout, its views, and the emotion / behaviour labels.

The 78-D skeleton is the project's common currency: 26 joints x (x, y, z) in
metres, world frame, Z up, right-handed, the subject facing +X at frame 0 of a
canonicalised clip (so the subject's left is +Y). The joint order is the 23
Xsens MVN segments plus three end points (HeadTop, RightHandTip, LeftHandTip).
Xsens names a segment after the body part it starts at: RightUpperArm is the
shoulder (gleno-humeral) joint, RightForearm the elbow, RightHand the wrist,
RightUpperLeg the hip, RightLowerLeg the knee, RightFoot the ankle and
RightToe the ball of the foot.
"""

from __future__ import annotations

import re

__all__ = [
    "JOINT_NAMES",
    "NUM_JOINTS",
    "FLAT_DIM",
    "JOINT_INDEX",
    "PARENTS",
    "BONES",
    "UPPER_BODY_JOINTS",
    "UPPER_BODY_INDICES",
    "UPPER_BODY_PARENTS",
    "UPPER_BODY_BONES",
    "ROOT_JOINT",
    "view_index",
    "swap_side",
    "FOOT_JOINTS",
    "FOOT_INDICES",
    "EMOTIONS",
    "LABELS",
    "BEHAVIOURS",
    "VIEWS",
    "DEFAULT_FPS",
    "KINECT_FPS",
    "joint_index",
]

JOINT_NAMES: tuple[str, ...] = (
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head", "HeadTop",
    "RightShoulder", "RightUpperArm", "RightForearm", "RightHand", "RightHandTip",
    "LeftShoulder", "LeftUpperArm", "LeftForearm", "LeftHand", "LeftHandTip",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
)
NUM_JOINTS = len(JOINT_NAMES)
FLAT_DIM = 3 * NUM_JOINTS
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

_PARENT_NAMES: dict[str, str | None] = {
    "Pelvis": None, "L5": "Pelvis", "L3": "L5", "T12": "L3", "T8": "T12",
    "Neck": "T8", "Head": "Neck", "HeadTop": "Head",
    "RightShoulder": "T8", "RightUpperArm": "RightShoulder",
    "RightForearm": "RightUpperArm", "RightHand": "RightForearm",
    "RightHandTip": "RightHand",
    "LeftShoulder": "T8", "LeftUpperArm": "LeftShoulder",
    "LeftForearm": "LeftUpperArm", "LeftHand": "LeftForearm",
    "LeftHandTip": "LeftHand",
    "RightUpperLeg": "Pelvis", "RightLowerLeg": "RightUpperLeg",
    "RightFoot": "RightLowerLeg", "RightToe": "RightFoot",
    "LeftUpperLeg": "Pelvis", "LeftLowerLeg": "LeftUpperLeg",
    "LeftFoot": "LeftLowerLeg", "LeftToe": "LeftFoot",
}
#: Parent index of each joint (-1 for the root, Pelvis).
PARENTS: tuple[int, ...] = tuple(
    -1 if _PARENT_NAMES[n] is None else JOINT_INDEX[_PARENT_NAMES[n]] for n in JOINT_NAMES
)
#: (parent, child) index pairs, one per bone, in joint order.
BONES: tuple[tuple[int, int], ...] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)

#: The Kinect-style 9-joint upper body (head, neck, torso, shoulders, elbows, hands).
UPPER_BODY_JOINTS: tuple[str, ...] = (
    "Head", "Neck", "T8",
    "RightUpperArm", "RightForearm", "RightHand",
    "LeftUpperArm", "LeftForearm", "LeftHand",
)
UPPER_BODY_INDICES: tuple[int, ...] = tuple(JOINT_INDEX[n] for n in UPPER_BODY_JOINTS)
#: Parent of each upper-body joint within the 9-joint view (-1: the torso, T8).
UPPER_BODY_PARENTS: tuple[int, ...] = (1, 2, -1, 1, 3, 4, 1, 6, 7)
UPPER_BODY_BONES: tuple[tuple[int, int], ...] = tuple(
    (p, c) for c, p in enumerate(UPPER_BODY_PARENTS) if p >= 0
)

#: The root of each view: the pelvis of the 26-joint skeleton, the torso (T8) of the upper body.
ROOT_JOINT: dict[str, str] = {"full": "Pelvis", "upper": "T8"}


def view_index(view: str, name: str) -> int:
    """Index of joint `name` in a view's joint order ("full": 26 joints, "upper": the 9-joint upper body)."""
    try:
        return JOINT_INDEX[name] if view == "full" else UPPER_BODY_JOINTS.index(name)
    except (KeyError, ValueError):
        raise KeyError(f"joint {name!r} is not in the {view!r} view") from None


def swap_side(name: str, right: str = "Right", left: str = "Left") -> str:
    """The other side's name: the first `right` in `name` becomes `left`, or the first `left` becomes `right`.

    Names without either come back unchanged. The defaults fit the joint names
    ("RightHand" <-> "LeftHand"); Kinect columns use ("RIGHT_", "LEFT_"), the
    humanoid's MuJoCo elements ("right_", "left_").
    """
    i, j = name.find(right), name.find(left)
    if i < 0 and j < 0:
        return name
    if j < 0 or 0 <= i < j:
        return name[:i] + left + name[i + len(right):]
    return name[:j] + right + name[j + len(left):]


FOOT_JOINTS: tuple[str, ...] = ("RightFoot", "RightToe", "LeftFoot", "LeftToe")
FOOT_INDICES: tuple[int, ...] = tuple(JOINT_INDEX[n] for n in FOOT_JOINTS)

#: The paper's five emotions, in its order.
EMOTIONS: tuple[str, ...] = ("joy", "sadness", "fear", "anger", "pride")
#: Every label a clip may carry: the five emotions, neutral, and Bandai's "tired".
LABELS: tuple[str, ...] = EMOTIONS + ("neutral", "tired")
BEHAVIOURS: tuple[str, ...] = ("stand", "walk")
#: "full": (T, 26, 3); "upper": the 9-joint upper body (T, 9, 3).
VIEWS: tuple[str, ...] = ("full", "upper")

DEFAULT_FPS = 120.0  # the paper's Xsens rate
KINECT_FPS = 30.0  # OpenNI skeleton rate


def joint_index(name: str) -> int:
    """Index of a joint of the 26-joint layout, with a clear error for typos."""
    try:
        return JOINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown joint {name!r}; expected one of {', '.join(JOINT_NAMES)}") from None


# ============================================================================
# The MuJoCo humanoid (assets/humanoid.xml): every MJCF name, in model order.
# Kept here, beside the skeleton layout, so code never spells a model name
# inline (as MuJoCo Playground keeps every name in g1_constants.py).
# ============================================================================

__all__ += [
    "HUMANOID_XML",
    "HUMANOID_ROOT_BODY",
    "HUMANOID_ROOT_JOINT",
    "HUMANOID_BODIES",
    "HUMANOID_JOINTS",
    "HUMANOID_ACTUATORS",
    "HUMANOID_GEOMS",
    "HUMANOID_FLOOR_GEOM",
    "HUMANOID_FOOT_GEOMS",
    "HUMANOID_KEYPOINT_SITES",
    "SKELETON_TO_SITE",
    "HUMANOID_TOUCH_SITES",
    "HUMANOID_TOUCH_SENSORS",
    "HUMANOID_CAMERA",
    "HUMANOID_LIGHT",
]

#: Path of the model file relative to the repository root.
HUMANOID_XML = "assets/humanoid.xml"
HUMANOID_ROOT_BODY = "pelvis"
#: The free joint of the pelvis (qpos[0:7] = position, quaternion w x y z).
HUMANOID_ROOT_JOINT = "root"
#: Bodies below the world body, in model (depth-first) order.
HUMANOID_BODIES: tuple[str, ...] = (
    "pelvis", "lumbar", "thorax", "neck", "head",
    "right_clavicle", "right_upper_arm", "right_forearm", "right_hand",
    "left_clavicle", "left_upper_arm", "left_forearm", "left_hand",
    "right_thigh", "right_shank", "right_foot", "right_toe",
    "left_thigh", "left_shank", "left_foot", "left_toe",
)
#: The 40 hinge joints, in qpos / qvel order after the free root (qpos[7:], qvel[6:]).
#: Positive angles are anatomical on both sides (flexion, abduction, internal rotation, ...).
HUMANOID_JOINTS: tuple[str, ...] = (
    "lumbar_flexion", "lumbar_lateral", "lumbar_rotation",
    "thorax_flexion", "thorax_lateral", "thorax_rotation",
    "neck_flexion", "neck_lateral", "neck_rotation", "head_flexion",
    "right_clavicle_elevation", "right_clavicle_protraction",
    "right_shoulder_flexion", "right_shoulder_abduction", "right_shoulder_rotation",
    "right_elbow_flexion", "right_wrist_flexion", "right_wrist_deviation",
    "left_clavicle_elevation", "left_clavicle_protraction",
    "left_shoulder_flexion", "left_shoulder_abduction", "left_shoulder_rotation",
    "left_elbow_flexion", "left_wrist_flexion", "left_wrist_deviation",
    "right_hip_flexion", "right_hip_abduction", "right_hip_rotation",
    "right_knee_flexion", "right_ankle_dorsiflexion", "right_ankle_inversion", "right_toe_extension",
    "left_hip_flexion", "left_hip_abduction", "left_hip_rotation",
    "left_knee_flexion", "left_ankle_dorsiflexion", "left_ankle_inversion", "left_toe_extension",
)
#: One position actuator per hinge, same order as HUMANOID_JOINTS (ctrl = target angle, rad).
HUMANOID_ACTUATORS: tuple[str, ...] = tuple(f"act_{j}" for j in HUMANOID_JOINTS)
HUMANOID_FLOOR_GEOM = "floor"
#: Geoms in model order (the floor first, then one per body, named after it).
HUMANOID_GEOMS: tuple[str, ...] = (HUMANOID_FLOOR_GEOM,) + HUMANOID_BODIES
#: The box geoms that carry the weight: right foot, right toe, left foot, left toe.
HUMANOID_FOOT_GEOMS: tuple[str, ...] = ("right_foot", "right_toe", "left_foot", "left_toe")
#: Keypoint site of each of the 26 skeleton joints, in JOINT_NAMES order.
HUMANOID_KEYPOINT_SITES: tuple[str, ...] = tuple("kp_" + re.sub(r"(?<!^)(?=[A-Z])", "_", j).lower() for j in JOINT_NAMES)
#: Skeleton joint name -> the humanoid site that follows it.
SKELETON_TO_SITE: dict[str, str] = dict(zip(JOINT_NAMES, HUMANOID_KEYPOINT_SITES))
#: Box sites under the soles that the touch sensors read, in HUMANOID_FOOT_GEOMS order.
HUMANOID_TOUCH_SITES: tuple[str, ...] = ("right_foot_sole", "right_toe_sole", "left_foot_sole", "left_toe_sole")
#: Touch sensors (normal force, N), in HUMANOID_FOOT_GEOMS order.
HUMANOID_TOUCH_SENSORS: tuple[str, ...] = ("touch_right_foot", "touch_right_toe", "touch_left_foot", "touch_left_toe")
#: The side-view camera that follows the centre of mass.
HUMANOID_CAMERA = "track"
HUMANOID_LIGHT = "key"
