"""Skeletons in the naming styles of common mocap sources, written by the tests, and a BVH writer for them.

A spec is a list of (name, parent, offset): metres, Y up, the actor facing
+Z with its left at +X (BVH's usual layout), the rest pose a T-pose. A name
of None is an End Site of its parent. Offsets are our own adult proportions,
not copied from any file; only the names and the shape of each hierarchy
follow the source it is named after.

`spec_bvh` turns a spec into a file in any unit, up axis and facing: frame 0
is the rest pose, later frames swing every joint, and the actor walks
towards its front. Each joint's motion is seeded from its name, so the same
joints move the same way whatever order the file lists them in.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from emosim.data.bvh import UNIT_TO_M, Bvh, BvhJoint

Spec = list[tuple[str | None, str | None, tuple[float, float, float]]]

_SIDES = {"Left": ("Left", "Right"), "L": ("L", "R"), "l": ("l", "r"), "left": ("left", "right")}

# Left-side offsets from the parent, metres.
HIP = (0.09, -0.06, 0.0)
THIGH = (0.0, -0.42, 0.0)
SHIN = (0.0, -0.41, 0.0)
FOOT = (0.0, -0.06, 0.13)   # ankle -> ball of the foot
TOE_END = (0.0, -0.005, 0.06)
ANKLE_END = (0.0, -0.06, 0.14)   # an End Site at the toes, for rigs without a toe joint
COLLAR = (0.03, 0.06, 0.0)
SHOULDER = (0.14, 0.02, 0.0)
UPPER_ARM = (0.28, 0.0, 0.0)
FOREARM = (0.25, 0.0, 0.0)
HAND_END = (0.18, 0.0, 0.0)
FINGERS = {"Thumb": (0.03, 0.0, 0.03), "Index": (0.09, 0.0, 0.02), "Middle": (0.095, 0.0, 0.0),
           "Ring": (0.09, 0.0, -0.02), "Pinky": (0.08, 0.0, -0.035)}
PHALANGES = ((0.04, 0.0, 0.0), (0.03, 0.0, 0.0), (0.025, 0.0, 0.0))
SPINE_M = 0.40   # pelvis to the shoulders' joint (T8)
NECK_M, HEAD_M, HEAD_END_M = 0.12, 0.10, 0.18


def _side(template: str | None, k: int) -> str | None:
    return None if template is None else template.format(**{key: v[k] for key, v in _SIDES.items()})


def both(parent: str, chain: list[tuple[str | None, tuple[float, float, float]]], right_first: bool = False) -> Spec:
    """A chain on both sides: names with {Left}/{L}/{l}/{left}, left-side offsets (x mirrored on the right)."""
    out: Spec = []
    for k, sign in ((1, -1.0), (0, 1.0)) if right_first else ((0, 1.0), (1, -1.0)):
        prev = _side(parent, k)
        for name, (x, y, z) in chain:
            out.append((_side(name, k), prev, (sign * x, y, z)))
            prev = _side(name, k) if name is not None else prev
    return out


def spine(parent: str, names: list[str], total: float = SPINE_M) -> Spec:
    """Joints straight up from `parent`, `total` metres in equal steps."""
    step = total / len(names)
    out: Spec = []
    prev = parent
    for name in names:
        out.append((name, prev, (0.0, step, 0.0)))
        prev = name
    return out


def neck_and_head(parent: str, neck: str = "Neck", head: str = "Head") -> Spec:
    """Neck, head and the head's End Site above `parent`."""
    return [(neck, parent, (0.0, NECK_M, 0.0)), (head, neck, (0.0, HEAD_M, 0.0)), (None, head, (0.0, HEAD_END_M, 0.0))]


def body(pelvis: str, legs: list[str], spine_joints: list[str], arms: list[str], neck: str = "Neck",
         head: str = "Head", floor_root: str | None = None, hand_end: bool = True, right_first: bool = False) -> Spec:
    """The usual tree: a pelvis (under a root at the floor if given), two legs, a spine, neck and head, two arms.

    Args:
        legs: hip, knee, ankle[, toe] name templates; without a toe the ankle's End Site points at the toes.
        spine_joints: above the pelvis; the arms hang from the last.
        arms: clavicle, shoulder, elbow, wrist name templates.
        hand_end: an End Site beyond the wrist (leave it out to add fingers).
        right_first: list the right side before the left.
    """
    s: Spec = [(floor_root, None, (0.0, 0.0, 0.0)), (pelvis, floor_root, (0.0, 0.95, 0.0))] if floor_root else \
        [(pelvis, None, (0.0, 0.0, 0.0))]
    s += both(pelvis, list(zip(legs, (HIP, THIGH, SHIN, FOOT))) + [(None, TOE_END if len(legs) == 4 else ANKLE_END)],
              right_first)
    s += spine(pelvis, spine_joints)
    s += neck_and_head(spine_joints[-1], neck, head)
    s += both(spine_joints[-1], list(zip(arms, (COLLAR, SHOULDER, UPPER_ARM, FOREARM))) +
              ([(None, HAND_END)] if hand_end else []), right_first)
    return s


