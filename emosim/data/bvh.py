"""BVH (Biovision Hierarchy) motion files: parse, write, forward kinematics.

Our own small reader/writer, chosen over bvhio by measurement (see
bench/bvh_parsers.py): the MOTION block is parsed by numpy in one call, and
every malformed file raises `emosim.errors.ParseError` with the file and the
1-based line.

Conventions (the de-facto BVH ones, as in Biovision's spec and CMU's files):

- Each joint's local transform is a translation then a rotation. The
  translation is the OFFSET, except along the axes that have position channels,
  where the channel value replaces the offset (Bandai stores constant offsets
  in the non-root translation channels; CMU/Xsens roots have offset 0).
- The rotation channels compose in the order listed, as intrinsic rotations:
  "Zrotation Xrotation Yrotation" means R = Rz(a) @ Rx(b) @ Ry(c), column
  vectors, angles in degrees.
- An End Site has no channels; it is kept as a joint named
  "<parent>_End" ("<parent>_End2", ... if a joint has several).

Positions from `Bvh.forward_kinematics` are in the file's own units and axes;
`to_world_m` converts them to the project frame (metres, Z up, right-handed).
"""

from __future__ import annotations

import dataclasses
import io
import os
import re
from pathlib import Path

import numpy as np

from emosim.errors import DataError, ParseError
from emosim.geometry import AXIS_INDEX, euler_to_matrix, matrix_to_euler, orthonormal_frames, rotation_between
from emosim.limits import check_fps, check_limit, current_limits
from emosim.io import atomic_write_text

__all__ = [
    "Bvh",
    "BvhJoint",
    "CHANNEL_NAMES",
    "UNIT_TO_M",
    "UP_AXES",
    "parse_bvh",
    "read_bvh",
    "format_bvh",
    "write_bvh",
    "euler_to_matrix",
    "matrix_to_euler",
    "detect_unit",
    "detect_up",
    "to_world_m",
    "positions_to_bvh",
    "clip_to_bvh",
    "write_clip_bvh",
    "stress_hierarchy_bvh",
]

CHANNEL_NAMES: tuple[str, ...] = (
    "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation",
)
#: Metres per file unit.
#: "cmu" is the CMU mocap conversions' unit, 1/0.45 inch (the ASF length scale).
UNIT_TO_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
UP_AXES: tuple[str, ...] = ("y", "z")
# file (x, y, z) -> project (x, y, z), Z up. For Y-up files this is the cyclic
# permutation (x, y, z) -> (z, x, y): a proper rotation (det +1), so
# handedness is kept, and a Y-up actor facing +Z with left +X (BVH's usual
# layout, Bandai's too) ends up facing +X with left +Y, the project's layout.
_TO_Z_UP: dict[str, np.ndarray] = {
    "y": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "z": np.eye(3),
}


