"""Xsens MVNX (the XML export of MVN, the paper's capture format) to and from `Clip`.

Layout read here (MVNX 3/4; the default namespace is ``http://www.xsens.com/mvn/mvnx``)::

    <mvnx version="4">
      <subject label="..." frameRate="120" segmentCount="23">
        <segments>
          <segment label="Pelvis" id="1">
            <points><point label="pHipOrigin"><pos_b>0 0 0</pos_b></point> ...</points>
          </segment> ...                        (23 segments, Xsens order)
        </segments>
        <frames segmentCount="23">
          <frame type="identity"> ... </frame>  (calibration frames: skipped)
          <frame time="0" index="0" tc="..." type="normal">
            <orientation>q0 q1 q2 q3 ...</orientation>   (per segment, w x y z)
            <position>x y z ...</position>                (per segment, metres)
            ... (velocity, jointAngle, ...: ignored)
          </frame> ...

Positions are the segment origins in the MVN global frame (metres, Z up, X
forward at calibration, right-handed): the same frame as `Clip`, so they are
copied as they are, not canonicalised. A segment's origin is the joint it starts
at, which is how `emosim.constants.JOINT_NAMES` names them; only the three end
points (HeadTop, RightHandTip, LeftHandTip) need the segment points table:
``end = position[segment] + R(orientation[segment]) @ pos_b[point]`` for the
points pTopOfHead (Head), pRightTopOfHand (RightHand) and pLeftTopOfHand
(LeftHand). When a file lacks such a point, the end point is extrapolated
along the segment, from its parent joint through its origin, by a fixed
length (`FALLBACK_END_LENGTH_M`: 0.20 m for the head, 0.18 m for the hands);
that guess ignores wrist and head flexion.

The parser is expat (the parser under xml.etree), driven by callbacks so a
long capture streams through in constant memory and every error carries the
file and line.
"""

from __future__ import annotations

import os
import xml.parsers.expat
from pathlib import Path

import numpy as np

from emosim.constants import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS
from emosim.data.clip import Clip
from emosim.data.skeleton import check_positions
from emosim.errors import DataError, ParseError, ShapeError
from emosim.geometry import quat_between, quat_rotate
from emosim.io import atomic_write_text

__all__ = [
    "MVNX_SEGMENTS",
    "END_POINTS",
    "FALLBACK_END_LENGTH_M",
    "load_mvnx",
    "write_mvnx",
]

#: The 23 MVN segments as MVNX labels them, in file order ("ForeArm", where
#: `JOINT_NAMES` says "Forearm"; labels are matched case-insensitively).
MVNX_SEGMENTS: tuple[str, ...] = (
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head",
    "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
)
#: End joint -> (segment it belongs to, MVNX point label, parent joint used by the fallback).
END_POINTS: dict[str, tuple[str, str, str]] = {
    "HeadTop": ("Head", "pTopOfHead", "Neck"),
    "RightHandTip": ("RightHand", "pRightTopOfHand", "RightForearm"),
    "LeftHandTip": ("LeftHand", "pLeftTopOfHand", "LeftForearm"),
}
#: Length of the extrapolated end segment when the points table lacks the point.
FALLBACK_END_LENGTH_M: dict[str, float] = {"HeadTop": 0.20, "RightHandTip": 0.18, "LeftHandTip": 0.18}

# Directions of the end points in the segment frame, used only by write_mvnx:
# the MVN segment frames coincide with the world at the T-pose, where the head
# tip is up (+Z) and the right / left hand tips point along -Y / +Y.
_WRITE_END_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "HeadTop": (0.0, 0.0, 1.0), "RightHandTip": (0.0, -1.0, 0.0), "LeftHandTip": (0.0, 1.0, 0.0),
}
# The origin point each segment starts at (written for completeness; not read).
_ORIGIN_POINTS: dict[str, str] = {
    "Pelvis": "pHipOrigin", "L5": "jL5S1", "L3": "jL4L3", "T12": "jL1T12", "T8": "jT9T8",
    "Neck": "jT1C7", "Head": "jC1Head",
    "RightShoulder": "jRightT4Shoulder", "RightUpperArm": "jRightShoulder",
    "RightForeArm": "jRightElbow", "RightHand": "jRightWrist",
    "LeftShoulder": "jLeftT4Shoulder", "LeftUpperArm": "jLeftShoulder",
    "LeftForeArm": "jLeftElbow", "LeftHand": "jLeftWrist",
    "RightUpperLeg": "jRightHip", "RightLowerLeg": "jRightKnee", "RightFoot": "jRightAnkle",
    "RightToe": "jRightBallFoot",
    "LeftUpperLeg": "jLeftHip", "LeftLowerLeg": "jLeftKnee", "LeftFoot": "jLeftAnkle",
    "LeftToe": "jLeftBallFoot",
}
# Lower-case MVNX label -> our joint name (the two differ only in "ForeArm").
_SEGMENT_TO_JOINT: dict[str, str] = {seg.lower(): seg.replace("ForeArm", "Forearm") for seg in MVNX_SEGMENTS}
assert set(_SEGMENT_TO_JOINT.values()) | set(END_POINTS) == set(JOINT_NAMES)
_TEXT_TAGS = frozenset({"pos_b", "pos_s", "orientation", "position"})