def fingers(hand: str, template: str, segments: tuple[str, ...], labels: tuple[str, ...] = tuple(FINGERS),
            end_joint: bool = False) -> Spec:
    """Five fingers under `hand` on both sides: joint names from `template` ({Left} etc., {F} the finger's
    label, {seg} one of `segments`), each ending in an End Site, or in an end joint with a zero End Site."""
    chain: Spec = []
    for label, base in zip(labels, FINGERS.values()):
        prev = hand
        for k, seg in enumerate(segments):
            name = template.replace("{F}", label).replace("{seg}", seg)
            chain.append((name, prev, base if k == 0 else PHALANGES[k - 1]))
            prev = name
        chain.append((None, prev, (0.0, 0.0, 0.0) if end_joint else PHALANGES[len(segments) - 1]))
    out: Spec = []
    for k, sign in ((0, 1.0), (1, -1.0)):
        out += [(_side(n, k), _side(p, k), (sign * o[0], o[1], o[2])) for n, p, o in chain]
    return out


# ---------------------------------------------------------------- conventions
def mixamo() -> Spec:
    """Mixamo: "mixamorig:" on every name, Spine/Spine1/Spine2, HeadTop_End and finger 4s as end joints; 65 joints."""
    p = "mixamorig:"
    s: Spec = [(f"{p}Hips", None, (0.0, 0.0, 0.0))]
    s += both(f"{p}Hips", [(f"{p}{{Left}}UpLeg", HIP), (f"{p}{{Left}}Leg", THIGH), (f"{p}{{Left}}Foot", SHIN),
                          (f"{p}{{Left}}ToeBase", FOOT), (f"{p}{{Left}}Toe_End", TOE_END), (None, (0.0, 0.0, 0.0))])
    s += spine(f"{p}Hips", [f"{p}Spine", f"{p}Spine1", f"{p}Spine2"])
    s += [(f"{p}Neck", f"{p}Spine2", (0.0, NECK_M, 0.0)), (f"{p}Head", f"{p}Neck", (0.0, HEAD_M, 0.0)),
          (f"{p}HeadTop_End", f"{p}Head", (0.0, HEAD_END_M, 0.0)), (None, f"{p}HeadTop_End", (0.0, 0.0, 0.0))]
    s += both(f"{p}Spine2", [(f"{p}{{Left}}Shoulder", COLLAR), (f"{p}{{Left}}Arm", SHOULDER),
                             (f"{p}{{Left}}ForeArm", UPPER_ARM), (f"{p}{{Left}}Hand", FOREARM)])
    s += fingers(f"{p}{{Left}}Hand", p + "{Left}Hand{F}{seg}", ("1", "2", "3", "4"), end_joint=True)
    return s


def cmu() -> Spec:
    """The CMU database as BVH: zero offsets at LHipJoint, LowerBack, Neck and LeftShoulder; cmu units."""
    s: Spec = [("Hips", None, (0.0, 0.0, 0.0))]
    s += both("Hips", [("{L}HipJoint", (0.0, 0.0, 0.0)), ("{Left}UpLeg", HIP), ("{Left}Leg", THIGH),
                       ("{Left}Foot", SHIN), ("{Left}ToeBase", FOOT), (None, TOE_END)])
    s += [("LowerBack", "Hips", (0.0, 0.0, 0.0)), ("Spine", "LowerBack", (0.0, 0.2, 0.0)),
          ("Spine1", "Spine", (0.0, 0.2, 0.0)), ("Neck", "Spine1", (0.0, 0.0, 0.0)),
          ("Neck1", "Neck", (0.0, NECK_M, 0.0)), ("Head", "Neck1", (0.0, HEAD_M, 0.0)), (None, "Head", (0.0, HEAD_END_M, 0.0))]
    s += both("Spine1", [("{Left}Shoulder", (0.0, 0.0, 0.0)), ("{Left}Arm", (0.17, 0.08, 0.0)),
                         ("{Left}ForeArm", UPPER_ARM), ("{Left}Hand", FOREARM), ("{Left}FingerBase", (0.06, 0.0, 0.0)),
                         ("{Left}HandIndex1", (0.06, 0.0, 0.0)), (None, (0.06, 0.0, 0.0))])
    s += both("{Left}Hand", [("{L}Thumb", (0.02, 0.0, 0.03)), (None, (0.03, 0.0, 0.03))])
    return s