@dataclasses.dataclass(frozen=True)
class BvhJoint:
    """One joint (or End Site) of a BVH hierarchy.

    Attributes:
        name: joint name; End Sites are named "<parent>_End".
        parent: index of the parent in `Bvh.joints`, -1 for the root.
        offset: (3,) rest translation from the parent, file units.
        channels: channel names in file order, e.g. ("Zrotation", "Xrotation", "Yrotation").
        end_site: True for an End Site (no channels).
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...] = ()
    end_site: bool = False


@dataclasses.dataclass(frozen=True, eq=False)
class Bvh:
    """A parsed BVH file: the hierarchy plus the raw channel values.

    Attributes:
        joints: joints in file (depth-first) order, parents before children,
            End Sites included.
        frame_time_s: seconds per frame.
        motion: (T, C) float64 channel values in file order (degrees for
            rotations, file units for positions).
        source: the file path, or a label for text parsed from memory.
    """

    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        motion = np.asarray(self.motion, dtype=np.float64)
        if motion.ndim != 2 or motion.shape[1] != self.n_channels:
            raise DataError(f"{self.source or 'bvh'}: motion has shape {motion.shape}; expected (T, {self.n_channels})")
        motion.setflags(write=False)
        object.__setattr__(self, "motion", motion)

    @property
    def names(self) -> tuple[str, ...]:
        """Joint names, End Sites included."""
        return tuple(j.name for j in self.joints)

    @property
    def parents(self) -> tuple[int, ...]:
        """Parent index per joint (-1 for the root)."""
        return tuple(j.parent for j in self.joints)

    @property
    def offsets(self) -> np.ndarray:
        """(J, 3) rest offsets in file units."""
        return np.array([j.offset for j in self.joints], dtype=np.float64).reshape(-1, 3)

    @property
    def n_channels(self) -> int:
        """Total number of channels C, the values per frame line."""
        return sum(len(j.channels) for j in self.joints)

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second, 1 / frame_time_s."""
        return 1.0 / self.frame_time_s

    def channel_slices(self) -> list[slice]:
        """Per joint, the columns of `motion` holding its channels."""
        out, start = [], 0
        for j in self.joints:
            out.append(slice(start, start + len(j.channels)))
            start += len(j.channels)
        return out

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame local rotations (T, J, 3, 3) and translations (T, J, 3), file units."""
        T, J = self.n_frames, len(self.joints)
        rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
        trans = np.broadcast_to(self.offsets, (T, J, 3)).copy()
        for j, (joint, sl) in enumerate(zip(self.joints, self.channel_slices())):
            if not joint.channels:
                continue
            values = self.motion[:, sl]
            rot_axes, rot_cols = [], []
            for k, ch in enumerate(joint.channels):
                axis = AXIS_INDEX[ch[0]]
                if ch.endswith("position"):
                    trans[:, j, axis] = values[:, k]
                else:
                    rot_axes.append(ch[0])
                    rot_cols.append(k)
            if rot_axes:
                rot[:, j] = euler_to_matrix(values[:, rot_cols], "".join(rot_axes))
        return rot, trans

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (T, J, 3) and rotations (T, J, 3, 3) of every joint and End Site.

        Positions are in the file's units and axes (see `to_world_m`).
        """
        rot, trans = self.local_transforms()
        T, J = rot.shape[:2]
        world_rot = np.empty_like(rot)
        world_pos = np.empty((T, J, 3))
        for j, p in enumerate(self.parents):
            if p < 0:
                world_rot[:, j] = rot[:, j]
                world_pos[:, j] = trans[:, j]
            else:
                world_rot[:, j] = world_rot[:, p] @ rot[:, j]
                world_pos[:, j] = world_pos[:, p] + np.einsum("tab,tb->ta", world_rot[:, p], trans[:, j])
        return world_pos, world_rot

    def positions(self) -> np.ndarray:
        """World positions (T, J, 3) in file units and axes (forward kinematics)."""
        return self.forward_kinematics()[0]

    def index(self, name: str) -> int:
        """Index of a joint by name, with an error listing the names on a typo."""
        try:
            return self.names.index(name)
        except ValueError:
            raise DataError(f"{self.source or 'bvh'}: no joint {name!r}; joints are {', '.join(self.names[:50])}{' ...' if len(self.names) > 50 else ''}") from None


# ------------------------------------------------------------------ parsing
_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class _Tokens:
    """Header tokens with their 1-based line numbers; braces are split off names."""

    def __init__(self, lines: list[str], path: str):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.motion_line: int | None = None  # index into `lines` of the MOTION keyword
        for i, raw in enumerate(lines):
            parts = raw.replace("{", " { ").replace("}", " } ").split()
            if "MOTION" in parts:  # "}" and MOTION may share a line; the header starts on the next
                self.items.extend((p, i + 1) for p in parts[: parts.index("MOTION") + 1])
                self.motion_line = i
                break
            self.items.extend((p, i + 1) for p in parts)
        self.pos = 0
        self.last_line = len(lines)

    def peek(self) -> tuple[str | None, int]:
        if self.pos < len(self.items):
            return self.items[self.pos]
        return None, self.last_line

    def next(self, what: str) -> tuple[str, int]:
        tok, line = self.peek()
        if tok is None:
            raise ParseError(self.path, line, f"unexpected end of file; expected {what}")
        self.pos += 1
        return tok, line

    def rest_of_line(self, line: int) -> list[str]:
        out = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line and self.items[self.pos][0] not in "{}":
            out.append(self.items[self.pos][0])
            self.pos += 1
        return out

    def expect(self, value: str, what: str) -> int:
        tok, line = self.next(what)
        if tok != value:
            raise ParseError(self.path, line, f"expected {what}, got {tok[:40]!r}")
        return line