class _MvnxReader:
    """Expat callbacks that collect the segment table and the normal frames."""

    def __init__(self, path: Path, parser: xml.parsers.expat.XMLParserType):
        self.path, self.parser = path, parser
        self.stack: list[str] = []
        self.text: list[str] | None = None
        self.frame_rate: float | None = None
        self.subject = ""
        self.segments: list[str] = []        # labels in file order
        self.points: dict[tuple[str, str], np.ndarray] = {}  # (segment lower, point label) -> pos_b
        self.point_label: str | None = None
        self.in_body_table = False  # inside <segments>, not a finger-tracking segment table
        self.segment_count: int | None = None
        self.frame_type: str | None = None
        self.frame_line = 0
        self.frame_time: float | None = None
        self.frame: dict[str, np.ndarray] = {}
        self.positions: list[np.ndarray] = []
        self.orientations: list[np.ndarray] = []
        self.times_ms: list[float | None] = []
        self.n_skipped = 0

    # ------------------------------------------------------------ helpers
    def error(self, message: str, line: int | None = None) -> ParseError:
        return ParseError(self.path, self.parser.CurrentLineNumber if line is None else line, message)

    def numbers(self, tag: str, text: str, count: int | None) -> np.ndarray:
        try:
            values = np.array(text.split(), dtype=np.float64)
        except ValueError:
            bad = next(tok for tok in text.split() if not _is_float(tok))
            raise self.error(f"<{tag}>: non-numeric value {bad!r}") from None
        if count is not None and values.size != count:
            raise self.error(f"<{tag}>: expected {count} values, got {values.size}")
        if not np.all(np.isfinite(values)):
            k = int(np.argmin(np.isfinite(values)))
            raise self.error(f"<{tag}>: non-finite value {values[k]} at position {k}; NaN/inf input is refused")
        return values

    def float_attr(self, tag: str, attrs: dict[str, str], name: str) -> float | None:
        if name not in attrs:
            return None
        try:
            value = float(attrs[name])
        except ValueError:
            raise self.error(f"<{tag} {name}={attrs[name]!r}>: expected a number") from None
        if not np.isfinite(value):
            raise self.error(f"<{tag} {name}={attrs[name]!r}>: expected a finite number")
        return value

    # ---------------------------------------------------------- callbacks
    def start(self, name: str, attrs: dict[str, str]) -> None:
        tag = name.rsplit(":", 1)[-1]
        if not self.stack and tag != "mvnx":
            raise self.error(f"root element <{tag}>; expected <mvnx> (not an MVNX file)")
        parent = self.stack[-1] if self.stack else None
        self.stack.append(tag)
        if tag == "subject":
            self.frame_rate = self.float_attr(tag, attrs, "frameRate")
            if self.frame_rate is not None and self.frame_rate <= 0:
                raise self.error(f"<subject frameRate={attrs['frameRate']!r}>: expected a positive number")
            self.subject = attrs.get("label", "")
        elif tag == "segments":
            self.in_body_table = True
        elif tag == "segment" and parent == "segments":
            label = attrs.get("label")
            if not label:
                raise self.error("<segment> without a label attribute")
            self.segments.append(label)
        elif tag == "point" and parent == "points" and self.in_body_table:
            self.point_label = attrs.get("label", "")
        elif tag == "frames":
            count = self.float_attr(tag, attrs, "segmentCount")
            self.segment_count = None if count is None else int(count)
            self.check_segments()
        elif tag == "frame" and parent == "frames":
            self.frame_type = attrs.get("type", "normal")
            self.frame_line = self.parser.CurrentLineNumber
            self.frame_time = self.float_attr(tag, attrs, "time")
            self.frame = {}
        if tag in _TEXT_TAGS and ((parent == "point" and self.in_body_table) or parent == "frame"):
            self.text = []

    def data(self, chunk: str) -> None:
        if self.text is not None:
            self.text.append(chunk)

    def end(self, name: str) -> None:
        tag = self.stack.pop()
        parent = self.stack[-1] if self.stack else None
        if tag == "segments":
            self.in_body_table = False
        if self.text is not None and tag in _TEXT_TAGS:
            text, self.text = "".join(self.text), None
            if parent == "point" and tag in ("pos_b", "pos_s") and self.segments:
                self.points[(self.segments[-1].lower(), self.point_label or "")] = self.numbers(tag, text, 3)
            elif parent == "frame" and self.frame_type == "normal":
                n = len(self.segments)
                self.frame[tag] = self.numbers(tag, text, (4 if tag == "orientation" else 3) * n)
        elif tag == "frame" and parent == "frames":
            if self.frame_type != "normal":
                self.n_skipped += 1
                return
            missing = [t for t in ("position", "orientation") if t not in self.frame]
            if missing:
                raise self.error(f"normal <frame> has no <{'> or <'.join(missing)}>", line=self.frame_line)
            self.positions.append(self.frame["position"])
            self.orientations.append(self.frame["orientation"])
            self.times_ms.append(self.frame_time)

    def check_segments(self) -> None:
        have = {s.lower() for s in self.segments}
        if len(have) != len(self.segments):
            repeated = sorted({s for s in self.segments if [t.lower() for t in self.segments].count(s.lower()) > 1})
            raise DataError(f"{self.path}: segment label(s) {', '.join(repeated)} appear more than once in <segments>")
        missing = [s for s in MVNX_SEGMENTS if s.lower() not in have]
        if missing:
            raise DataError(
                f"{self.path}: missing MVN segment(s) {', '.join(missing)}; "
                f"expected all of {', '.join(MVNX_SEGMENTS)}; got {', '.join(self.segments) or 'none'}"
            )
        if self.segment_count is not None and self.segment_count != len(self.segments):
            raise self.error(f"<frames segmentCount={self.segment_count}>: the segments table lists {len(self.segments)}")


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def load_mvnx(path: str | os.PathLike, emotion: str | None = None, behaviour: str | None = None) -> Clip:
    """Read an Xsens MVNX file into a 26-joint clip.

    Args:
        path: the .mvnx file.
        emotion: label for the clip (one of `emosim.constants.LABELS`), or None.
        behaviour: "stand", "walk" or None.
    Returns:
        Clip with positions (T, 26, 3) in metres, MVN world frame (Z up), one
        frame per ``type="normal"`` frame (calibration frames are skipped), fps
        from the subject's frameRate (or the frame times), subject from its label.
    Raises:
        ParseError: malformed XML, non-numeric / NaN values or a wrong value
            count (expected vs got), with the file and line.
        DataError: missing segments (listed), no normal frames, no frame rate.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such MVNX file")
    parser = xml.parsers.expat.ParserCreate()
    reader = _MvnxReader(path, parser)
    parser.StartElementHandler = reader.start
    parser.EndElementHandler = reader.end
    parser.CharacterDataHandler = reader.data
    parser.buffer_text = True
    try:
        with open(path, "rb") as fh:
            parser.ParseFile(fh)
    except xml.parsers.expat.ExpatError as exc:
        raise ParseError(path, exc.lineno, f"malformed XML: {xml.parsers.expat.errors.messages[exc.code]} (column {exc.offset + 1})") from None
    except DataError:
        raise
    except (LookupError, ValueError) as exc:  # expat: unknown or unsupported encoding declaration
        raise ParseError(path, parser.CurrentLineNumber, f"cannot decode the XML: {exc}") from None
    if not reader.segments:
        raise DataError(f"{path}: no <segments> table; expected an MVNX file with the 23 MVN segments")
    reader.check_segments()
    if not reader.positions:
        raise DataError(f"{path}: no normal frames ({reader.n_skipped} calibration frames skipped)")
    fps = reader.frame_rate
    if fps is None:
        times = np.array([t for t in reader.times_ms if t is not None])
        steps = np.diff(times)
        if len(times) < 2 or not np.all(steps > 0):
            raise DataError(f"{path}: no <subject frameRate> and no increasing frame times; cannot tell the frame rate")
        fps = 1000.0 / float(np.median(steps))

    n_seg = len(reader.segments)
    seg_pos = np.stack(reader.positions).reshape(-1, n_seg, 3)
    seg_quat = np.stack(reader.orientations).reshape(-1, n_seg, 4)
    column = {label.lower(): k for k, label in enumerate(reader.segments)}
    out = np.empty((seg_pos.shape[0], NUM_JOINTS, 3))
    for seg_lower, joint in _SEGMENT_TO_JOINT.items():
        out[:, JOINT_INDEX[joint]] = seg_pos[:, column[seg_lower]]
    for joint, (segment, point, parent) in END_POINTS.items():
        col = column[segment.lower()]
        origin = seg_pos[:, col]
        offset = reader.points.get((segment.lower(), point))
        if offset is not None:
            quat = seg_quat[:, col]
            norm = np.linalg.norm(quat, axis=-1, keepdims=True)
            if np.any(norm < 1e-9):
                t = int(np.argmin(norm[:, 0]))
                raise DataError(f"{path}: zero orientation quaternion of segment {segment} in normal frame {t}")
            out[:, JOINT_INDEX[joint]] = origin + quat_rotate(quat / norm, offset)
        else:
            along = origin - out[:, JOINT_INDEX[parent]]
            length = np.linalg.norm(along, axis=-1, keepdims=True)
            along = np.where(length > 1e-9, along / np.maximum(length, 1e-9), (0.0, 0.0, 1.0))
            out[:, JOINT_INDEX[joint]] = origin + FALLBACK_END_LENGTH_M[joint] * along
    return Clip(out, fps=fps, emotion=emotion, behaviour=behaviour, subject=reader.subject, source=str(path))


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.6f}" for v in np.asarray(values).ravel())


def write_mvnx(path: str | os.PathLike, clip: Clip) -> Path:
    """Write a minimal valid MVNX file of a 26-joint clip, atomically; returns the path.

    Segment positions are the clip's joints. The end points are encoded the
    way MVN does: a fixed point in the segment frame (pos_b, length = the
    median end-bone length of the clip) and a per-frame segment orientation
    (the shortest rotation taking that point's direction onto the clip's
    end bone). Other segments get identity orientations (MVNX requires an
    orientation per segment; `load_mvnx` reads only these three).
    Round trip: `load_mvnx` returns the positions to 1e-6 m where the
    HeadTop / hand-tip bone lengths are constant; otherwise the end points
    are off by the deviation of their bone length from its median.

    Args:
        path: output .mvnx file.
        clip: a full-view clip, positions (T, 26, 3) in metres.
    """
    if clip.view != "full":
        raise ShapeError(f"write_mvnx({path})", f"(T, {NUM_JOINTS}, 3) (MVNX holds the full body)", clip.positions.shape)
    pos = check_positions(clip.positions, what=f"clip written to {path}")
    n_frames = pos.shape[0]
    n_seg = len(MVNX_SEGMENTS)
    seg_index = [JOINT_INDEX[_SEGMENT_TO_JOINT[s.lower()]] for s in MVNX_SEGMENTS]
    quats = np.zeros((n_frames, n_seg, 4))
    quats[..., 0] = 1.0
    end_points: dict[str, tuple[str, np.ndarray]] = {}
    for joint, (segment, point, _parent) in END_POINTS.items():
        bone = pos[:, JOINT_INDEX[joint]] - pos[:, JOINT_INDEX[_SEGMENT_TO_JOINT[segment.lower()]]]
        length = np.linalg.norm(bone, axis=-1)
        ref = np.asarray(_WRITE_END_DIRECTIONS[joint])
        direction = np.where(length[:, None] > 1e-9, bone / np.maximum(length, 1e-9)[:, None], ref)
        quats[:, MVNX_SEGMENTS.index(segment)] = quat_between(ref, direction)
        end_points[segment] = (point, float(np.median(length)) * ref)

    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<mvnx version="4" xmlns="http://www.xsens.com/mvn/mvnx">',
        '  <mvn version="emosim" build="write_mvnx"/>',
        f"  <comment>written by emosim from {_xml_escape(clip.source or clip.name)}</comment>",
        f'  <subject label="{_xml_escape(clip.subject)}" frameRate="{clip.fps!r}" segmentCount="{n_seg}">',
        "    <segments>",
    ]
    for k, segment in enumerate(MVNX_SEGMENTS):
        lines.append(f'      <segment label="{segment}" id="{k + 1}">')
        lines.append("        <points>")
        lines.append(f'          <point label="{_ORIGIN_POINTS[segment]}"><pos_b>0 0 0</pos_b></point>')
        if segment in end_points:
            point, offset = end_points[segment]
            lines.append(f'          <point label="{point}"><pos_b>{_fmt(offset)}</pos_b></point>')
        lines.append("        </points>")
        lines.append("      </segment>")
    lines.append("    </segments>")
    lines.append(f'    <frames segmentCount="{n_seg}">')
    seg_pos = pos[:, seg_index]
    for t in range(n_frames):
        ms = 1000.0 * t / clip.fps
        lines.append(f'      <frame time="{ms:.3f}" index="{t}" type="normal">')
        lines.append(f"        <orientation>{_fmt(quats[t])}</orientation>")
        lines.append(f"        <position>{_fmt(seg_pos[t])}</position>")
        lines.append("      </frame>")
    lines.append("    </frames>")
    lines.append("  </subject>")
    lines.append("</mvnx>")
    path = Path(path)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _xml_escape(text: str) -> str:
    return (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))
