"""Rig inference: a 26-joint map for a BVH skeleton that no shipped map was written for.

`infer_rig` reads names first (`emosim.data.rignames`) and lets the
hierarchy decide where names say nothing or contradict each other:

1. Limbs. The chain ends (End Sites and childless joints) are grouped: ends
   that both lie within `CLUSTER_FRACTION` of the skeleton's longest path
   from the joint where they meet (finger tips of one hand, toe and heel of
   one foot, eyes and head top) form one limb end. While more than five remain, the shortest one
   that names do not call a head, arm or leg goes (twist bones, props).
   The five are labelled by names when these say head, two arms, two legs;
   else by the tree: the head is the end nearest all others along the tree,
   the arms the two nearest the head.
2. Torso. The pelvis is where the legs and the head branch apart; T8 is
   where the arms branch off the path from the pelvis to the head (the
   higher one if they differ). L5, L3 and T12 are the joints between, spread
   evenly by index, the missing ones interpolated halfway between their
   neighbours (Bandai's and CMU's maps do the same). The neck is the first
   joint above T8, interpolated when the arms leave from the neck itself (3ds
   Max Biped); the head is the last joint before the head's end.
3. Chains. An arm is clavicle, upper arm, elbow, hand: the last joints
   before the hand (where the fingers branch, or the joint before the arm's
   end); a rig without clavicles gets one halfway between T8 and the upper
   arm. A leg's hip, knee and ankle are the two longest consecutive bones
   after the pelvis; the toe is the joint after the ankle. Names override
   the chain positions when they give all of upper arm and elbow (hip, knee
   and ankle) in order. Twist joints are skipped.
4. End points. A non-zero End Site is used as it is; finger tips as rigid
   points of the hand ("rigid" rules: the hand stays one bone whatever the
   fingers do); missing ones are put `HEAD_TOP_M` / `HAND_TIP_M` beyond the
   head / hand along its bone, in its own frame (as the Bandai map). A
   missing toe is the ankle's End Site when that points forward, else a
   point `TOE_FORWARD_M` ahead of and `TOE_DOWN_M` below the ankle in the
   foot's average stance frame.
5. Geometry. Up is the axis along which the head is above the feet, the
   unit follows from the head's height (`emosim.data.bvh.detect_up`,
   `detect_unit`). Left and right come from names (Left/Right/L/R/_l/_r);
   where a pair has none, from the sampled poses: forward is where the feet
   (else the knees) point, left = up x forward.

Zero-length bones (CMU's LowerBack, LHipJoint, Neck and LeftShoulder at
zero offset) never become two emosim joints at one place: joints at their
neighbour's place are collapsed before anything is counted.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from emosim.constants import JOINT_NAMES
from emosim.data.bvh import UNIT_TO_M, Bvh, detect_unit, detect_up
from emosim.data.rignames import JointName, parse_joint_names
from emosim.data.rigmap import JointRule, RigMap
from emosim.data.rigtree import RigTree
from emosim.errors import RigError

__all__ = [
    "InferredRig",
    "infer_rig",
    "chain_rules",
    "extension_rule",
    "toe_rule",
    "forward_vectors",
    "reference_poses",
    "HEAD_TOP_M",
    "HAND_TIP_M",
    "TOE_FORWARD_M",
    "TOE_DOWN_M",
    "CLUSTER_FRACTION",
    "END_RANGE",
]

#: Head joint (skull base) to head top when a rig has no head End Site, metres (Bandai's map).
HEAD_TOP_M = 0.20
#: Wrist to hand tip when a rig has no hand End Site, metres (Bandai's map).
HAND_TIP_M = 0.18
#: A missing toe: this far ahead of the ankle, metres ...
TOE_FORWARD_M = 0.13
#: ... and this far below it, metres (an adult's ball of the foot).
TOE_DOWN_M = 0.05
#: Chain ends that both lie within this fraction of the longest tree path
#: from where they meet are one limb end (fingers, toes, face).
CLUSTER_FRACTION = 0.12
#: Inference gives up on more chain ends, or more limbs after grouping, than these (a human
#: skeleton with fingers and a face has well under a hundred ends and five limbs); their cost
#: grows with the square (ends) and the cube (limbs) of the count.
MAX_ENDS = 256
MAX_LIMBS = 32
#: A rig's own end point (End Site, finger tip) counts as head top, hand tip
#: or toe when it is this many times the default length away; else the default is used.
END_RANGE = (0.6, 1.6)

_ARM_ROLES = frozenset({"hand", "forearm", "upperarm", "collar", "shoulder", "finger"})
_LEG_ROLES = frozenset({"thigh", "shin", "foot", "toe", "heel"})
_HEAD_ROLES = frozenset({"head", "neck", "face"})
# Which name roles confirm each joint (sides apart).
_CONFIRMS: dict[str, frozenset[str]] = {
    "Pelvis": frozenset({"pelvis"}), "L5": frozenset({"spine"}), "L3": frozenset({"spine"}),
    "T12": frozenset({"spine"}), "T8": frozenset({"spine"}), "Neck": frozenset({"neck"}),
    "Head": frozenset({"head"}), "HeadTop": frozenset({"head"}),
    "Shoulder": frozenset({"collar", "shoulder"}), "UpperArm": frozenset({"upperarm", "shoulder"}),
    "Forearm": frozenset({"forearm"}), "Hand": frozenset({"hand"}), "HandTip": frozenset({"hand", "finger"}),
    "UpperLeg": frozenset({"thigh"}), "LowerLeg": frozenset({"shin"}), "Foot": frozenset({"foot"}),
    "Toe": frozenset({"toe"}),
}


@dataclasses.dataclass(frozen=True)
class InferredRig:
    """A rig map inferred from a skeleton, with how each joint was found.

    Attributes:
        rig: the map (name "inferred"; unit and up as detected or given).
        how: per emosim joint (`JOINT_NAMES` order) how its rule was chosen:
            "name" (the source joint's name says so), "topology" (its place in
            the hierarchy), "interpolated", "end site", "extended" or "rigid".
        notes: how limbs, sides, unit and up were decided, one line each.
    """

    rig: RigMap
    how: tuple[str, ...]
    notes: tuple[str, ...]


@dataclasses.dataclass
class _Limb:
    leaves: list[int]
    attach: int = -1
    reach: float = 0.0
    label: str | None = None
    side: str | None = None

    def tip(self, tree: RigTree) -> int:
        return max(self.leaves, key=lambda l: tree.dist(self.attach, l))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _cannot(source: str, what: str) -> RigError:
    return RigError(f"{source}: cannot map this skeleton onto the 26 joints: {what}", reason=what)


# ---------------------------------------------------------------- shared rules
def chain_rules(tree: RigTree, a: int, b: int, k: int, first: bool = False) -> list[tuple[JointRule, str, int | None]]:
    """Rules for k emosim joints strictly between source joints a and b (a spine, a neck, a clavicle).

    The joints between a and b at places of their own fill the k slots: all
    of them spread evenly by index when there are more than k (or the first
    k when `first`), else they take evenly spread slots and the empty slots
    are interpolated evenly between their filled neighbours.

    Returns:
        k tuples (rule, how, source joint or None), how being "topology" or "interpolated".
    """
    names = tree.names
    distinct = tree.distinct_between(a, b)
    m = len(distinct)
    slots: list[int | None] = [None] * k
    if m >= k:
        picks = range(k) if first else [int(np.floor((i + 1) * (m + 1) / (k + 1) + 0.5)) - 1 for i in range(k)]
        slots = [distinct[p] for p in picks]
    elif first:
        slots[:m] = distinct
    else:
        for i, j in enumerate(distinct):
            slots[int(np.floor((i + 1) * (k + 1) / (m + 1) + 0.5)) - 1] = j
    out: list[tuple[JointRule, str, int | None]] = []
    for i, j in enumerate(slots):
        if j is not None:
            out.append((JointRule("name", (names[j],)), "topology", j))
            continue
        lo = next((i0 for i0 in range(i - 1, -1, -1) if slots[i0] is not None), None)
        hi = next((i1 for i1 in range(i + 1, k) if slots[i1] is not None), None)
        u = a if lo is None else slots[lo]
        v = b if hi is None else slots[hi]
        lo_i = -1 if lo is None else lo
        hi_i = k if hi is None else hi
        t = (i - lo_i) / (hi_i - lo_i)
        out.append((JointRule("along", (names[u], names[v]), t=float(t)), "interpolated", None))
    return out


def extension_rule(tree: RigTree, j: int, length_m: float, source: str) -> JointRule:
    """A point `length_m` beyond joint j along its bone, fixed in j's frame (it follows j's own rotation)."""
    bone = tree.bone_into(j)
    n = float(np.linalg.norm(bone))
    if n < tree.tol:
        raise _cannot(source, f"joint {tree.names[j]!r} has no bone leading to it to extend")
    return JointRule("local", (tree.names[j],), offset_m=tuple(float(v) for v in bone / n * length_m))  # type: ignore[arg-type]


def forward_vectors(left: np.ndarray, up: str) -> np.ndarray:
    """Unit forward vectors (S, 3) in file axes from left vectors (S, 3): left x up, made horizontal."""
    e_up = np.eye(3)["xyz".index(up)]
    fwd = np.cross(left, e_up)
    fwd -= (fwd @ e_up)[:, None] * e_up
    n = np.linalg.norm(fwd, axis=-1, keepdims=True)
    return fwd / np.maximum(n, 1e-12)


def toe_rule(ankle: str, rotations: np.ndarray, forward: np.ndarray, up: str) -> JointRule:
    """A toe `TOE_FORWARD_M` ahead of and `TOE_DOWN_M` below the ankle, in the foot's mean frame.

    Args:
        ankle: the source ankle joint's name.
        rotations: (S, 3, 3) its world rotations on S reference frames (the rest pose, or sampled frames).
        forward: (S, 3) unit forward vectors on those frames, file axes.
        up: "y" or "z".
    """
    e_up = np.eye(3)["xyz".index(up)]
    target = forward * TOE_FORWARD_M - e_up * TOE_DOWN_M  # (S, 3) metres, world axes
    local = np.einsum("sba,sb->sa", rotations, target).mean(axis=0)
    local *= np.hypot(TOE_FORWARD_M, TOE_DOWN_M) / max(float(np.linalg.norm(local)), 1e-12)
    return JointRule("local", (ankle,), offset_m=tuple(float(v) for v in local))  # type: ignore[arg-type]


def reference_poses(tree: RigTree, head: int, ankles: list[int], up: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """Poses to read left, right and forward off: the rest pose if it stands, else the sampled frames.

    Most rigs' rest pose is a T-pose; Bandai's has every bone along one
    axis. A take's own motion can point a foot anywhere; a standing rest pose
    cannot.

    Returns:
        positions (S, J, 3), rotations (S, J, 3, 3) and whether they are the rest pose (S = 1).
    """
    a = "xyz".index(up)
    pos = tree.sample_pos
    height = float(np.median(pos[:, head, a] - pos[:, ankles, a].min(axis=1)))
    rest = tree.rest_world
    standing = bool(rest[head, a] - rest[ankles, a].max() > 0.6 * height
                    and abs(rest[ankles[0], a] - rest[ankles[-1], a]) < 0.1 * height)
    if standing:
        return rest[None], np.broadcast_to(np.eye(3), (1, len(rest), 3, 3)), True
    return pos, tree.sample_rot, False


# --------------------------------------------------------------------- limbs
def _label(tree: RigTree, names: tuple[JointName, ...], limb: _Limb) -> tuple[str | None, str | None]:
    """Limb label (head/arm/leg) and side that the names along the limb give, None where they do not agree."""
    joints = {j for leaf in limb.leaves for j in tree.path(limb.attach, leaf)[1:]}
    roles = {names[j].role for j in joints}
    kinds = {k for k, rs in (("arm", _ARM_ROLES), ("leg", _LEG_ROLES), ("head", _HEAD_ROLES)) if roles & rs}
    sides = [names[j].side for j in joints if names[j].side]
    side = None
    if sides:
        left = sides.count("left")
        side = "left" if left > len(sides) - left else "right" if left < len(sides) - left else None
    return (kinds.pop() if len(kinds) == 1 else None), side


def _attach(tree: RigTree, leaves: list[int], others: list[int]) -> int:
    """Where a group of chain ends joins the rest: the nearest ancestor with another group's end below it."""
    for a in tree.ancestors(tree.lca(*leaves)):
        if any(tree.is_ancestor(a, o) for o in others):
            return a
    return tree.ancestors(leaves[0])[-1]