def lafan1() -> Spec:
    """LAFAN1 (Ubisoft): Hips, LeftUpLeg..LeftToe, Spine, Spine1, Spine2, Neck, Head, LeftShoulder..LeftHand."""
    return body("Hips", ["{Left}UpLeg", "{Left}Leg", "{Left}Foot", "{Left}Toe"], ["Spine", "Spine1", "Spine2"],
                ["{Left}Shoulder", "{Left}Arm", "{Left}ForeArm", "{Left}Hand"])


def xsens_segments() -> Spec:
    """Xsens MVN with segment names (Pelvis, L5, L3, T12, T8, ..., RightUpperArm); no shipped map reads it."""
    return body("Pelvis", ["{Left}UpperLeg", "{Left}LowerLeg", "{Left}Foot", "{Left}Toe"], ["L5", "L3", "T12", "T8"],
                ["{Left}Shoulder", "{Left}UpperArm", "{Left}ForeArm", "{Left}Hand"])


def rokoko() -> Spec:
    """Rokoko Studio (Newton): Spine1..Spine4, LeftThigh/LeftShin, fingers Metacarpal/Proximal/Distal."""
    s = body("Hips", ["{Left}Thigh", "{Left}Shin", "{Left}Foot", "{Left}Toe"], ["Spine1", "Spine2", "Spine3", "Spine4"],
             ["{Left}Shoulder", "{Left}Arm", "{Left}ForeArm", "{Left}Hand"], hand_end=False)
    return s + fingers("{Left}Hand", "{Left}Finger{F}{seg}", ("Metacarpal", "Proximal", "Distal"),
                       labels=("1", "2", "3", "4", "5"))


def neuron() -> Spec:
    """Perception Neuron (Axis Neuron): no toe joints (the feet's End Sites), InHand metacarpals, Hand{F}1..3."""
    s = body("Hips", ["{Left}UpLeg", "{Left}Leg", "{Left}Foot"], ["Spine", "Spine1", "Spine2"],
             ["{Left}Shoulder", "{Left}Arm", "{Left}ForeArm", "{Left}Hand"], hand_end=False)
    s += both("{Left}Hand", [("{Left}HandThumb1", FINGERS["Thumb"]), ("{Left}HandThumb2", PHALANGES[0]),
                             ("{Left}HandThumb3", PHALANGES[1]), (None, PHALANGES[2])])
    for f in ("Index", "Middle"):
        base = FINGERS[f]
        s += both("{Left}Hand", [(f"{{Left}}InHand{f}", (0.5 * base[0], 0.0, base[2])),
                                 (f"{{Left}}Hand{f}1", (0.5 * base[0], 0.0, 0.0)),
                                 (f"{{Left}}Hand{f}2", PHALANGES[0]), (f"{{Left}}Hand{f}3", PHALANGES[1]),
                                 (None, PHALANGES[2])])
    return s


def motive() -> Spec:
    """OptiTrack Motive: "Skeleton1_" prefix, Hip, Ab, Chest, LShoulder, LUArm, LFArm, LThigh, LShin, LToe."""
    p = "Skeleton1_"
    return body(p + "Hip", [p + "{L}Thigh", p + "{L}Shin", p + "{L}Foot", p + "{L}Toe"], [p + "Ab", p + "Chest"],
                [p + "{L}Shoulder", p + "{L}UArm", p + "{L}FArm", p + "{L}Hand"], neck=p + "Neck", head=p + "Head")


