"""Joint positions from a `Pose`: forward kinematics for trunk, head and arms, IK for the legs."""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.constants import JOINT_INDEX, NUM_JOINTS
from emosim.data.synth.body_spec import BodySpec
from emosim.data.synth.feet import Feet, leg_ik, pull_in
from emosim.geometry import axis_rotation, normalize, rotate

__all__ = ["Pose", "slice_pose", "build_positions"]

_J = JOINT_INDEX


@dataclasses.dataclass(frozen=True)
class Pose:
    """Everything the skeleton builder needs, per frame (angles in radians)."""

    pelvis: np.ndarray  # (T, 3)
    pelvis_yaw: np.ndarray
    pelvis_pitch: np.ndarray
    pelvis_roll: np.ndarray
    spine_pitch: np.ndarray  # (T, 4) L5, L3, T12, T8 local flexion
    spine_yaw: np.ndarray  # (T, 4)
    spine_roll: np.ndarray  # (T, 4)
    head_pitch_world: np.ndarray  # (T,) gaze pitch, + = down
    head_yaw: np.ndarray
    shoulder_raise: np.ndarray  # (T, 2) right, left
    shoulder_protract: np.ndarray  # (T, 2)
    arm_flex: np.ndarray  # (T, 2) shoulder flexion, + = hand forward
    arm_abduction: np.ndarray  # (T, 2)
    arm_twist: np.ndarray  # (T, 2) internal rotation
    elbow_flex: np.ndarray  # (T, 2)
    wrist_flex: np.ndarray  # (T, 2)
    feet: Feet


_HEAD_FWD = (0.012, 0.004)  # rest forward offsets of Head from Neck and HeadTop from Head, x stature


def slice_pose(pose: Pose, n: int) -> Pose:
    """The first `n` frames of a pose."""
    cut = lambda v: tuple(a[:n] for a in v) if isinstance(v, tuple) else v[:n]  # noqa: E731
    feet = Feet(*(cut(getattr(pose.feet, f.name)) for f in dataclasses.fields(Feet)))
    return Pose(**{f.name: cut(getattr(pose, f.name)) for f in dataclasses.fields(Pose) if f.name != "feet"}, feet=feet)