def _missing(limbs: list[_Limb]) -> str:
    """What a skeleton with fewer than five limbs lacks, as far as the names tell."""
    counts = {k: sum(l.label == k for l in limbs) for k in ("head", "arm", "leg")}
    if any(l.label is None for l in limbs) or counts["head"] > 1 or counts["arm"] > 2 or counts["leg"] > 2:
        return "a human skeleton has five (a head, two arms, two legs)"
    parts = [one if n - counts[k] == 1 else both for k, n, one, both in
             (("head", 1, "a head", ""), ("arm", 2, "an arm", "both arms"), ("leg", 2, "a leg", "both legs"))
             if n > counts[k]]
    return "by the names it lacks " + " and ".join(parts)


def _find_limbs(tree: RigTree, names: tuple[JointName, ...], source: str) -> tuple[dict[str, list[_Limb]], str]:
    leaves = list(tree.leaves)
    if len(leaves) > MAX_ENDS:
        raise _cannot(source, f"it has {len(leaves)} chain ends; inference reads skeletons with up to {MAX_ENDS}")
    eps = CLUSTER_FRACTION * tree.diameter
    group = list(range(len(leaves)))  # union-find over chain ends

    def find(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    for i in range(len(leaves)):
        for k in range(i + 1, len(leaves)):
            # Both ends near where they meet: the fingers of a hand (not the hand and a forearm twist bone).
            meet = tree.lca(leaves[i], leaves[k])
            if max(tree.dist(leaves[i], meet), tree.dist(leaves[k], meet)) < eps:
                group[find(i)] = find(k)
    limbs = [_Limb([l for i, l in enumerate(leaves) if find(i) == r]) for r in sorted({find(i) for i in range(len(leaves))})]
    if len(limbs) > MAX_LIMBS:
        raise _cannot(source, f"it has {len(limbs)} separate limbs; inference reads skeletons with up to {MAX_LIMBS} "
                              "(a human skeleton has five: a head, two arms, two legs)")
    while True:
        for limb in limbs:
            others = [l for o in limbs if o is not limb for l in o.leaves]
            limb.attach = _attach(tree, limb.leaves, others)
            limb.reach = max(tree.dist(limb.attach, l) for l in limb.leaves)
            limb.label, limb.side = _label(tree, names, limb)
        if len(limbs) <= 5:
            break
        limbs.remove(min(limbs, key=lambda x: (x.label is not None, x.reach)))
    if len(limbs) < 5:
        ends = ", ".join(tree.names[l.tip(tree)] for l in limbs)
        raise _cannot(source, f"it has {len(limbs)} limb(s) (ending at {ends}); {_missing(limbs)}")
    labels = sorted(str(l.label) for l in limbs)
    if labels == ["arm", "arm", "head", "leg", "leg"]:
        return {k: [l for l in limbs if l.label == k] for k in ("head", "arm", "leg")}, "limbs from names"
    tips = [l.tip(tree) for l in limbs]
    d = np.array([[tree.dist(a, b) for b in tips] for a in tips])
    h = int(np.argmin(d.sum(axis=1)))
    near = [i for i in np.argsort(d[h]) if i != h]
    for i in range(5):
        limbs[i].label = "head" if i == h else "arm" if i in near[:2] else "leg"
    return ({k: [l for l in limbs if l.label == k] for k in ("head", "arm", "leg")},
            "limbs from the hierarchy (the head is the limb nearest all others along the tree, the arms the two nearest it)")


# --------------------------------------------------------------- the chains
def _end_joint(tree: RigTree, names: tuple[JointName, ...], limb: _Limb, start: int) -> tuple[int, list[int]]:
    """The last anatomical joint of a limb (hand, head) and the chain ends beyond it.

    Several ends (fingers, face) meet at that joint. A single end is the
    joint itself when it is a plain joint (a zero-offset End Site stands for
    its joint), else (a non-zero End Site, or a name such as "HeadTop_End")
    the point beyond the joint before it.
    """
    ends = sorted({tree.settled(l) for l in limb.leaves})
    on_limb = tree.path(start, limb.tip(tree))
    joint = tree.lca(*ends) if len(ends) >= 2 else -1
    if joint not in on_limb[1:]:
        e = tree.settled(limb.tip(tree))
        beyond = tree.bvh.joints[e].end_site or names[e].is_end
        joint = tree.settled(tree.parents[e]) if beyond and tree.parents[e] >= 0 else e
        if joint not in on_limb[1:]:
            joint = e
    tips = [l for l in limb.leaves if tree.is_ancestor(joint, l) and not tree.coincide(l, joint)]
    return joint, tips


def _end_point(tree: RigTree, names: tuple[JointName, ...], joint: int, tips: list[int], before: int,
               length_m: float, metres_per_unit: float, source: str) -> tuple[JointRule, str]:
    """The rule for a limb's end point (head top, hand tip) beyond `joint`, whose bone comes from `before`.

    Of the chain ends beyond the joint that lie along the bone (before ->
    joint) in the rest pose, the furthest is taken: the head's End Site
    rather than an eye, the middle finger rather than the thumb. It must be about as far as an
    end point is (`END_RANGE` times `length_m`): Bandai's 5-10 cm End Site
    stubs are none. Without one, the point is `length_m` beyond the joint.
    """
    rest = tree.rest_world  # where a rig puts its end points, whatever a take does with the fingers
    axis = _unit(rest[joint] - rest[before])
    best, best_along = None, 0.0
    for t in tips:
        dist = float(np.linalg.norm(rest[t] - rest[joint]))
        along = float((rest[t] - rest[joint]) @ axis)
        if along >= 0.7 * dist and along > best_along:
            best, best_along = t, along
    lo, hi = END_RANGE
    if best is None or not lo * length_m <= best_along * metres_per_unit <= hi * length_m:
        return extension_rule(tree, joint, length_m, source), "extended"
    best = tree.settled(best)  # a zero-offset End Site stands for its joint ("HeadTop_End")
    if all(tree.coincide(x, joint) for x in tree.path(joint, best)[1:-1]):
        how = "end site" if tree.bvh.joints[best].end_site else "name" if names[best].is_end else "topology"
        return JointRule("name", (tree.names[best],)), how
    return JointRule("rigid", (tree.names[joint], tree.names[best])), "rigid"


def _chain(tree: RigTree, names: tuple[JointName, ...], a: int, b: int) -> list[int]:
    """Joints strictly between a and b at places of their own, twist and helper joints skipped."""
    return [j for j in tree.distinct_between(a, b) if names[j].role != "twist"]


def _first(names: tuple[JointName, ...], chain: list[int], roles: set[str], start: int = 0, stop: int | None = None,
           last: bool = False) -> int | None:
    """Index in `chain` of the first (or last) joint in chain[start:stop] with one of `roles`."""
    hits = [k for k in range(start, len(chain) if stop is None else stop) if names[chain[k]].role in roles]
    return (hits[-1] if last else hits[0]) if hits else None


def _arm(tree: RigTree, names: tuple[JointName, ...], limb: _Limb, start: int, source: str) -> dict:
    hand, tips = _end_joint(tree, names, limb, start)
    chain = _chain(tree, names, start, hand)
    # Names: the elbow is the first forearm; the upper arm the last "arm" before it, else the last "shoulder"
    # (Xsens' and MotionBuilder's Shoulder follows a Collar; Mixamo's and CMU's is the clavicle).
    elbow = _first(names, chain, {"forearm"})
    upper = None
    if elbow is not None:
        upper = _first(names, chain, {"upperarm"}, stop=elbow, last=True)
        if upper is None:
            upper = _first(names, chain, {"shoulder"}, stop=elbow, last=True)
    if elbow is None or upper is None:
        if len(chain) < 2:
            shown = ", ".join(tree.names[j] for j in [start, *chain, hand])
            raise _cannot(source, f"an arm ({shown}) has {len(chain)} joint(s) between the spine and the hand; "
                                  f"expected an upper arm and an elbow at least")
        upper, elbow = len(chain) - 2, len(chain) - 1
    out: dict = {"UpperArm": chain[upper], "Forearm": chain[elbow], "Hand": hand}
    out["Shoulder"] = chain[upper - 1] if upper > 0 else chain_rules(tree, start, chain[upper], 1)[0]
    out["tips"] = tips
    return out


def _leg(tree: RigTree, names: tuple[JointName, ...], limb: _Limb, pelvis: int, source: str) -> dict:
    tip = tree.settled(limb.tip(tree))
    chain = _chain(tree, names, pelvis, tip) + ([tip] if not tree.coincide(tip, pelvis) else [])
    hip = _first(names, chain, {"thigh"})
    knee = None if hip is None else _first(names, chain, {"shin"}, start=hip + 1)
    ankle = None if knee is None else _first(names, chain, {"foot"}, start=knee + 1)
    if ankle is None:
        if len(chain) < 3:
            shown = ", ".join(tree.names[j] for j in [pelvis, *chain])
            raise _cannot(source, f"a leg ({shown}) has {len(chain)} joint(s) after the pelvis; "
                                  f"expected a hip, a knee and an ankle")
        seg = [tree.dist(pelvis if k == 0 else chain[k - 1], chain[k]) for k in range(len(chain))]
        hip = max(range(len(chain) - 2), key=lambda k: seg[k + 1] + seg[k + 2])  # thigh and shin: the longest pair
        knee, ankle = hip + 1, hip + 2
    return {"UpperLeg": chain[hip], "LowerLeg": chain[knee], "Foot": chain[ankle],
            "toe": chain[ankle + 1] if ankle + 1 < len(chain) else None}


# ---------------------------------------------------------------- the rig
def _sides(tree: RigTree, limbs: dict[str, list[_Limb]], arms: list[dict], legs: list[dict], pos: np.ndarray,
           up: str, source: str) -> tuple[np.ndarray, str, list[dict], list[dict]]:
    """Left vectors (S, 3) on the reference poses, a note on how, and the arms and legs ordered left, right.

    A pair whose names give opposite sides is ordered by them and says where
    left is; else left = up x forward, forward where the feet (else the
    knees) point, and each pair is ordered by which joint lies to the left.
    """
    e_up = np.eye(3)["xyz".index(up)]

    def flat(v: np.ndarray) -> np.ndarray:
        return v - (v @ e_up)[..., None] * e_up

    def named(pair: list[_Limb]) -> bool:
        return sorted(str(l.side) for l in pair) == ["left", "right"]

    def left_of(pair: list[_Limb], chains: list[dict], key: str) -> np.ndarray:
        k = [l.side for l in pair].index("left")
        return pos[:, chains[k][key]] - pos[:, chains[1 - k][key]]

    if named(limbs["leg"]) or named(limbs["arm"]):
        left = left_of(limbs["leg"], legs, "UpperLeg") if named(limbs["leg"]) else left_of(limbs["arm"], arms, "UpperArm")
        note = "left and right from the joint names"
    else:
        fwd = sum((flat(pos[:, leg["toe"]] - pos[:, leg["Foot"]]).mean(axis=0) for leg in legs if leg["toe"] is not None),
                  np.zeros(3))
        what = "the feet"
        if np.linalg.norm(fwd) < 0.02 * tree.diameter:
            fwd = sum(flat(pos[:, leg["LowerLeg"]] - 0.5 * (pos[:, leg["UpperLeg"]] + pos[:, leg["Foot"]])).mean(axis=0)
                      for leg in legs)
            what = "the knees"
        if np.linalg.norm(fwd) < 0.01 * tree.diameter:
            raise _cannot(source, "its names say no left or right, and neither the feet nor the knees point forward to tell")
        left = np.broadcast_to(np.cross(e_up, fwd), pos.shape[:1] + (3,))
        note = f"left and right from the skeleton: forward is where {what} point, left = up x forward"
    left = flat(left)
    towards = _unit(left.mean(axis=0))

    def left_first(pair: list[_Limb], chains: list[dict], key: str) -> list[dict]:
        if named(pair):
            return chains if pair[0].side == "left" else chains[::-1]
        d = float(flat(pos[:, chains[0][key]] - pos[:, chains[1][key]]).mean(axis=0) @ towards)
        if abs(d) < tree.tol:
            raise _cannot(source, f"cannot tell the left {key} from the right: they sit on the body's midline")
        return chains if d > 0 else chains[::-1]

    return left, note, left_first(limbs["arm"], arms, "UpperArm"), left_first(limbs["leg"], legs, "UpperLeg")


def _toe_like(ankle_to_end: np.ndarray, forward: np.ndarray, metres_per_unit: float) -> bool:
    """True if an ankle's End Site (S, 3 vectors from the ankle) points forward and is about a foot long."""
    length = float(np.median(np.linalg.norm(ankle_to_end, axis=-1))) * metres_per_unit
    lo, hi = END_RANGE
    toe = float(np.hypot(TOE_FORWARD_M, TOE_DOWN_M))
    return bool(np.median(np.einsum("sa,sa->s", _unit(ankle_to_end), forward)) > 0.5 and lo * toe <= length <= hi * toe)


def infer_rig(bvh: Bvh, unit: str | None = None, up: str | None = None, tree: RigTree | None = None) -> InferredRig:
    """Infer a rig map for a BVH skeleton (see the module docstring).

    Args:
        bvh: the parsed file.
        unit: its length unit (`emosim.data.bvh.UNIT_TO_M`), or None to detect it from the head height.
        up: "y" or "z", or None to detect it.
        tree: `RigTree.from_bvh(bvh)` when the caller has built it.
    Raises:
        RigError: the skeleton has no head, two arms, two legs or spine; the
            message says what is missing.
    """
    source = bvh.source or "bvh"
    if bvh.n_frames == 0:
        raise _cannot(source, "it has no frames to tell up from down")
    tree = tree or RigTree.from_bvh(bvh)
    names = parse_joint_names(bvh.names, [j.end_site for j in bvh.joints])
    limbs, limb_note = _find_limbs(tree, names, source)
    notes = [limb_note]
    head_limb = limbs["head"][0]
    head_tip = head_limb.tip(tree)
    leg_tips = [l.tip(tree) for l in limbs["leg"]]
    pelvis = tree.median(leg_tips[0], leg_tips[1], head_tip)
    torso = tree.path(pelvis, head_tip)
    attach = [tree.median(l.tip(tree), head_tip, pelvis) for l in limbs["arm"]]
    if pelvis in attach:
        raise _cannot(source, f"the arms and the legs branch from the same joint ({tree.names[pelvis]}): there is no spine")
    t8 = max(attach, key=torso.index)
    head, head_tips = _end_joint(tree, names, head_limb, t8)
    named_head = next((j for j in torso[torso.index(t8) + 1:] if names[j].role == "head" and not names[j].is_end
                       and not tree.coincide(j, t8)), None)
    if named_head is not None and head in torso and torso.index(named_head) < torso.index(head):
        head = named_head
        head_tips = [l for l in head_limb.leaves if tree.is_ancestor(head, l) and not tree.coincide(l, head)]
    if head not in torso or torso.index(head) <= torso.index(t8) or tree.coincide(head, t8):
        raise _cannot(source, f"no head joint above the shoulders (the head's chain ends at {tree.names[head_tip]})")
    arms = [_arm(tree, names, l, a, source) for l, a in zip(limbs["arm"], attach)]
    legs = [_leg(tree, names, l, pelvis, source) for l in limbs["leg"]]

    pos = tree.sample_pos
    if up is None:
        up = detect_up(pos[:, head], np.stack([pos[:, leg["Foot"]] for leg in legs], axis=1), source)
        notes.append(f"up axis {up}: the head is above the feet along it")
    a = "xyz".index(up)
    if unit is None:
        feet = [leg[k] for leg in legs for k in ("Foot", "toe") if leg[k] is not None]
        unit = detect_unit(float(np.median(pos[:, head, a] - pos[:, feet, a].min(axis=1))), source)
        notes.append(f"unit {unit}: from the head's height above the feet")
    mpu = UNIT_TO_M[unit]
    pos, rot, standing = reference_poses(tree, head, [leg["Foot"] for leg in legs], up)
    notes.append("geometry read off the rest pose (a standing pose)" if standing else
                 "geometry read off the sampled frames (the rest pose is no standing pose)")

    left, side_note, arms, legs = _sides(tree, limbs, arms, legs, pos, up, source)
    notes.append(side_note)

    rules: dict[str, JointRule] = {}
    how: dict[str, str] = {}

    def put(joint: str, value: int | tuple, side: str | None = None) -> None:
        if isinstance(value, tuple):  # (rule, how[, source joint])
            rules[joint], how[joint] = value[0], value[1]
            return
        rules[joint] = JointRule("name", (tree.names[value],))
        base = joint.replace("Left", "").replace("Right", "")
        how[joint] = "name" if names[value].matches(_CONFIRMS[base], side) else "topology"

    put("Pelvis", pelvis)
    for joint, value in zip(("L5", "L3", "T12"), chain_rules(tree, pelvis, t8, 3)):
        put(joint, value if value[2] is None else value[2])
    put("T8", t8)
    neck = _chain(tree, names, t8, head)
    named_neck = [j for j in neck if names[j].role == "neck"]
    put("Neck", (named_neck or neck)[0] if neck else chain_rules(tree, t8, head, 1)[0])
    put("Head", head)
    put("HeadTop", _end_point(tree, names, head, head_tips, (neck or [t8])[-1], HEAD_TOP_M, mpu, source))
    forward = forward_vectors(left, up)
    for side, arm in zip(("Left", "Right"), arms):
        for part in ("Shoulder", "UpperArm", "Forearm", "Hand"):
            put(side + part, arm[part], side.lower())
        put(side + "HandTip", _end_point(tree, names, arm["Hand"], arm["tips"], arm["Forearm"], HAND_TIP_M, mpu, source))
    for side, leg in zip(("Left", "Right"), legs):
        for part in ("UpperLeg", "LowerLeg", "Foot"):
            put(side + part, leg[part], side.lower())
        toe, ankle = leg["toe"], leg["Foot"]
        if toe is not None and not tree.bvh.joints[toe].end_site:
            put(side + "Toe", toe, side.lower())
        elif toe is not None and _toe_like(pos[:, toe] - pos[:, ankle], forward, mpu):
            put(side + "Toe", (JointRule("name", (tree.names[toe],)), "end site"))
        else:
            put(side + "Toe", (toe_rule(tree.names[ankle], rot[:, ankle], forward, up), "extended"))
    rig = RigMap(
        name="inferred",
        rules=tuple(rules[n] for n in JOINT_NAMES),
        unit=unit,
        up=up,
        description=f"Inferred by emosim from {Path(source).name} ({len(bvh.joints)} joints and End Sites); "
                    f"edit it and pass it back with --rig",
    )
    return InferredRig(rig, tuple(how[n] for n in JOINT_NAMES), tuple(notes))