def vicon() -> Spec:
    """Vicon Shogun: a subject namespace ("Actor1:"), end joints HeadEnd / LeftHandEnd / LeftToeBaseEnd."""
    p = "Actor1:"
    s: Spec = [(f"{p}Hips", None, (0.0, 0.0, 0.0))]
    s += spine(f"{p}Hips", [f"{p}Spine", f"{p}Spine1", f"{p}Spine2", f"{p}Spine3"])
    s += [(f"{p}Neck", f"{p}Spine3", (0.0, NECK_M, 0.0)), (f"{p}Head", f"{p}Neck", (0.0, HEAD_M, 0.0)),
          (f"{p}HeadEnd", f"{p}Head", (0.0, HEAD_END_M, 0.0)), (None, f"{p}HeadEnd", (0.0, 0.0, 0.0))]
    s += both(f"{p}Spine3", [(p + "{Left}Shoulder", COLLAR), (p + "{Left}Arm", SHOULDER),
                             (p + "{Left}ForeArm", UPPER_ARM), (p + "{Left}Hand", FOREARM),
                             (p + "{Left}HandEnd", HAND_END), (None, (0.0, 0.0, 0.0))])
    s += both(f"{p}Hips", [(p + "{Left}UpLeg", HIP), (p + "{Left}Leg", THIGH), (p + "{Left}Foot", SHIN),
                           (p + "{Left}ToeBase", FOOT), (p + "{Left}ToeBaseEnd", TOE_END), (None, (0.0, 0.0, 0.0))])
    return s


def truebones() -> Spec:
    """Truebones (DAZ / Poser names): hip, abdomen, chest, lCollar, lShldr, lForeArm, lThigh, lShin, lFoot, lToe."""
    return body("hip", ["{l}Thigh", "{l}Shin", "{l}Foot", "{l}Toe"], ["abdomen", "chest"],
                ["{l}Collar", "{l}Shldr", "{l}ForeArm", "{l}Hand"], neck="neck", head="head")


def sfu() -> Spec:
    """SFU Motion Capture Database: CMU-like names without the zero-offset helpers, right side listed first."""
    return body("Hips", ["{Left}UpLeg", "{Left}Leg", "{Left}Foot", "{Left}Toe"], ["Spine", "Spine1"],
                ["{Left}Shoulder", "{Left}Arm", "{Left}ForeArm", "{Left}Hand"], right_first=True)


def motionbuilder19() -> Spec:
    """MotionBuilder's 19-joint 'Ab/Chest/Collar' skeleton: LeftHip/Knee/Ankle, no toes, Collar then Shoulder."""
    return body("Hips", ["{Left}Hip", "{Left}Knee", "{Left}Ankle"], ["Ab", "Chest"],
                ["{Left}Collar", "{Left}Shoulder", "{Left}Elbow", "{Left}Wrist"])


def blender() -> Spec:
    """Blender (Rigify-style bone names): a "root" at the floor, pelvis, thigh.L, upper_arm.L, spine.001."""
    return body("pelvis", ["thigh.{L}", "shin.{L}", "foot.{L}", "toe.{L}"], ["spine", "spine.001", "chest"],
                ["shoulder.{L}", "upper_arm.{L}", "forearm.{L}", "hand.{L}"], neck="neck", head="head", floor_root="root")


def biped() -> Spec:
    """3ds Max Biped: "Bip01 " on every name, thighs under Bip01 Spine, clavicles under Bip01 Neck, Nub ends."""
    b = "Bip01 "
    s: Spec = [("Bip01", None, (0.0, 0.0, 0.0)), (f"{b}Pelvis", "Bip01", (0.0, 0.0, 0.0)),
               (f"{b}Spine", f"{b}Pelvis", (0.0, 0.08, 0.0))]
    s += both(f"{b}Spine", [(b + "{L} Thigh", (HIP[0], HIP[1] - 0.08, 0.0)), (b + "{L} Calf", THIGH),
                            (b + "{L} Foot", SHIN), (b + "{L} Toe0", FOOT), (b + "{L} Toe0Nub", TOE_END),
                            (None, (0.0, 0.0, 0.0))])
    s += [(f"{b}Spine1", f"{b}Spine", (0.0, 0.16, 0.0)), (f"{b}Spine2", f"{b}Spine1", (0.0, 0.16, 0.0)),
          (f"{b}Neck", f"{b}Spine2", (0.0, 0.05, 0.0)), (f"{b}Head", f"{b}Neck", (0.0, NECK_M, 0.0)),
          (f"{b}HeadNub", f"{b}Head", (0.0, HEAD_END_M, 0.0)), (None, f"{b}HeadNub", (0.0, 0.0, 0.0))]
    s += both(f"{b}Neck", [(b + "{L} Clavicle", (0.03, 0.01, 0.0)), (b + "{L} UpperArm", SHOULDER),
                           (b + "{L} Forearm", UPPER_ARM), (b + "{L} Hand", FOREARM)])
    for k, f in enumerate(("Index", "Thumb")):
        base = FINGERS[f]
        s += both(b + "{L} Hand", [(b + f"{{L}} Finger{k}", base), (b + f"{{L}} Finger{k}1", PHALANGES[0]),
                                   (b + f"{{L}} Finger{k}Nub", (0.055, 0.0, 0.0)), (None, (0.0, 0.0, 0.0))])
    return s