def _number(tok: str, line: int, path: str, what: str) -> float:
    if not _NUM.match(tok) or not np.isfinite(float(tok)):
        raise ParseError(path, line, f"{what}: {tok[:40]!r} is not a finite number")
    return float(tok)


@dataclasses.dataclass
class _OpenJoint:
    """A joint whose '{' has been read and whose '}' has not: the parser's explicit stack entry."""

    name: str
    index: int
    parent: int
    open_line: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    n_end: int = 0


def _parse_hierarchy(toks: _Tokens, root: str, root_line: int) -> list[BvhJoint]:
    """The joints from the ROOT's '{' to its '}', in file order.

    Iterative (an explicit stack, so a 10,000-deep hierarchy needs no
    recursion) and linear in the number of tokens (names are checked for
    repeats in a set). More joints than `emosim.limits.Limits.max_joints`
    raise `LimitError`.
    """
    path = toks.path
    max_joints = current_limits().max_joints
    joints: list[BvhJoint] = []
    names: set[str] = set()
    stack: list[_OpenJoint] = []

    def add(name: str, parent: int, line: int, joint: BvhJoint) -> int:
        if len(joints) >= max_joints:
            check_limit("max_joints", len(joints) + 1, f"{path}:{line}: BVH joints")
        names.add(name)
        joints.append(joint)
        return len(joints) - 1

    def open_joint(name: str, parent: int, line: int) -> None:
        toks.expect("{", f"'{{' after joint {name!r}")
        if name in names:
            raise ParseError(path, line, f"joint name {name!r} appears twice")
        index = add(name, parent, line, BvhJoint(name, parent, (0.0, 0.0, 0.0)))
        stack.append(_OpenJoint(name, index, parent, line))

    open_joint(root, -1, root_line)
    while stack:
        cur = stack[-1]
        name = cur.name
        tok, line = toks.peek()
        if tok is None or tok == "MOTION":
            raise ParseError(path, line, f"missing '}}' closing joint {name!r} opened at line {cur.open_line}")
        toks.pos += 1
        if tok == "}":
            if cur.offset is None:
                raise ParseError(path, cur.open_line, f"joint {name!r} has no OFFSET")
            joints[cur.index] = BvhJoint(name, cur.parent, cur.offset, cur.channels or ())
            stack.pop()
        elif tok == "OFFSET":
            if cur.offset is not None:
                raise ParseError(path, line, f"joint {name!r} has a second OFFSET")
            vals = toks.rest_of_line(line)
            if len(vals) != 3:
                raise ParseError(path, line, f"OFFSET of joint {name!r} has {len(vals)} values; expected 3")
            cur.offset = tuple(_number(v, line, path, f"OFFSET of joint {name!r}") for v in vals)  # type: ignore[assignment]
        elif tok == "CHANNELS":
            if cur.channels is not None:
                raise ParseError(path, line, f"joint {name!r} has a second CHANNELS line")
            vals = toks.rest_of_line(line)
            if not vals or not vals[0].isdigit():
                raise ParseError(path, line, f"CHANNELS of joint {name!r}: expected a channel count, got {vals[:1] or 'nothing'}")
            count, chans = int(vals[0]), tuple(vals[1:])
            if count != len(chans):
                raise ParseError(path, line, f"CHANNELS of joint {name!r} declares {count} channels but lists {len(chans)}")
            for ch in chans:
                if ch not in CHANNEL_NAMES:
                    raise ParseError(path, line, f"unknown channel {ch[:40]!r} of joint {name!r}; expected one of {', '.join(CHANNEL_NAMES)}")
            if len(set(chans)) != len(chans):
                raise ParseError(path, line, f"CHANNELS of joint {name!r} repeats a channel: {' '.join(chans)}")
            cur.channels = chans
        elif tok == "JOINT":
            child = " ".join(toks.rest_of_line(line))
            if not child:
                raise ParseError(path, line, f"JOINT without a name inside joint {name!r}")
            open_joint(child, cur.index, line)
        elif tok == "End":
            site, _ = toks.next("'Site' after 'End'")
            if site != "Site":
                raise ParseError(path, line, f"expected 'End Site', got 'End {site[:40]}'")
            toks.rest_of_line(line)  # some exporters name End Sites; ignore the name
            toks.expect("{", "'{' after End Site")
            tok2, line2 = toks.next("OFFSET in End Site")
            end_offset = (0.0, 0.0, 0.0)
            if tok2 == "OFFSET":
                vals = toks.rest_of_line(line2)
                if len(vals) != 3:
                    raise ParseError(path, line2, f"OFFSET of End Site of {name!r} has {len(vals)} values; expected 3")
                end_offset = tuple(_number(v, line2, path, f"OFFSET of End Site of {name!r}") for v in vals)  # type: ignore[assignment]
                tok2, line2 = toks.next("'}' closing End Site")
            if tok2 != "}":
                raise ParseError(path, line2, f"missing '}}' closing End Site of {name!r} (got {tok2[:40]!r})")
            cur.n_end += 1
            end_name = f"{name}_End" if cur.n_end == 1 else f"{name}_End{cur.n_end}"
            if end_name in names:
                raise ParseError(path, line, f"End Site name {end_name!r} clashes with a joint of that name")
            add(end_name, cur.index, line, BvhJoint(end_name, cur.index, end_offset, (), True))
        else:
            raise ParseError(path, line, f"unknown keyword {tok[:40]!r} in joint {name!r}; expected one of OFFSET, CHANNELS, JOINT, End Site, }}")
    return joints


