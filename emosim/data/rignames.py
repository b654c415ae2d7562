"""What a BVH joint's name says: body part, side and whether it is an end point.

Rig inference (`emosim.data.riginfer`) reads names first and the hierarchy
where names say nothing. A name is normalised before it is matched:

- a prefix that every joint shares ("mixamorig:", "Bip01 ", "Character1_",
  "Skeleton1_") and any namespace up to the last ':' or '|' are dropped;
- it is split into words at separators (space, _ - . :), at camel case
  ("LeftUpLeg" -> left up leg, "LUArm" -> l u arm) and at digits;
- side words (left, l, lf, lft / right, r, rt, rgt) become the side, also
  when glued on ("lefthand"); "L5", "T12", "C7" stay vertebrae;
- a last word end, nub, tip, top or site ("HeadTop_End", "Bip01 HeadNub")
  marks an end point; End Sites are end points of their joint.

The remaining words are matched against a vocabulary per body part (ROLES).
Some names mean different things in different rigs: "Shoulder" is the
clavicle in Mixamo and CMU but the upper arm in Xsens and MotionBuilder,
where "Collar" is the clavicle. Such a name gets role "shoulder", and the
hierarchy decides which it is.
"""

from __future__ import annotations

import dataclasses
import os
import re
from typing import Sequence

__all__ = ["ROLES", "JointName", "parse_joint_names", "split_words"]

#: Body-part roles a name can have. "shoulder" is ambiguous (clavicle or
#: upper arm); "twist" marks helper joints (twist, roll, IK, props) that are
#: no anatomical joint; "hipjoint" is a pelvis-side hip helper (CMU's LHipJoint).
ROLES: tuple[str, ...] = (
    "pelvis", "spine", "neck", "head", "face",
    "collar", "shoulder", "upperarm", "forearm", "hand", "finger",
    "hipjoint", "thigh", "shin", "foot", "toe", "heel",
    "twist", "root",
)

_LEFT = {"left", "l", "lf", "lft", "lt"}
_RIGHT = {"right", "r", "rt", "rgt"}
_END = {"end", "nub", "tip", "top", "site", "effector"}
_SEPARATORS = " _-.:|"
# Words rig tools put before every name ("DEF-thigh.L", "jnt_Spine", "b_Hips").
_TOOL_WORDS = {"def", "org", "mch", "jnt", "jt", "bn", "bone", "b", "j", "sk", "skel", "rig", "mixamorig", "bip",
               "biped", "character", "char", "joint"}
_WORDS = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")
_TWIST = {"twist", "roll", "bend", "helper", "share", "ik", "pole", "target", "prop", "weapon", "dummy", "null",
          "socket", "adjust", "corrective", "extra", "aux", "attach", "slot"}
_FACE = {"eye", "eyes", "jaw", "brow", "lip", "lips", "cheek", "nose", "tongue", "teeth", "mouth", "ear", "ears",
         "chin", "eyelid", "lid", "face"}
# (role, regular expression on the words joined without spaces), first match wins.
_VOCABULARY: tuple[tuple[str, re.Pattern[str]], ...] = tuple((role, re.compile(rx)) for role, rx in (
    ("finger", r"thumb|index|middle|ring|pinky|pinkie|little|finger|digit|metacarpal|carpal|inhand|knuckle|phalan"),
    ("toe", r"toe|^ball"),
    ("heel", r"heel"),
    ("foot", r"foot|ankle|tarsal"),
    ("hipjoint", r"hipjoint"),
    ("thigh", r"upleg|upperleg|uleg|thigh|femur|legupper"),
    ("shin", r"lowerleg|loleg|lowleg|knee|shin|calf|tibia|crus|leg"),
    ("neck", r"neck|^c\d+$|cervical"),
    ("head", r"head|skull|cranium"),
    ("collar", r"collar|clavicle|clav|scapula"),
    ("shoulder", r"shoulder|shldr"),
    ("forearm", r"forearm|lowerarm|loarm|lowarm|^farm$|elbow|radius|ulna|armlower"),
    ("upperarm", r"upperarm|uparm|^uarm$|humerus|bicep|arm"),
    ("hand", r"hand|wrist|palm"),
    ("pelvis", r"^(hips?|pelvis|cog|com|centerofmass|centreofmass|roothips?)$|pelvis"),
    ("spine", r"spine|chest|abdomen|^abs?$|torso|waist|back|lumbar|thora|trunk|belly|stomach|sternum|^[lt]\d+$"),
    ("root", r"^(root|reference|armature|scene|world|origin|master|trajectory)$"),
))