def humanik() -> Spec:
    """MotionBuilder HumanIK: "Character1_" on every name, a Reference root at the floor, Spine..Spine3."""
    p = "Character1_"
    return body(p + "Hips", [p + "{Left}UpLeg", p + "{Left}Leg", p + "{Left}Foot", p + "{Left}ToeBase"],
                [p + "Spine", p + "Spine1", p + "Spine2", p + "Spine3"],
                [p + "{Left}Shoulder", p + "{Left}Arm", p + "{Left}ForeArm", p + "{Left}Hand"],
                neck=p + "Neck", head=p + "Head", floor_root=p + "Reference")


def unreal() -> Spec:
    """Unreal mannequin: root at the floor, pelvis, thigh_l, calf_l, ball_l, spine_01.., clavicle_l, twist leaves."""
    s = body("pelvis", ["thigh_{l}", "calf_{l}", "foot_{l}", "ball_{l}"], ["spine_01", "spine_02", "spine_03"],
             ["clavicle_{l}", "upperarm_{l}", "lowerarm_{l}", "hand_{l}"], neck="neck_01", head="head", floor_root="root")
    for part, along in (("thigh", THIGH), ("calf", SHIN), ("upperarm", UPPER_ARM), ("lowerarm", FOREARM)):
        s += both(f"{part}_{{l}}", [(f"{part}_twist_01_{{l}}", tuple(0.5 * v for v in along)), (None, (0.0, 0.0, 0.0))])
    return s


#: name -> (spec builder, unit, up, yaw of the rest pose in degrees)
CONVENTIONS = {
    "mixamo": (mixamo, "cm", "y", 0.0),
    "cmu": (cmu, "cmu", "y", 0.0),
    "lafan1": (lafan1, "cm", "y", 90.0),
    "xsens": (xsens_segments, "mm", "y", 0.0),
    "rokoko": (rokoko, "m", "y", 0.0),
    "neuron": (neuron, "cm", "y", -90.0),
    "motive": (motive, "m", "y", 0.0),
    "vicon": (vicon, "mm", "z", 0.0),
    "truebones": (truebones, "inch", "z", 90.0),
    "sfu": (sfu, "mm", "y", 180.0),
    "motionbuilder19": (motionbuilder19, "cm", "y", 0.0),
    "blender": (blender, "m", "z", 180.0),
    "biped": (biped, "inch", "z", 0.0),
    "humanik": (humanik, "cm", "y", 45.0),
    "unreal": (unreal, "cm", "z", 0.0),
}


# ------------------------------------------------------------------- writing
_Y_TO_Z = {"X": "Y", "Y": "Z", "Z": "X"}