def parse_bvh(text: str, path: str | os.PathLike = "<string>") -> Bvh:
    """Parse BVH text; `path` only names the source in errors.

    Raises:
        ParseError: with the 1-based line of the first problem.
    """
    path = str(path)
    lines = text.lstrip("\ufeff").splitlines()
    first = next((i for i, l in enumerate(lines) if l.strip()), None)
    if first is None:
        raise ParseError(path, 1, "empty file; expected 'HIERARCHY'")
    toks = _Tokens(lines, path)
    tok, line = toks.next("'HIERARCHY'")
    if tok != "HIERARCHY":
        raise ParseError(path, line, f"expected 'HIERARCHY', got {tok[:40]!r}")
    tok, line = toks.next("'ROOT'")
    if tok != "ROOT":
        raise ParseError(path, line, f"expected 'ROOT', got {tok[:40]!r}")
    root = " ".join(toks.rest_of_line(line))
    if not root:
        raise ParseError(path, line, "ROOT without a name")
    joints = _parse_hierarchy(toks, root, line)
    tok, line = toks.peek()
    if tok == "ROOT":
        raise ParseError(path, line, "a second ROOT; only single-skeleton files are supported")
    if tok != "MOTION":
        raise ParseError(path, line, f"expected 'MOTION' after the hierarchy, got {tok[:40]!r}" if tok else "missing 'MOTION' section")

    # MOTION header: "Frames: N" and "Frame Time: dt", each on its own line.
    i = toks.motion_line + 1
    n_frames, i = _header_value(lines, i, "Frames:", path)
    if not re.fullmatch(r"\d+", n_frames):
        raise ParseError(path, i, f"Frames: expected a non-negative integer, got {n_frames[:40]!r}")
    frame_time, i = _header_value(lines, i, "Frame Time:", path)
    if not _NUM.match(frame_time) or not 0 < float(frame_time) < np.inf:
        raise ParseError(path, i, f"Frame Time: expected a positive number of seconds, got {frame_time[:40]!r}")
    if not 1.0 / current_limits().max_fps <= float(frame_time) <= 1.0 / current_limits().min_fps:
        fps_asked = 1.0 / float(frame_time) if float(frame_time) > 1e-300 else np.inf  # 1 / 4e-324 overflows
        check_fps(fps_asked, f"{path}:{i}: Frame Time {frame_time[:40]} s, frames/s")
    check_limit("max_frames", int(n_frames) if len(n_frames) < 19 else 10**18, f"{path}: Frames")
    n_channels = sum(len(j.channels) for j in joints)
    motion = _parse_frames(lines, i, int(n_frames), n_channels, path)
    return Bvh(tuple(joints), float(frame_time), motion, path)


