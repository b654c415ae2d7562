"""Which map turns a BVH file into the 26 joints, with its unit, up axis and zero-length bones settled.

`resolve_rig` picks the map: the one the caller names, else the first
shipped rig (`RIGS`) whose detection names are all in the file, else one
inferred from the skeleton (`emosim.data.riginfer`). Hand-written maps win
over inference; `rig="infer"` asks for inference anyway.

Whatever the map, a zero-length bone between two of the 26 joints (the CMU
conversions put Neck and LeftShoulder at zero offset from Spine1, so T8,
Neck and both shoulders land on one point) is collapsed, then the joints on
it are interpolated (`collapse_zero_bones`): a collapsed inner joint moves
to a source joint of its own between its neighbours (CMU's Neck1) or
halfway along the bone; a collapsed end point is extended along the bone
before it. The result, `ResolvedRig`, says for each of the 26 joints which
source joint(s) it reads and how that was decided (`--rig-report`).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

from emosim.constants import BONES, FOOT_INDICES, JOINT_INDEX, JOINT_NAMES, PARENTS
from emosim.data.bvh import UNIT_TO_M, UP_AXES, Bvh, detect_unit, detect_up
from emosim.data.riginfer import (
    HAND_TIP_M,
    HEAD_TOP_M,
    chain_rules,
    extension_rule,
    forward_vectors,
    infer_rig,
    reference_poses,
    toe_rule,
)
from emosim.data.rigmap import JointRule, RigMap, load_rig
from emosim.data.rigtree import RigTree
from emosim.errors import DataError, RigError

__all__ = ["RIGS", "INFER", "ResolvedRig", "resolve_rig", "detect_rig", "find_shipped_rig", "collapse_zero_bones"]

#: Shipped rig maps, in auto-detection order.
RIGS: tuple[str, ...] = ("bandai", "cmu", "xsens", "emosim")
#: The rig name that asks for inference even when a shipped map fits.
INFER = "infer"
_MAP_HOW = {"name": "map", "along": "map, interpolated", "extend": "map, extended", "local": "map, extended",
            "rigid": "map, rigid"}


@dataclasses.dataclass(frozen=True)
class ResolvedRig:
    """The map a BVH file is read with, and how it came about.

    Attributes:
        rig: the map, zero-length bones collapsed (save it with `emosim.data.rigmap.save_rig_file`).
        unit: the file's length unit (a key of `emosim.data.bvh.UNIT_TO_M`).
        up: the file's up axis, "y" or "z".
        origin: "detected" (a shipped map fits the names), "given" (the caller's) or "inferred".
        how: per emosim joint (`JOINT_NAMES` order) how its rule came about: for
            inferred rigs "name", "topology", "interpolated", "end site",
            "extended" or "rigid"; for maps "map" (plus the rule kind); a
            collapsed zero-length bone says so.
        notes: how limbs, sides, unit and up were decided, one line each.
        source: the file.
    """

    rig: RigMap
    unit: str
    up: str
    origin: str
    how: tuple[str, ...]
    notes: tuple[str, ...] = ()
    source: str = ""

    def report(self) -> dict[str, Any]:
        """The report as plain data (JSON): the rig, unit, up, notes and one entry per joint."""
        return {
            "file": self.source,
            "rig": self.rig.name,
            "origin": self.origin,
            "unit": self.unit,
            "up": self.up,
            "notes": list(self.notes),
            "joints": [{"joint": n, "rule": r.describe(), "how": h} for n, r, h in zip(JOINT_NAMES, self.rig.rules, self.how)],
        }

    def report_lines(self) -> list[str]:
        """The report as text: a header, the notes, then one line per joint ("LeftHand  <- Hand_L  (name)")."""
        origin = {"detected": "shipped map, detected from the joint names", "given": "given",
                  "inferred": "inferred from the skeleton"}.get(self.origin, self.origin)
        lines = [f"rig {self.rig.name} ({origin}); unit {self.unit}, up {self.up}"]
        lines += [f"  {n}" for n in self.notes]
        width = max(len(n) for n in JOINT_NAMES)
        rules = [r.describe() for r in self.rig.rules]
        rwidth = max(len(r) for r in rules)
        lines += [f"{n:<{width}}  <- {r:<{rwidth}}  ({h})" for n, r, h in zip(JOINT_NAMES, rules, self.how)]
        return lines


def find_shipped_rig(bvh: Bvh) -> RigMap | None:
    """The first shipped rig map (`RIGS` order) whose detection names all appear in the file, or None."""
    for name in RIGS:
        rig = load_rig(name)
        if rig.matches(bvh.names):
            return rig
    return None


def _unknown(bvh: Bvh, why: str = "") -> str:
    what = f"and none could be inferred: {why}" if why else f"(joints {', '.join(j.name for j in bvh.joints if not j.end_site)})"
    return (f"{bvh.source or 'bvh'}: unknown BVH rig {what}; known rigs are {', '.join(RIGS)}; "
            f"pass rig= one of them or a rig .json file (see emosim/data/rigs/)")


def detect_rig(bvh: Bvh) -> RigMap:
    """The shipped rig map whose detection names all appear in the file (the first of `RIGS`).

    Raises:
        DataError: no shipped rig fits, listing the known rigs and the file's joints.
    """
    rig = find_shipped_rig(bvh)
    if rig is None:
        raise DataError(_unknown(bvh))
    return rig


def resolve_rig(
    bvh: Bvh,
    rig: str | os.PathLike | RigMap | None = None,
    unit: str | None = None,
    up: str | None = None,
    tree: RigTree | None = None,
) -> ResolvedRig:
    """The map, unit and up axis a BVH file is read with (see the module docstring).

    Args:
        bvh: the parsed file.
        rig: a shipped rig name, "infer", a rig .json path, a `RigMap`, or None
            (a shipped map if one fits, else inferred).
        unit: the length unit, or None: the map's declared unit, else detected from the head height.
        up: "y" or "z", or None: the map's declared axis, else detected.
        tree: `RigTree.from_bvh(bvh)` when the caller has built it.
    Raises:
        RigError: no shipped map fits and the skeleton cannot be mapped (one line saying what is missing).
        DataError: a bad unit or up axis, a map that needs joints the file lacks.
    """
    source = bvh.source or "bvh"
    if unit is not None and unit not in UNIT_TO_M:
        raise DataError(f"{source}: unit {unit!r}; expected one of {', '.join(UNIT_TO_M)}")
    if up is not None and up not in UP_AXES:
        raise DataError(f"{source}: up axis {up!r}; expected one of {', '.join(UP_AXES)}")
    if bvh.n_frames == 0:
        raise DataError(f"{source}: no frames (Frames: 0); a clip needs at least one")
    tree = tree or RigTree.from_bvh(bvh)
    rig_map = None
    if rig is None:
        rig_map = find_shipped_rig(bvh)
    elif isinstance(rig, RigMap):
        rig_map = rig
    elif str(rig) != INFER:
        rig_map = load_rig(rig)
    notes: tuple[str, ...] = ()
    if rig_map is None:
        try:
            inferred = infer_rig(bvh, unit, up, tree)
        except RigError as exc:
            if rig is not None:
                raise
            raise RigError(_unknown(bvh, exc.reason), reason=exc.reason) from None
        rig_map, how, notes, origin = inferred.rig, inferred.how, inferred.notes, "inferred"
        unit, up = unit or rig_map.unit, up or rig_map.up
    else:
        origin = "detected" if rig is None else "given"
        how = tuple(_MAP_HOW[r.kind] for r in rig_map.rules)
        # Unit scale 1 is enough here: only fixed-length rules depend on the
        # unit, and the head and ankles that detection reads do not.
        rough = rig_map.apply(tree.sample_pos, tree.sample_rot, tree.names, 1.0, source, tree.rest_world)
        feet, head = list(FOOT_INDICES), JOINT_INDEX["Head"]
        up = up or rig_map.up or detect_up(rough[:, head], rough[:, feet], source)
        axis = "xyz".index(up)
        if unit is None:
            unit = rig_map.unit
        if unit is None:
            unit = detect_unit(float(np.median(rough[:, head, axis] - rough[:, feet, axis].min(axis=1))), source)
    assert unit is not None and up is not None
    rig_map, fixed = collapse_zero_bones(rig_map, tree, UNIT_TO_M[unit], up, source)
    how = tuple(fixed.get(n, h) for n, h in zip(JOINT_NAMES, how))
    return ResolvedRig(rig_map, unit, up, origin, how, notes, source)


def _chain_child(j: int) -> int | None:
    kids = [c for c, p in enumerate(PARENTS) if p == j]
    if len(kids) > 1:  # T8 (or Pelvis): the spine goes on through the neck (or L5)
        kids = [c for c in kids if JOINT_NAMES[c] in ("Neck", "L5")]
    return kids[0] if kids else None


def collapse_zero_bones(rig: RigMap, tree: RigTree, metres_per_unit: float, up: str,
                        source: str = "") -> tuple[RigMap, dict[str, str]]:
    """The map with every zero-length emosim bone collapsed, then its joints interpolated.

    A bone is zero-length when its joints are never further apart than
    `tree.tol` (e.g. CMU's Spine1 -> Neck). An inner joint of it, and every
    emosim joint up to the next source joint of the map at a place of its
    own, is re-spread over the source joints between (`chain_rules`); an end
    point (head top, hand tip, toe) is extended from its joint.

    Args:
        rig: the map.
        tree: the file's skeleton.
        metres_per_unit: the file's unit, metres.
        up: the file's up axis.
        source: file name for messages.
    Returns:
        The map (the same object when nothing was zero-length) and, per changed joint, a note on what was done.
    Raises:
        RigError: a zero-length bone whose neighbours are no source joints to interpolate between.
    """
    names = tree.names
    index = {n: i for i, n in enumerate(names)}
    rules = list(rig.rules)
    notes: dict[str, str] = {}

    def points() -> np.ndarray:
        return dataclasses.replace(rig, rules=tuple(rules)).apply(
            tree.sample_pos, tree.sample_rot, names, metres_per_unit, source, tree.rest_world)

    def apart(pts: np.ndarray, a: int, b: int) -> bool:
        return float(np.median(np.linalg.norm(pts[:, a] - pts[:, b], axis=-1))) >= tree.tol

    def zero_bones(pts: np.ndarray) -> list[tuple[int, int]]:
        bones = np.asarray(BONES)
        lengths = np.median(np.linalg.norm(pts[:, bones[:, 1]] - pts[:, bones[:, 0]], axis=-1), axis=0)
        return [BONES[k] for k in np.flatnonzero(lengths < tree.tol)]

    def stuck(p: int, c: int, why: str) -> RigError:
        return RigError(f"{source or 'bvh'}: rig {rig.name!r}: bone {JOINT_NAMES[p]}->{JOINT_NAMES[c]} has zero length "
                        f"({rules[p].describe()} and {rules[c].describe()} coincide) and {why}")

    pts = points()
    for _ in range(len(BONES) + 1):
        zero = zero_bones(pts)
        if not zero:
            break
        p, c = zero[0]
        child = _chain_child(c)
        if child is None:  # an end point: extend the bone before it
            if rules[p].kind != "name":
                raise stuck(p, c, f"{JOINT_NAMES[p]} is no single source joint to extend from")
            j = index[rules[p].sources[0]]
            if JOINT_NAMES[c].endswith("Toe"):
                rules[c] = _toe(tree, rules, j, up, metres_per_unit, source)
            else:
                rules[c] = extension_rule(tree, j, HEAD_TOP_M if JOINT_NAMES[c] == "HeadTop" else HAND_TIP_M, source)
            notes[JOINT_NAMES[c]] = f"collapsed onto {JOINT_NAMES[p]} (zero-length bone), extended"
        else:
            a = p
            while rules[a].kind != "name":
                a = PARENTS[a]
                if a < 0:
                    raise stuck(p, c, "no joint above it reads a single source joint")
            b: int | None = child
            while b is not None and (rules[b].kind != "name" or not apart(pts, a, b)):
                b = _chain_child(b)
            if b is None:
                raise stuck(p, c, "no joint below it reads a source joint of its own")
            run = _between(a, b)[1:-1]
            new = chain_rules(tree, index[rules[a].sources[0]], index[rules[b].sources[0]], len(run))
            for joint, (rule, how, _) in zip(run, new):
                if rule == rules[joint] and apart(pts, joint, PARENTS[joint]):
                    continue
                rules[joint] = rule
                notes[JOINT_NAMES[joint]] = f"collapsed (zero-length bone {JOINT_NAMES[p]}->{JOINT_NAMES[c]}), {how}"
        before = pts
        pts = points()
        if np.array_equal(before, pts):
            raise stuck(p, c, "collapsing it changed nothing")
    if zero_bones(pts):
        p, c = zero_bones(pts)[0]
        raise stuck(p, c, "cannot be interpolated")
    if not notes:
        return rig, notes
    return dataclasses.replace(rig, rules=tuple(rules)), notes


def _toe(tree: RigTree, rules: list[JointRule], ankle: int, up: str, metres_per_unit: float,
         source: str) -> JointRule:
    """A toe for the map's ankle, forward as its hips and shoulders say, read off the rest pose where it stands."""
    index = {n: i for i, n in enumerate(tree.names)}
    single = [index[rules[I].sources[0]] if rules[I].kind == "name" else None
              for I in (JOINT_INDEX["Head"], JOINT_INDEX["LeftFoot"], JOINT_INDEX["RightFoot"])]
    if None in single:
        pos, rot = tree.sample_pos, tree.sample_rot
    else:
        pos, rot, _ = reference_poses(tree, single[0], single[1:], up)
    pts = RigMap("toe", tuple(rules)).apply(
        pos, rot, tree.names, metres_per_unit, source, tree.rest_world)
    left = (pts[:, JOINT_INDEX["LeftUpperLeg"]] - pts[:, JOINT_INDEX["RightUpperLeg"]]
            + pts[:, JOINT_INDEX["LeftUpperArm"]] - pts[:, JOINT_INDEX["RightUpperArm"]])
    return toe_rule(tree.names[ankle], rot[:, ankle], forward_vectors(left, up), up)


def _between(a: int, b: int) -> list[int]:
    """Emosim joints from a down the chain to b, both included (b below a)."""
    out = [b]
    while out[-1] != a:
        out.append(PARENTS[out[-1]])
        if out[-1] < 0:
            raise ValueError(f"{JOINT_NAMES[b]} is not below {JOINT_NAMES[a]}")
    return out[::-1]