def _yaw(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about +Y: +Z turns towards +X


def spec_bvh(spec: Spec, unit: str = "cm", up: str = "y", yaw_deg: float = 0.0, seed: int = 0, n_frames: int = 20,
             fps: float = 30.0, amplitude_deg: float = 20.0, rotation_order: str = "ZXY", speed_mps: float = 1.2,
             source: str = "spec") -> Bvh:
    """A BVH of a spec: frame 0 the rest pose, then every joint swinging, the actor walking towards its front.

    Args:
        spec: the skeleton (module docstring).
        unit: file unit (a key of UNIT_TO_M); up: "y" or "z" for the file.
        yaw_deg: the rest pose's facing, turned about up from +Z (Y-up terms).
        seed: changes every joint's motion; the motion of a joint depends on its name and the seed only.
        amplitude_deg: swing of each rotation channel (the root turns a third of it).
    """
    scale = 1.0 / UNIT_TO_M[unit]
    R = _yaw(yaw_deg)
    index: dict[str, int] = {}
    rest: dict[str, np.ndarray] = {}
    lowest = 0.0
    joints: list[BvhJoint] = []
    cols: list[np.ndarray | None] = []
    t = (np.arange(n_frames) / fps)[:, None]
    rot = tuple(f"{a}rotation" for a in rotation_order)
    for name, parent, offset in spec:
        off = R @ np.asarray(offset, dtype=float)
        p = -1 if parent is None else index[parent]
        here = off + (rest[parent] if parent is not None else 0.0)
        lowest = min(lowest, float(here[1]))
        if name is None:
            joints.append(BvhJoint(f"{parent}_End", p, tuple(float(v) * scale for v in off), (), True))
            continue
        rest[name] = here
        index[name] = len(joints)
        rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        freq, phase = rng.uniform(0.4, 1.0, 3), rng.uniform(0.0, 1.0, 3)
        wave = amplitude_deg * (np.sin(2 * np.pi * (freq * t + phase)) - np.sin(2 * np.pi * phase))
        if p < 0:
            joints.append(BvhJoint(name, p, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition") + rot))
            cols += [None, wave / 3.0]  # the root's translation waits for the lowest rest point
        else:
            joints.append(BvhJoint(name, p, tuple(float(v) * scale for v in off), rot))
            cols.append(wave)
    travel = (R @ np.array([0.0, 0.0, 1.0]))[None] * speed_mps * t
    root = (travel + np.array([0.0, -lowest, 0.0])) * scale
    motion = np.concatenate([root if c is None else c for c in cols], axis=1)
    if up == "z":
        perm = [2, 0, 1]  # new (x, y, z) = old (z, x, y)
        joints = [dataclasses.replace(j, offset=tuple(j.offset[k] for k in perm),
                                       channels=tuple(_Y_TO_Z[c[0]] + c[1:] for c in j.channels)) for j in joints]
    return Bvh(tuple(joints), 1.0 / fps, motion, source)


def from_named_ends(spec: list[tuple[str, str | None, tuple[float, float, float]]]) -> Spec:
    """A spec in test_rigmap's style (End Sites named "<parent>_End") in this module's (End Sites None)."""
    return [(None if n.endswith("_End") else n, p, o) for n, p, o in spec]


def bone_along_x(bvh: Bvh) -> Bvh:
    """The same motion written the way Bandai writes it: every joint's frame turned so its bone lies along
    local +X (-X on the right, names ending "_R"), six channels on every joint; the rest pose is no human pose.

    World positions of every joint stay the same; only offsets and rotation channels change.
    """
    from scipy.spatial.transform import Rotation

    from emosim.data.bvh import matrix_to_euler

    rot, trans = bvh.local_transforms()
    J = len(bvh.joints)
    kids = [[c for c in range(J) if bvh.parents[c] == j] for j in range(J)]
    up = np.eye(3)[int(np.argmax(np.abs(bvh.offsets).sum(axis=0)))]  # the axis the spine and legs run along
    turn = np.empty((J, 3, 3))
    for j in range(J):
        real = [c for c in kids[j] if np.linalg.norm(bvh.offsets[c]) > 1e-9]
        d = (max(real, key=lambda c: float(bvh.offsets[c] @ up)) if len(real) > 1 else real[0]) if real else j
        d = bvh.offsets[d] if np.linalg.norm(bvh.offsets[d]) > 1e-9 else up
        x = np.array([-1.0 if bvh.joints[j].name.endswith("_R") else 1.0, 0.0, 0.0])
        turn[j] = Rotation.align_vectors([d / np.linalg.norm(d)], [x])[0].as_matrix()
    joints, cols = [], []
    six = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    for j, joint in enumerate(bvh.joints):
        p = joint.parent
        A_p = turn[p] if p >= 0 else np.eye(3)
        off = A_p.T @ bvh.offsets[j]
        if joint.end_site:
            joints.append(dataclasses.replace(joint, offset=tuple(float(v) for v in off)))
            continue
        local = np.swapaxes(A_p, -1, -2) @ rot[:, j] @ turn[j]
        t = trans[:, j] if p < 0 else trans[:, j] @ A_p  # (A_p^T t) row-wise
        joints.append(BvhJoint(joint.name, p, tuple(float(v) for v in (off if p >= 0 else (0.0, 0.0, 0.0))), six))
        cols += [t, matrix_to_euler(local, "ZXY")]
    return Bvh(tuple(joints), bvh.frame_time_s, np.concatenate(cols, axis=1), bvh.source)