@dataclasses.dataclass(frozen=True)
class JointName:
    """A joint name read for rig inference.

    Attributes:
        raw: the name as in the file.
        words: lowercase words left after dropping the shared prefix, the side and the end word.
        side: "left", "right" or None.
        role: one of `ROLES`, or None when the vocabulary knows no word of it.
        is_end: an end point: an End Site, or a name ending in end/nub/tip/top/site.
    """

    raw: str
    words: tuple[str, ...]
    side: str | None
    role: str | None
    is_end: bool

    def matches(self, roles: set[str] | frozenset[str], side: str | None = None) -> bool:
        """True if the role is one of `roles` and, when `side` is given, the side is that one."""
        return self.role in roles and (side is None or self.side == side)


def split_words(name: str) -> list[str]:
    """Lowercase words of a joint name: separators, camel case and digits split it; runs of two capitals too ("LU")."""
    out: list[str] = []
    for w in _WORDS.findall(name):
        out.extend([w.lower()] if len(w) > 2 or not w.isupper() else list(w.lower()))
    return out


def _shared_prefix(names: Sequence[str]) -> str:
    """The prefix every name shares, cut after its last separator ("mixamorig:", "Bip01 ")."""
    if len(names) < 2:
        return ""
    # A trailing separator lets a root named exactly "Bip01" share "Bip01 " with "Bip01 Pelvis".
    common = os.path.commonprefix([n + " " for n in names])
    cut = max(common.rfind(c) for c in _SEPARATORS)
    return common[: cut + 1] if cut >= 0 else ""


def _side_and_words(words: list[str]) -> tuple[str | None, list[str]]:
    if len(words) >= 2 and words[0] in ("l", "t", "c") and words[1].isdigit():
        words = [words[0] + words[1]] + words[2:]  # a vertebra ("L5", "T12", "C7"), not a side
    sides = {"left" for w in words if w in _LEFT} | {"right" for w in words if w in _RIGHT}
    rest = [w for w in words if w not in _LEFT and w not in _RIGHT]
    if not sides:  # glued on: "lefthand", "rightupleg"
        for k, w in enumerate(rest):
            for side in ("left", "right"):
                if w.startswith(side) and len(w) > len(side):
                    sides.add(side)
                    rest[k] = w[len(side):]
    return (sides.pop() if len(sides) == 1 else None), rest


def _role(words: list[str]) -> str | None:
    if not words:
        return None
    if any(w in _TWIST for w in words) or any(w.endswith(("twist", "roll")) for w in words):
        return "twist"
    if any(w in _FACE for w in words):
        return "face"
    core = "".join(w for w in words if not w.isdigit() or re.fullmatch(r"[ltc]\d+", w))
    core = core or "".join(words)
    for role, rx in _VOCABULARY:
        if rx.search(core):
            return role
    return None


def parse_joint_names(names: Sequence[str], end_sites: Sequence[bool] | None = None) -> tuple[JointName, ...]:
    """Read every joint name of a skeleton (End Sites take their joint's name, marked as end points).

    Args:
        names: joint names in file order; End Sites named "<joint>_End" as `emosim.data.bvh` names them.
        end_sites: per name, True for an End Site.
    """
    end_sites = list(end_sites) if end_sites is not None else [False] * len(names)
    bases = [re.sub(r"_End\d*$", "", n) if e else n for n, e in zip(names, end_sites)]
    prefix = _shared_prefix([b for b, e in zip(bases, end_sites) if not e])
    out = []
    for raw, base, end_site in zip(names, bases, end_sites):
        text = base[len(prefix):] if base.startswith(prefix) else (base if base + " " != prefix else "")
        text = re.split(r"[:|]", text)[-1]  # a namespace of its own ("Actor1:Hips")
        words = split_words(text)
        while len(words) > 1 and (words[0] in _TOOL_WORDS or words[0].isdigit()):
            words = words[1:]
        side, words = _side_and_words(words)
        is_end = end_site
        while len(words) > 1 and words[-1] in _END:
            words = words[:-1]
            is_end = True
        if words and re.fullmatch(r"[a-z]+(end|nub|tip)", words[-1]) and _role(words[:-1] + [words[-1][:-3]]):
            words = words[:-1] + [words[-1][:-3]]
            is_end = True
        role = _role(words)
        if role == "pelvis" and side is not None and words[-1] in ("hip", "hips"):
            role = "thigh"  # "LeftHip" is the hip joint of one leg (Xsens, MotionBuilder); "Hip" alone is the pelvis
        out.append(JointName(raw, tuple(words), side, role, is_end))
    return tuple(out)