def _header_value(lines: list[str], i: int, key: str, path: str) -> tuple[str, int]:
    """Value after `key` on the next non-blank line from index i; returns (value, 1-based line)."""
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise ParseError(path, len(lines), f"unexpected end of file; expected '{key} ...'")
    line = lines[i].strip()
    if not line.startswith(key):
        raise ParseError(path, i + 1, f"expected '{key} ...', got {line[:40]!r}")
    return line[len(key):].strip(), i + 1


def _parse_frames(lines: list[str], start: int, n_frames: int, n_channels: int, path: str) -> np.ndarray:
    """Frame lines from index `start` to (T, C); one numpy call for the numbers."""
    body = lines[start:]
    # Trailing blank lines are common; blank lines in between are not frames either.
    rows = [(k, l) for k, l in enumerate(body) if l.strip()]
    counts = np.fromiter((len(l.split()) for _, l in rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != n_channels)
    if bad.size:
        k = bad[0]
        raise ParseError(path, start + rows[k][0] + 1,
                         f"frame {k + 1} has {counts[k]} values; expected {n_channels} (one per channel)")
    if len(rows) != n_frames:
        line = start + (rows[-1][0] + 1 if rows else 0)
        raise ParseError(path, max(line, 1), f"Frames: {n_frames} declared but {len(rows)} frame lines found")
    if not rows:
        return np.zeros((0, n_channels))
    try:
        values = np.array(" ".join(l for _, l in rows).split(), dtype=np.float64)
    except ValueError:
        for k, (offset, l) in enumerate(rows):
            for tok in l.split():
                if not _NUM.match(tok):
                    raise ParseError(path, start + offset + 1, f"frame {k + 1}: {tok[:40]!r} is not a number") from None
        raise
    values = values.reshape(len(rows), n_channels)
    finite = np.isfinite(values)
    if not finite.all():
        k, c = np.argwhere(~finite)[0]
        raise ParseError(path, start + rows[k][0] + 1,
                         f"frame {k + 1}, channel {c + 1}: non-finite value {float(values[k, c])!r}; NaN/inf are refused")
    return values


def read_bvh(path: str | os.PathLike) -> Bvh:
    """Read and parse a BVH file (see `parse_bvh`)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such BVH file")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        text = path.read_text(encoding="latin-1")
    return parse_bvh(text, path)


# ------------------------------------------------------------------ writing
def format_bvh(bvh: Bvh, digits: int = 9) -> str:
    """BVH text of a `Bvh`; numbers with `digits` significant digits."""
    children: dict[int, list[int]] = {i: [] for i in range(len(bvh.joints))}
    for i, p in enumerate(bvh.parents):
        if p >= 0:
            children[p].append(i)
    num = lambda v: f"{float(v):.{digits}g}"  # noqa: E731
    out = ["HIERARCHY"]

    order: list[int] = []  # file (depth-first) order, which fixes the column order
    roots = [i for i, p in enumerate(bvh.parents) if p < 0]
    if len(roots) != 1:
        raise DataError(f"{bvh.source or 'bvh'}: {len(roots)} roots; expected exactly one")
    # Depth-first with an explicit stack (no recursion limit on deep hierarchies):
    # ("open", i, depth) writes a joint's head and schedules its children, then its "close".
    stack: list[tuple[str, int, int]] = [("open", roots[0], 0)]
    while stack:
        action, i, depth = stack.pop()
        j, pad = bvh.joints[i], "  " * depth
        if action == "close":
            out.append(f"{pad}}}")
            continue
        order.append(i)
        if j.end_site:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {' '.join(num(v) for v in j.offset)}", f"{pad}}}"])
            continue
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}  OFFSET {' '.join(num(v) for v in j.offset)}")
        if j.channels:
            out.append(f"{pad}  CHANNELS {len(j.channels)} {' '.join(j.channels)}")
        stack.append(("close", i, depth))
        stack.extend(("open", c, depth + 1) for c in reversed(children[i]))
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time_s:.{digits}g}"]
    buf = io.StringIO()
    buf.write("\n".join(out) + "\n")
    if bvh.n_frames and bvh.n_channels:
        slices = bvh.channel_slices()
        motion = np.concatenate([bvh.motion[:, slices[i]] for i in order], axis=1)
        np.savetxt(buf, motion, fmt=f"%.{digits}g", delimiter=" ")
    return buf.getvalue()


def write_bvh(path: str | os.PathLike, bvh: Bvh, digits: int = 9) -> Path:
    """Write a `Bvh` to `path` atomically; returns the path."""
    path = Path(path)
    atomic_write_text(path, format_bvh(bvh, digits))
    return path


# -------------------------------------------------------- units and axes
def detect_unit(head_height: float, source: str = "bvh") -> str:
    """Length unit from the head joint's height above the lowest foot point, file units.

    An adult's head joint (base of the skull) is ~1.3-1.6 m above the floor:
    ~23-29 CMU units, ~52-64 in, ~130-160 cm. The bands are wide (children,
    crouching) and do not overlap: < 4 -> m, < 42 -> cmu, < 100 -> inch,
    < 400 -> cm, < 4000 -> mm. A child in cm whose head is under 100 cm reads
    as inches; pass unit= then.
    """
    if not np.isfinite(head_height) or head_height <= 0:
        raise DataError(f"{source}: cannot detect the unit from head height {head_height!r}; "
                        f"pass unit= one of {', '.join(UNIT_TO_M)}")
    for unit, upper in (("m", 4.0), ("cmu", 42.0), ("inch", 100.0), ("cm", 400.0), ("mm", 4000.0)):
        if head_height < upper:
            return unit
    raise DataError(f"{source}: head height {head_height:.4g} in file units fits none of {', '.join(UNIT_TO_M)}; pass unit=")


def detect_up(head: np.ndarray, feet: np.ndarray, source: str = "bvh") -> str:
    """Up axis ("y" or "z") from head and foot positions (T, 3) / (T, K, 3), file axes.

    The up axis is the one along which the head sits above the feet on
    average; it must be +Y or +Z (BVH's two conventions).
    """
    up_vec = (np.asarray(head) - np.asarray(feet).reshape(len(head), -1, 3).mean(axis=1)).mean(axis=0)
    axis = int(np.argmax(np.abs(up_vec)))
    if axis == 0 or up_vec[axis] <= 0:
        raise DataError(f"{source}: head-above-feet direction {np.round(up_vec, 3).tolist()} is not +Y or +Z; "
                        f"pass up= one of {', '.join(UP_AXES)}")
    return "xyz"[axis]


def to_world_m(positions: np.ndarray, unit: str, up: str) -> np.ndarray:
    """File-unit, file-axis positions (..., 3) to metres, Z up, right-handed."""
    if unit not in UNIT_TO_M:
        raise DataError(f"unknown unit {unit!r}; expected one of {', '.join(UNIT_TO_M)}")
    if up not in _TO_Z_UP:
        raise DataError(f"unknown up axis {up!r}; expected one of {', '.join(UP_AXES)}")
    return (np.asarray(positions) @ _TO_Z_UP[up].T) * UNIT_TO_M[unit]


# ------------------------------------------------------ positions -> BVH
def positions_to_bvh(
    positions: np.ndarray,
    names: tuple[str, ...],
    parents: tuple[int, ...],
    frame_time_s: float,
    rotation_order: str = "ZXY",
    source: str = "",
    stretch: bool = False,
) -> Bvh:
    """A BVH whose forward kinematics reproduces joint positions.

    Offsets come from frame 0's bone directions scaled to the mean bone
    length, so the rest pose is the first pose. Each frame's world rotation
    of a joint with one child aligns that bone; a joint with several children
    takes its frame from its first child (exactly aligned) and the spread of
    the others (e.g. the hips), and its other children carry position channels
    so their positions come out exact even when the skeleton is not rigid.
    A joint without children is written as a JOINT without channels holding
    an End Site of zero offset, so every input name survives the round trip.

    With constant bone lengths the result is exact (to float precision);
    otherwise a one-child bone is off by its length's deviation from the mean,
    unless `stretch` gives every joint position channels (exact for any input,
    e.g. generated motion whose bones breathe, but less usual for BVH tools).

    Args:
        positions: (T, J, 3) joint positions in the units and axes to write.
        names: J joint names.
        parents: J parent indices (-1 for the single root), parents first.
        frame_time_s: seconds per frame.
        rotation_order: order of the three rotation channels, e.g. "ZXY".
        source: label kept in `Bvh.source`.
        stretch: position channels on every joint (see above).
    """
    pos = np.asarray(positions, dtype=np.float64)
    T, J, _ = pos.shape
    if len(names) != J or len(parents) != J:
        raise DataError(f"positions_to_bvh: {J} joints but {len(names)} names and {len(parents)} parents")
    if any(p >= i for i, p in enumerate(parents)) or sum(p < 0 for p in parents) != 1:
        raise DataError("positions_to_bvh: parents must list each parent before its children, with one root")
    order = rotation_order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise DataError(f"rotation order {rotation_order!r}: expected a permutation of XYZ, e.g. ZXY")
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    rot_ch = tuple(f"{a}rotation" for a in order)
    pos_ch = ("Xposition", "Yposition", "Zposition")

    # Rest offsets: frame-0 directions, mean lengths (constant-length bones round-trip exactly).
    offsets = np.zeros((J, 3))
    for c in range(J):
        p = parents[c]
        if p < 0:
            continue
        d = pos[:, c] - pos[:, p]
        length = np.linalg.norm(d, axis=-1).mean()
        d0 = d[0]
        n0 = np.linalg.norm(d0)
        offsets[c] = d0 / n0 * length if n0 > 1e-12 else d0

    world_rot = np.broadcast_to(np.eye(3), (T, J, 3, 3)).copy()
    has_pos = np.zeros(J, dtype=bool)
    has_pos[[j for j in range(J) if parents[j] < 0 or stretch]] = True
    for j in range(J):
        kids = [c for c in children[j] if np.linalg.norm(offsets[c]) > 1e-12]
        parent_rot = world_rot[:, parents[j]] if parents[j] >= 0 else np.broadcast_to(np.eye(3), (T, 3, 3))
        if not kids:
            world_rot[:, j] = parent_rot
            continue
        first = kids[0]
        cur = pos[:, first] - pos[:, j]
        cur /= np.maximum(np.linalg.norm(cur, axis=-1, keepdims=True), 1e-12)
        rest = np.broadcast_to(offsets[first] / np.linalg.norm(offsets[first]), (T, 3))
        frames = None
        if len(kids) > 1:
            # Twist from the spread of the other children (e.g. left hip - right hip).
            spread_rest = offsets[kids[-1]] - offsets[kids[1]] if len(kids) > 2 else offsets[kids[1]]
            spread_cur = (pos[:, kids[-1]] - pos[:, kids[1]]) if len(kids) > 2 else pos[:, kids[1]] - pos[:, j]
            f_rest = orthonormal_frames(rest, np.broadcast_to(spread_rest, (T, 3)))
            f_cur = orthonormal_frames(cur, spread_cur)
            if f_rest is not None and f_cur is not None:
                frames = f_cur @ np.swapaxes(f_rest, -1, -2)
            for c in children[j]:
                if c != first:
                    has_pos[c] = True
        if frames is None:
            # One child: inherit the parent's twist, then swing the bone onto its direction.
            swung = np.einsum("tab,tb->ta", parent_rot, rest)
            frames = rotation_between(swung, cur) @ parent_rot
        world_rot[:, j] = frames

    joints: list[BvhJoint] = []
    columns: list[np.ndarray] = []
    index_of: dict[int, int] = {}
    for j in range(J):
        p = parents[j]
        parent_rot = world_rot[:, p] if p >= 0 else np.broadcast_to(np.eye(3), (T, 3, 3))
        local = np.swapaxes(parent_rot, -1, -2) @ world_rot[:, j]
        chans: tuple[str, ...] = ()
        if children[j]:
            chans = rot_ch
        if has_pos[j]:
            chans = pos_ch + chans
            rel = pos[:, j] - (pos[:, p] if p >= 0 else 0.0)
            columns.append(np.einsum("tba,tb->ta", parent_rot, rel) if p >= 0 else pos[:, j])
        if children[j]:
            columns.append(matrix_to_euler(local, order))
        index_of[j] = len(joints)
        joints.append(BvhJoint(names[j], index_of.get(p, -1), tuple(offsets[j].tolist()), chans))
        if not children[j]:
            joints.append(BvhJoint(f"{names[j]}_End", index_of[j], (0.0, 0.0, 0.0), (), True))
    motion = np.concatenate(columns, axis=1) if columns else np.zeros((T, 0))
    return Bvh(tuple(joints), float(frame_time_s), motion, source)


def clip_to_bvh(clip, unit: str = "cm", rotation_order: str = "ZXY", stretch: bool = False) -> Bvh:
    """A Y-up BVH of a 26-joint `Clip` on the emosim skeleton (`emosim.constants`).

    Joint names are `JOINT_NAMES`, the hierarchy `PARENTS`; read it back with
    rig "emosim". Positions are written in `unit`, Y up (BVH's convention).
    See `positions_to_bvh` for how rotations are found and for `stretch`.
    """
    from emosim.constants import JOINT_NAMES, NUM_JOINTS, PARENTS

    if clip.positions.shape[1] != NUM_JOINTS:
        raise DataError(f"clip {clip.source or clip.name}: BVH export needs the 26-joint view, got {clip.positions.shape[1]} joints")
    if unit not in UNIT_TO_M:
        raise DataError(f"unknown unit {unit!r}; expected one of {', '.join(UNIT_TO_M)}")
    file_pos = (clip.positions @ _TO_Z_UP["y"]) / UNIT_TO_M[unit]  # inverse of to_world_m
    return positions_to_bvh(file_pos, JOINT_NAMES, PARENTS, 1.0 / clip.fps, rotation_order, clip.source, stretch)


def write_clip_bvh(path: str | os.PathLike, clip, unit: str = "cm", rotation_order: str = "ZXY",
                   stretch: bool = False) -> Path:
    """Write a 26-joint `Clip` as BVH (see `clip_to_bvh`), atomically; returns the path."""
    return write_bvh(path, clip_to_bvh(clip, unit, rotation_order, stretch))


def stress_hierarchy_bvh(shape: str, n: int) -> str:
    """A one-frame BVH text with `n` joints under the root: side by side ("wide") or in a chain ("deep").

    Stress inputs for the parser (bench/bvh_hierarchy.py and the hostile-input tests): the parse
    must stay linear in `n` and never recurse.
    """
    if shape == "wide":
        body = "".join(f"  JOINT j{i}\n  {{\n    OFFSET 0 1 0\n    CHANNELS 1 Zrotation\n  }}\n" for i in range(n))
        hierarchy = f"ROOT r\n{{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n{body}}}\n"
    elif shape == "deep":
        head = "".join(f"JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Zrotation\n" for i in range(n))
        hierarchy = (f"ROOT r\n{{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n{head}"
                     "End Site\n{\nOFFSET 0 1 0\n}\n" + "}\n" * n + "}\n")
    else:
        raise ValueError(f"shape {shape!r}: expected wide or deep")
    return f"HIERARCHY\n{hierarchy}MOTION\nFrames: 1\nFrame Time: 0.01\n" + " ".join(["0"] * (3 + n)) + "\n"
