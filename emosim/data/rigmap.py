"""Rig joint maps: how a BVH skeleton's joints become the 26 emosim joints.

A map is a JSON data file (emosim/data/rigs/<name>.json) loaded into a frozen,
validated `RigMap`. For each of the 26 joints of `emosim.constants.JOINT_NAMES`
it gives one rule:

- ``"Hips"``: the world position of that source joint (or End Site,
  "<parent>_End").
- ``{"along": ["Hips", "Spine"], "t": 0.5}``: the point at fraction t of the
  arc length of the polyline through those source joints (for spines with
  fewer vertebrae than Xsens' L5/L3/T12).
- ``{"extend": ["Neck", "Head"], "k": 1.5}`` or ``{..., "length_m": 0.18}``:
  beyond the last joint along the direction from the one before it, by k times
  that segment or by a fixed length in metres.
- ``{"local": "Hand_L", "offset_m": [0.18, 0, 0]}``: a point fixed in a source
  joint's own frame, for End Sites that a rig leaves at zero offset (it
  follows the joint's rotation, e.g. the head's nod, where "extend" would not).
- ``{"rigid": ["LeftHand", "LeftHandIndex1_End"]}``: where the second joint
  sits in the rest pose (all rotations zero), carried by the first joint's
  frame: a finger tip that moves with the palm but not with the finger's own
  curl, so the hand stays one rigid bone.

Optional keys: "description", "detect" (source names that must all be present
for the rig to be auto-detected), "unit" and "up" (the rig's known units and
up axis, used when the caller passes none).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from emosim.constants import JOINT_NAMES
from emosim.data.bvh import UNIT_TO_M, UP_AXES
from emosim.errors import ConfigError, DataError
from emosim.io import atomic_write_text

__all__ = ["JointRule", "RigMap", "RIGS_DIR", "RULE_KINDS", "rig_names", "load_rig", "load_rig_file", "save_rig_file"]

RIGS_DIR = Path(__file__).resolve().parent / "rigs"
#: Rule kinds; a rule file spells "name" as a plain string.
RULE_KINDS: tuple[str, ...] = ("name", "along", "extend", "local", "rigid")
_UNITS = tuple(UNIT_TO_M)
_UPS = UP_AXES


@dataclasses.dataclass(frozen=True)
class JointRule:
    """How one emosim joint is computed from source joints.

    Attributes:
        kind: one of `RULE_KINDS` (see the module docstring).
        sources: source joint names the rule reads.
        t: fraction of the polyline ("along").
        k: extension ratio ("extend"), or None when `length_m` is used.
        length_m: extension length in metres ("extend"), or None.
        offset_m: (3,) offset in the source joint's frame, metres ("local").
    """

    kind: str
    sources: tuple[str, ...]
    t: float | None = None
    k: float | None = None
    length_m: float | None = None
    offset_m: tuple[float, float, float] | None = None

    def to_json(self) -> str | dict[str, Any]:
        """The rule as a rig file writes it (a plain name, or an object)."""
        if self.kind == "name":
            return self.sources[0]
        if self.kind == "along":
            return {"along": list(self.sources), "t": self.t}
        if self.kind == "extend":
            return {"extend": list(self.sources), **({"k": self.k} if self.k is not None else {"length_m": self.length_m})}
        if self.kind == "local":
            return {"local": self.sources[0], "offset_m": list(self.offset_m or (0.0, 0.0, 0.0))}
        return {"rigid": list(self.sources)}

    def describe(self) -> str:
        """One short line for reports, e.g. "along Hips..Spine t=0.5"."""
        if self.kind == "name":
            return self.sources[0]
        if self.kind == "along":
            return f"along {'..'.join(self.sources)} t={self.t:.3g}"
        if self.kind == "extend":
            how = f"k={self.k:.3g}" if self.k is not None else f"{self.length_m:.3g} m"
            return f"extend {'->'.join(self.sources)} {how}"
        if self.kind == "local":
            return f"local {self.sources[0]} +[{', '.join(f'{v:.3g}' for v in self.offset_m or ())}] m"
        return f"rigid {self.sources[1]} in {self.sources[0]}'s frame"


@dataclasses.dataclass(frozen=True)
class RigMap:
    """A validated joint map; `rules[i]` computes `JOINT_NAMES[i]`."""

    name: str
    rules: tuple[JointRule, ...]
    detect: tuple[str, ...] = ()
    unit: str | None = None
    up: str | None = None
    description: str = ""
    path: str = ""

    @property
    def source_names(self) -> tuple[str, ...]:
        """Every source joint name the map reads (sorted)."""
        return tuple(sorted({s for r in self.rules for s in r.sources}))

    def missing(self, names: tuple[str, ...] | list[str]) -> list[str]:
        """Source names this map needs that are not in `names`."""
        have = set(names)
        return [s for s in self.source_names if s not in have]

    def matches(self, names: tuple[str, ...] | list[str]) -> bool:
        """True if a skeleton with these joint names has everything this map needs and detects as it."""
        have = set(names)
        return all(d in have for d in self.detect) and not self.missing(names)

    def apply(
        self,
        positions: np.ndarray,
        rotations: np.ndarray,
        names: tuple[str, ...] | list[str],
        metres_per_unit: float,
        source: str = "",
        rest_positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """Source-joint world positions to the 26 emosim joints.

        Args:
            positions: (T, J, 3) source world positions, file units and axes.
            rotations: (T, J, 3, 3) source world rotations (for "local" and "rigid" rules).
            names: J source joint names.
            metres_per_unit: file unit in metres (to scale length_m/offset_m).
            source: file name for error messages.
            rest_positions: (J, 3) rest-pose positions (every rotation zero),
                file units; needed by "rigid" rules only.
        Returns:
            (T, 26, 3) positions in file units and axes.
        """
        missing = self.missing(names)
        if missing:
            raise DataError(f"{source or 'skeleton'}: rig {self.name!r} needs joints {', '.join(missing)} "
                            f"that the file lacks; it has {', '.join(names)}")
        if rest_positions is None and any(r.kind == "rigid" for r in self.rules):
            raise DataError(f"{source or 'skeleton'}: rig {self.name!r} has 'rigid' rules, which need the rest pose")
        idx = {n: i for i, n in enumerate(names)}
        P = np.asarray(positions, dtype=np.float64)
        out = np.empty((P.shape[0], len(JOINT_NAMES), 3))
        for j, rule in enumerate(self.rules):
            pts = [P[:, idx[s]] for s in rule.sources]
            if rule.kind == "name":
                out[:, j] = pts[0]
            elif rule.kind == "along":
                out[:, j] = _along(pts, rule.t)
            elif rule.kind == "extend":
                d = pts[-1] - pts[-2]
                if rule.k is not None:
                    out[:, j] = pts[-1] + rule.k * d
                else:
                    n = np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
                    out[:, j] = pts[-1] + d / n * (rule.length_m / metres_per_unit)
            elif rule.kind == "local":
                R = np.asarray(rotations)[:, idx[rule.sources[0]]]
                off = np.asarray(rule.offset_m) / metres_per_unit
                out[:, j] = pts[0] + R @ off
            else:  # rigid: at rest every joint frame is the file frame, so the rest difference is the local offset
                R = np.asarray(rotations)[:, idx[rule.sources[0]]]
                rest = np.asarray(rest_positions, dtype=np.float64)
                out[:, j] = pts[0] + R @ (rest[idx[rule.sources[1]]] - rest[idx[rule.sources[0]]])
        return out

    def to_json(self) -> dict[str, Any]:
        """The map as a rig file holds it (`load_rig_file` reads it back to an equal map)."""
        return {
            "name": self.name,
            "description": self.description,
            "detect": list(self.detect),
            "unit": self.unit,
            "up": self.up,
            "joints": {n: r.to_json() for n, r in zip(JOINT_NAMES, self.rules)},
        }


def _along(points: list[np.ndarray], t: float) -> np.ndarray:
    """Point at arc-length fraction t of the per-frame polyline through `points` (each (T, 3))."""
    seg = np.stack([b - a for a, b in zip(points[:-1], points[1:])], axis=1)  # (T, S, 3)
    lengths = np.linalg.norm(seg, axis=-1)
    cum = np.concatenate([np.zeros((seg.shape[0], 1)), np.cumsum(lengths, axis=1)], axis=1)
    target = t * cum[:, -1]
    rows = np.arange(seg.shape[0])
    s = np.clip((cum[:, 1:] < target[:, None]).sum(axis=1), 0, seg.shape[1] - 1)
    seg_len = lengths[rows, s]
    frac = np.divide(target - cum[rows, s], seg_len, out=np.zeros_like(seg_len), where=seg_len > 0)
    return np.stack(points, axis=1)[rows, s] + frac[:, None] * seg[rows, s]


# ------------------------------------------------------------------ loading
def _bad(path: str, msg: str) -> ConfigError:
    return ConfigError(f"rig file {path}: {msg}")


def _number(path: str, key: str, field: str, value: Any, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise _bad(path, f"joint {key!r}: {field} = {value!r}; expected a finite number")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise _bad(path, f"joint {key!r}: {field} = {value!r}; expected a number in [{lo}, {hi}]")
    return float(value)


def _names(path: str, key: str, field: str, value: Any, count: int | None = None, at_least: int = 1) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise _bad(path, f"joint {key!r}: {field} = {value!r}; expected a list of source joint names")
    if (count is not None and len(value) != count) or len(value) < at_least:
        want = f"{count}" if count is not None else f"at least {at_least}"
        raise _bad(path, f"joint {key!r}: {field} lists {len(value)} names; expected {want}")
    return tuple(value)


def _rule(path: str, key: str, value: Any) -> JointRule:
    if isinstance(value, str) and value:
        return JointRule("name", (value,))
    objects = RULE_KINDS[1:]
    if not isinstance(value, dict):
        raise _bad(path, f"joint {key!r}: {value!r}; expected a source joint name or an object with one of "
                         f"{', '.join(repr(k) for k in objects)}")
    kinds = [k for k in objects if k in value]
    if len(kinds) != 1:
        raise _bad(path, f"joint {key!r}: {sorted(value)}; expected exactly one of {', '.join(repr(k) for k in objects)}")
    kind = kinds[0]
    allowed = {"along": {"along", "t"}, "extend": {"extend", "k", "length_m"}, "local": {"local", "offset_m"},
               "rigid": {"rigid"}}[kind]
    extra = sorted(set(value) - allowed)
    if extra:
        raise _bad(path, f"joint {key!r}: unknown key {extra[0]!r} for an {kind!r} rule; expected {', '.join(sorted(allowed))}")
    if kind == "along":
        if "t" not in value:
            raise _bad(path, f"joint {key!r}: 'along' rule needs 't' (fraction in [0, 1])")
        return JointRule("along", _names(path, key, "along", value["along"], at_least=2),
                         t=_number(path, key, "t", value["t"], 0.0, 1.0))
    if kind == "extend":
        if ("k" in value) == ("length_m" in value):
            raise _bad(path, f"joint {key!r}: 'extend' rule needs exactly one of 'k', 'length_m'")
        srcs = _names(path, key, "extend", value["extend"], count=2)
        if "k" in value:
            return JointRule("extend", srcs, k=_number(path, key, "k", value["k"], 0.0, 10.0))
        return JointRule("extend", srcs, length_m=_number(path, key, "length_m", value["length_m"], 0.0, 2.0))
    if kind == "rigid":
        return JointRule("rigid", _names(path, key, "rigid", value["rigid"], count=2))
    srcs = _names(path, key, "local", value["local"], count=1)
    off = value.get("offset_m")
    if not isinstance(off, list) or len(off) != 3:
        raise _bad(path, f"joint {key!r}: offset_m = {off!r}; expected [x, y, z] in metres")
    return JointRule("local", srcs, offset_m=tuple(_number(path, key, "offset_m", v, -2.0, 2.0) for v in off))  # type: ignore[arg-type]


def load_rig_file(path: str | os.PathLike) -> RigMap:
    """Load and validate a rig map JSON file.

    Raises:
        ConfigError: naming the file, the bad key or value and the valid options.
    """
    path = Path(path)
    p = str(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"rig file {p}: not found") from None
    except json.JSONDecodeError as exc:
        raise _bad(p, f"invalid JSON at line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise _bad(p, "expected a JSON object")
    known = {"name", "description", "detect", "unit", "up", "joints"}
    extra = sorted(set(data) - known)
    if extra:
        raise _bad(p, f"unknown key {extra[0]!r}; expected {', '.join(sorted(known))}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _bad(p, f"name = {name!r}; expected a non-empty string")
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise _bad(p, "missing 'joints': an object with one rule per emosim joint")
    unknown = [k for k in joints if k not in JOINT_NAMES]
    if unknown:
        raise _bad(p, f"unknown joint {unknown[0]!r}; expected one of {', '.join(JOINT_NAMES)}")
    absent = [n for n in JOINT_NAMES if n not in joints]
    if absent:
        raise _bad(p, f"no rule for joint(s) {', '.join(absent)}; every one of the 26 emosim joints needs one")
    unit, up = data.get("unit"), data.get("up")
    if unit is not None and unit not in _UNITS:
        raise _bad(p, f"unit = {unit!r}; expected one of {', '.join(_UNITS)} or null")
    if up is not None and up not in _UPS:
        raise _bad(p, f"up = {up!r}; expected one of {', '.join(_UPS)} or null")
    detect = data.get("detect", [])
    if not isinstance(detect, list) or not all(isinstance(d, str) for d in detect):
        raise _bad(p, f"detect = {detect!r}; expected a list of source joint names")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _bad(p, f"description = {description!r}; expected a string")
    rules = tuple(_rule(p, n, joints[n]) for n in JOINT_NAMES)
    return RigMap(name, rules, tuple(detect), unit, up, description, p)


def save_rig_file(rig: RigMap, path: str | os.PathLike) -> Path:
    """Write a rig map as a JSON rig file, atomically, one joint per line; returns the path (pass it back with rig=)."""
    path = Path(path)
    data = rig.to_json()
    head = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in data.items() if k != "joints")
    joints = ",\n".join(f"    {json.dumps(n)}: {json.dumps(r)}" for n, r in data["joints"].items())
    atomic_write_text(path, f"{{\n{head},\n  \"joints\": {{\n{joints}\n  }}\n}}\n")
    return path


def rig_names() -> tuple[str, ...]:
    """Names of the rig maps shipped in emosim/data/rigs (sorted)."""
    return tuple(sorted(f.stem for f in RIGS_DIR.glob("*.json")))


@functools.lru_cache(maxsize=None)
def _shipped(name: str) -> RigMap:
    return load_rig_file(RIGS_DIR / f"{name}.json")  # frozen, so one copy can serve every caller


def load_rig(name_or_path: str | os.PathLike) -> RigMap:
    """A shipped rig map by name ("bandai", "cmu", "xsens", "emosim") or a JSON file path."""
    text = str(name_or_path)
    if text in rig_names():
        return _shipped(text)
    if text.endswith(".json") or os.sep in text:
        return load_rig_file(text)
    raise ConfigError(f"unknown rig {text!r}; expected one of {', '.join(rig_names())} or a .json rig file")