def build_positions(body: BodySpec, pose: Pose) -> np.ndarray:
    """Joint positions (T, 26, 3) from the pose: FK for trunk and arms, IK for the legs."""
    T = pose.pelvis.shape[0]
    out = np.zeros((T, NUM_JOINTS, 3))
    r_pelvis = axis_rotation(2, pose.pelvis_yaw) @ axis_rotation(1, pose.pelvis_pitch) @ axis_rotation(0, pose.pelvis_roll)
    out[:, _J["Pelvis"]] = pose.pelvis

    # spine: a joint's rotation carries the bone to its child (Pelvis->L5 by the pelvis, ...)
    r = r_pelvis
    parent = pose.pelvis
    for k, (name, length) in enumerate(zip(("L5", "L3", "T12", "T8"), body.spine_m)):
        parent = parent + rotate(r, (0.0, 0.0, length))
        out[:, _J[name]] = parent
        r = r @ axis_rotation(2, pose.spine_yaw[:, k]) @ axis_rotation(1, pose.spine_pitch[:, k]) @ axis_rotation(0, pose.spine_roll[:, k])
    r_t8 = r
    t8 = parent
    neck = t8 + rotate(r_t8, (0.0, 0.0, body.t8_neck_m))
    out[:, _J["Neck"]] = neck
    # the neck and head share what the gaze pitch asks beyond the trunk's own lean
    trunk_pitch = np.arctan2(forward_component(neck - pose.pelvis, pose.pelvis_yaw), (neck - pose.pelvis)[:, 2])
    # the neck bone lags between trunk and gaze and the head bone makes up for it, so the
    # length-weighted pitch of Neck->HeadTop (what metrics.head_pitch_deg sees) is the gaze pitch
    neck_vec = np.array([_HEAD_FWD[0] * body.height_m, 0.0, body.neck_head_m])
    head_vec = np.array([_HEAD_FWD[1] * body.height_m, 0.0, body.head_top_m])
    lag = 0.3 * (trunk_pitch - pose.head_pitch_world)
    neck_pitch = pose.head_pitch_world + lag - np.arctan2(neck_vec[0], neck_vec[2])
    head_pitch = (pose.head_pitch_world - lag * np.linalg.norm(neck_vec) / np.linalg.norm(head_vec)
                  - np.arctan2(head_vec[0], head_vec[2]))
    r_yaw_t8 = axis_rotation(2, pose.pelvis_yaw + pose.spine_yaw.sum(axis=1))
    r_neck = r_yaw_t8 @ axis_rotation(2, 0.4 * pose.head_yaw) @ axis_rotation(1, neck_pitch)
    head = neck + rotate(r_neck, neck_vec)
    out[:, _J["Head"]] = head
    r_head = r_yaw_t8 @ axis_rotation(2, pose.head_yaw) @ axis_rotation(1, head_pitch)
    out[:, _J["HeadTop"]] = head + rotate(r_head, head_vec)

    # arms: the clavicle follows the thorax; the arm hangs in a frame that turns with the
    # thorax but tilts only partly with it, so a slumped trunk does not swing the hands forward
    for side, sign, names in ((0, -1.0, ("RightShoulder", "RightUpperArm", "RightForearm", "RightHand", "RightHandTip")),
                              (1, 1.0, ("LeftShoulder", "LeftUpperArm", "LeftForearm", "LeftHand", "LeftHandTip"))):
        sh_root = t8 + rotate(r_t8, (0.0, sign * (body.shoulder_half_width_m - body.clavicle_lateral_m), 0.075 * body.height_m))
        out[:, _J[names[0]]] = sh_root
        r_clav = r_t8 @ axis_rotation(2, -sign * pose.shoulder_protract[:, side]) @ axis_rotation(0, sign * pose.shoulder_raise[:, side])
        gh = sh_root + rotate(r_clav, (-0.004 * body.height_m, sign * body.clavicle_lateral_m, 0.026 * body.height_m))
        out[:, _J[names[1]]] = gh
        r_arm_base = r_yaw_t8 @ axis_rotation(1, 0.35 * trunk_pitch)
        r_ua = (r_arm_base @ axis_rotation(1, -pose.arm_flex[:, side]) @ axis_rotation(0, sign * pose.arm_abduction[:, side])
                @ axis_rotation(2, -sign * pose.arm_twist[:, side]))
        elbow = gh + rotate(r_ua, (0.0, 0.0, -body.upper_arm_m))
        out[:, _J[names[2]]] = elbow
        r_fa = r_ua @ axis_rotation(1, -pose.elbow_flex[:, side])
        wrist = elbow + rotate(r_fa, (0.0, 0.0, -body.forearm_m))
        out[:, _J[names[3]]] = wrist
        r_hand = r_fa @ axis_rotation(1, -pose.wrist_flex[:, side])
        out[:, _J[names[4]]] = wrist + rotate(r_hand, (0.0, 0.0, -body.hand_m))

    # legs
    fwd_pelvis = rotate(r_pelvis, (1.0, 0.0, 0.0))
    for side, sign, names in ((0, -1.0, ("RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe")),
                              (1, 1.0, ("LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe"))):
        hip = pose.pelvis + rotate(r_pelvis, (0.0, sign * body.hip_half_width_m, -body.pelvis_above_hip_m))
        ankle_plan = pose.feet.ankle[side]
        toe_plan = pose.feet.toe[side]
        yaw = pose.feet.yaw[side]
        foot_fwd = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
        w = pose.feet.airborne[side][:, None]
        ankle_plan = ankle_plan + w * (pull_in(hip, ankle_plan, 0.99 * body.leg_m) - ankle_plan)
        knee, ankle = leg_ik(hip, ankle_plan, normalize(fwd_pelvis + foot_fwd), body.thigh_m, body.shank_m)
        out[:, _J[names[0]]] = hip
        out[:, _J[names[1]]] = knee
        out[:, _J[names[2]]] = ankle
        out[:, _J[names[3]]] = ankle + (toe_plan - pose.feet.ankle[side])
    return out


def forward_component(vec: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    return vec[:, 0] * np.cos(yaw) + vec[:, 1] * np.sin(yaw)
