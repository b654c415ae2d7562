"""OpenNI / Kinect skeleton CSV (the paper's test-time capture) to and from `Clip`.

There is no single standard CSV for OpenNI skeletons; this module reads and
writes one documented layout:

* one header line, then one row per frame, comma-separated; lines starting
  with ``#`` are comments; blank lines are ignored;
* first column ``timestamp`` (unit detected from the median step: below 1 ->
  seconds, below 1000 -> milliseconds, else microseconds, OpenNI's native unit),
  or ``timestamp_s`` / ``timestamp_ms`` / ``timestamp_us`` to say the unit;
* then ``<JOINT>_x, <JOINT>_y, <JOINT>_z`` and optionally ``<JOINT>_conf`` for
  each of the 15 OpenNI joints (`KINECT_JOINTS`), any order, header names
  case-insensitive. The nine upper-body joints are required; hips, knees and
  feet are optional (read, checked, but not part of the 9-joint view).

Values are millimetres in the OpenNI real-world frame: X to the right as seen
from the sensor, Y up, Z away from the sensor (a left-handed frame), the
person facing the sensor. A sample is missing when its cells are empty, when
it is exactly (0, 0, 0) (what OpenNI reports for an untracked joint) or when
its confidence is below `min_confidence`; missing samples are interpolated in
time from the joint's valid samples (held constant before the first / after
the last). A joint with no valid sample at all is a DataError.

Left and right: by default (``mirrored=False``) a LEFT_* joint is the person's
own (anatomical) left and the frame is the one above. Recordings that label
the joints as seen from the sensor (LEFT_* is the person's right), or whose
X axis points the other way, come out as a mirror image; load them with
``mirrored=True``, which swaps the LEFT_* / RIGHT_* labels (a mirror image
with swapped labels is the true body again). Which one a recorder used is not
written in the file: with the wrong choice, what the person does in front of
them (reaching towards the sensor) ends up behind them (-X) in the clip.
An empty _conf cell counts as confidence 0.

The loaded clip is the 9-joint upper-body view (`UPPER_BODY_JOINTS`: Head,
Neck, T8 = TORSO, RightUpperArm = RIGHT_SHOULDER, RightForearm = RIGHT_ELBOW,
RightHand, LeftUpperArm, LeftForearm, LeftHand) in metres, Z up, right-handed,
canonicalised: facing +X at frame 0 (from the shoulders), torso at the origin
(x, y and z) at frame 0.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np

from emosim.constants import JOINT_INDEX, KINECT_FPS, UPPER_BODY_JOINTS, swap_side
from emosim.data.clip import Clip
from emosim.data.skeleton import check_positions
from emosim.errors import DataError, ParseError
from emosim.io import atomic_write_text

__all__ = [
    "KINECT_JOINTS",
    "KINECT_TO_JOINT",
    "KINECT_UPPER_JOINTS",
    "load_kinect_csv",
    "write_kinect_csv",
    "camera_to_world_m",
    "world_to_camera_mm",
]

#: The 15 OpenNI skeleton joints, in the order write_kinect_csv writes them.
KINECT_JOINTS: tuple[str, ...] = (
    "HEAD", "NECK", "TORSO",
    "LEFT_SHOULDER", "LEFT_ELBOW", "LEFT_HAND",
    "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_HAND",
    "LEFT_HIP", "LEFT_KNEE", "LEFT_FOOT",
    "RIGHT_HIP", "RIGHT_KNEE", "RIGHT_FOOT",
)
#: OpenNI joint -> joint of the 26-joint layout it stands for.
KINECT_TO_JOINT: dict[str, str] = {
    "HEAD": "Head", "NECK": "Neck", "TORSO": "T8",
    "LEFT_SHOULDER": "LeftUpperArm", "LEFT_ELBOW": "LeftForearm", "LEFT_HAND": "LeftHand",
    "RIGHT_SHOULDER": "RightUpperArm", "RIGHT_ELBOW": "RightForearm", "RIGHT_HAND": "RightHand",
    "LEFT_HIP": "LeftUpperLeg", "LEFT_KNEE": "LeftLowerLeg", "LEFT_FOOT": "LeftFoot",
    "RIGHT_HIP": "RightUpperLeg", "RIGHT_KNEE": "RightLowerLeg", "RIGHT_FOOT": "RightFoot",
}
_JOINT_TO_KINECT = {v: k for k, v in KINECT_TO_JOINT.items()}
#: The OpenNI joints of the 9-joint upper-body view, in `UPPER_BODY_JOINTS` order (all required).
KINECT_UPPER_JOINTS: tuple[str, ...] = tuple(_JOINT_TO_KINECT[n] for n in UPPER_BODY_JOINTS)
_AXES = ("x", "y", "z")
_TIME_COLUMNS = {"timestamp": None, "timestamp_s": 1.0, "timestamp_ms": 1e-3, "timestamp_us": 1e-6}
_TORSO = UPPER_BODY_JOINTS.index("T8")
_CAMERA_DEPTH_MM = 2500.0  # where write_kinect_csv puts the torso: a typical Kinect range

# our (x forward, y left, z up) = (-z_cam, x_cam, y_cam): the person faces the
# sensor, so their forward is -Z_cam and their left is the sensor's right (+X_cam).
_CAM_TO_WORLD = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _swap_side(name: str) -> str:
    return swap_side(name, "RIGHT_", "LEFT_")


def camera_to_world_m(points_camera_mm: np.ndarray) -> np.ndarray:
    """OpenNI real-world millimetres (..., 3) -> our frame in metres (x forward, y left, z up)."""
    return np.asarray(points_camera_mm, dtype=np.float64) @ _CAM_TO_WORLD.T * 1e-3


def world_to_camera_mm(points_world_m: np.ndarray) -> np.ndarray:
    """Inverse of `camera_to_world_m`."""
    return np.asarray(points_world_m, dtype=np.float64) @ _CAM_TO_WORLD * 1e3


def _parse_header(path: Path, line: int, cells: list[str]) -> tuple[float | None, dict[str, dict[str, int]]]:
    """Header cells -> (time unit in s or None to detect, {JOINT: {axis or 'conf': column}})."""
    names = [c.strip().lower() for c in cells]
    expected = ("expected 'timestamp' (or timestamp_s / timestamp_ms / timestamp_us) then "
                f"<JOINT>_x, <JOINT>_y, <JOINT>_z and optional <JOINT>_conf for JOINT in {', '.join(KINECT_JOINTS)}")
    if not names or names[0] not in _TIME_COLUMNS:
        raise ParseError(path, line, f"first column {cells[0].strip() if cells else ''!r}; {expected}")
    columns: dict[str, dict[str, int]] = {}
    unknown, duplicate = [], []
    valid = {j.lower(): j for j in KINECT_JOINTS}
    for k, name in enumerate(names[1:], start=1):
        joint, _, field = name.rpartition("_")
        if joint not in valid or field not in (*_AXES, "conf"):
            unknown.append(cells[k].strip())
            continue
        slot = columns.setdefault(valid[joint], {})
        if field in slot:
            duplicate.append(cells[k].strip())
        slot[field] = k
    if unknown:
        raise ParseError(path, line, f"unknown column(s) {', '.join(map(repr, unknown))}; {expected}")
    if duplicate:
        raise ParseError(path, line, f"duplicate column(s) {', '.join(map(repr, duplicate))}")
    partial = [f"{j}_{a}" for j, slot in columns.items() for a in _AXES if a not in slot]
    if partial:
        raise ParseError(path, line, f"missing column(s) {', '.join(partial)}; every joint needs _x, _y and _z")
    absent = [j for j in KINECT_UPPER_JOINTS if j not in columns]
    if absent:
        raise ParseError(path, line, f"missing joint(s) {', '.join(absent)}; the upper body needs {', '.join(KINECT_UPPER_JOINTS)}")
    return _TIME_COLUMNS[names[0]], columns


def _float_cell(path: Path, line: int, header: list[str], k: int, cell: str) -> float:
    """A numeric cell; '' is NaN (missing). Literal NaN/inf is refused."""
    cell = cell.strip()
    if not cell:
        return np.nan
    try:
        value = float(cell)
    except ValueError:
        raise ParseError(path, line, f"column {header[k].strip()!r}: non-numeric value {cell!r}") from None
    if not np.isfinite(value):
        raise ParseError(path, line, f"column {header[k].strip()!r}: non-finite value {cell!r}; NaN/inf input is refused "
                         "(leave the cell empty for a missing sample)")
    return value


def _fill_missing(path: Path, times_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray, joint: str) -> np.ndarray:
    """Linear interpolation in time of one joint's (T, 3) samples from its valid frames."""
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise DataError(f"{path}: joint {joint} is missing in all {len(times_s)} frames "
                        "(empty, (0, 0, 0) or below the confidence threshold); cannot interpolate")
    if n_valid == len(times_s):
        return xyz
    out = np.empty_like(xyz)
    for a in range(3):
        out[:, a] = np.interp(times_s, times_s[valid], xyz[valid, a])
    return out


def load_kinect_csv(
    path: str | os.PathLike,
    emotion: str | None = None,
    behaviour: str | None = None,
    mirrored: bool = False,
    min_confidence: float = 0.5,
) -> Clip:
    """Read an OpenNI skeleton CSV (layout in the module docstring) as a 9-joint clip.

    Args:
        path: the .csv file.
        emotion: label for the clip (one of `emosim.constants.LABELS`), or None.
        behaviour: "stand", "walk" or None.
        mirrored: True if LEFT_* columns hold the person's right side (joints
            labelled as seen from the sensor); swaps LEFT_* and RIGHT_*.
        min_confidence: samples whose _conf is below this are missing.
    Returns:
        Clip of positions (T, 9, 3) in metres (see the module docstring for
        the frame), fps from the timestamps (snapped to 30 Hz within 3 %),
        resampled to a uniform grid when the timestamps jitter or skip frames.
    Raises:
        ParseError: bad header (unknown / missing columns listed against the
            expected ones), a row with the wrong column count (expected vs
            got), non-numeric or NaN cells, timestamps that do not increase.
        DataError: no frames, or a joint missing in every frame.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such Kinect CSV file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ParseError(path, None, f"not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        for cells in reader:
            line = reader.line_num
            if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
                continue
            if header is None:
                header, header_line = cells, line
            else:
                rows.append((line, cells))
    except csv.Error as exc:
        raise ParseError(path, reader.line_num, f"malformed CSV: {exc}") from None
    if header is None:
        raise ParseError(path, 1, "no header line; expected 'timestamp,HEAD_x,HEAD_y,HEAD_z,...'")
    unit_s, columns = _parse_header(path, header_line, header)
    if not rows:
        raise DataError(f"{path}: header only, no frames")

    n_cols, n_frames = len(header), len(rows)
    times = np.empty(n_frames)
    samples = {j: np.full((n_frames, 3), np.nan) for j in columns}
    conf = {j: np.ones(n_frames) for j in columns}
    for i, (line, cells) in enumerate(rows):
        if len(cells) != n_cols:
            raise ParseError(path, line, f"expected {n_cols} columns (as in the header, line {header_line}), got {len(cells)}")
        t = _float_cell(path, line, header, 0, cells[0])
        if np.isnan(t):
            raise ParseError(path, line, "empty timestamp")
        if i and t <= times[i - 1]:
            raise ParseError(path, line, f"timestamp {cells[0].strip()} does not increase (previous {times[i - 1]:g})")
        times[i] = t
        for joint, slot in columns.items():
            for a, axis in enumerate(_AXES):
                samples[joint][i, a] = _float_cell(path, line, header, slot[axis], cells[slot[axis]])
            if "conf" in slot:
                c = _float_cell(path, line, header, slot["conf"], cells[slot["conf"]])
                conf[joint][i] = 0.0 if np.isnan(c) else c

    if unit_s is None:
        step = float(np.median(np.diff(times))) if n_frames > 1 else 1.0 / KINECT_FPS
        unit_s = 1.0 if step < 1.0 else 1e-3 if step < 1000.0 else 1e-6
    times_s = (times - times[0]) * unit_s
    if n_frames > 1:
        steps = np.diff(times_s)
        limit = max(2.0, 30.0 * float(np.median(steps)))  # a tracking loss, not a dropped frame or two
        k = int(np.argmax(steps))
        if steps[k] > limit:
            raise ParseError(path, rows[k + 1][0], f"timestamp jumps by {steps[k]:g} s from the previous row "
                             f"(median step {np.median(steps):g} s); split the recording there")

    names = {j: (_swap_side(j) if mirrored else j) for j in columns}
    upper_mm = np.empty((n_frames, len(UPPER_BODY_JOINTS), 3))
    for joint, xyz in samples.items():
        valid = (np.all(np.isfinite(xyz), axis=1) & np.any(xyz != 0.0, axis=1) & (conf[joint] >= min_confidence))
        filled = _fill_missing(path, times_s, xyz, valid, joint)
        target = KINECT_TO_JOINT[names[joint]]
        if target in UPPER_BODY_JOINTS:
            upper_mm[:, UPPER_BODY_JOINTS.index(target)] = filled

    fps, upper_mm = _uniform(times_s, upper_mm)
    positions = camera_to_world_m(upper_mm)
    return _canonical_upper(Clip(positions, fps=fps, emotion=emotion, behaviour=behaviour, source=str(path)))


def _uniform(times_s: np.ndarray, values: np.ndarray) -> tuple[float, np.ndarray]:
    """fps of the timestamps and the values on a uniform grid (resampled only if they jitter)."""
    if len(times_s) < 2:
        return KINECT_FPS, values
    fps = 1.0 / float(np.median(np.diff(times_s)))
    if abs(fps - KINECT_FPS) < 0.03 * KINECT_FPS:
        fps = KINECT_FPS  # OpenNI's nominal rate: absorb clock drift
    elif abs(fps - round(fps)) < 1e-4 * fps:
        fps = float(round(fps))  # timestamps printed with few digits
    # round, not floor: a jittered last timestamp a little early still closes the last frame
    grid = np.arange(int(np.rint(times_s[-1] * fps)) + 1) / fps
    if len(grid) == len(times_s) and np.max(np.abs(grid - times_s)) <= 0.05 / fps:
        return fps, values
    flat = values.reshape(len(times_s), -1)
    out = np.stack([np.interp(grid, times_s, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return fps, out.reshape(len(grid), *values.shape[1:])


def _canonical_upper(clip: Clip) -> Clip:
    """Clip.canonicalise (facing +X at frame 0, torso xy at 0), then the torso's height to 0 too.

    The height above a Kinect is the camera's, not the floor's, so it carries no information.
    """
    clip = clip.canonicalise()
    return clip.replace(positions=clip.positions - (0.0, 0.0, clip.positions[0, _TORSO, 2]))


def write_kinect_csv(path: str | os.PathLike, clip: Clip, mirrored: bool = False) -> Path:
    """Write a clip as an OpenNI skeleton CSV (module-docstring layout), atomically; returns the path.

    The clip's frame maps to the sensor frame with the person's forward (+X)
    towards the sensor and the torso 2.5 m in front of it at frame 0; timestamps
    in seconds; confidences 1. `load_kinect_csv` gives back the clip's upper
    view, canonicalised, to 1e-6 m.

    Args:
        path: output .csv file.
        clip: a clip of positions (T, 26, 3) (writes all 15 OpenNI joints,
            hips/knees/feet from UpperLeg/LowerLeg/Foot) or (T, 9, 3) (writes
            the nine upper-body joints).
        mirrored: label the joints as seen from the sensor (swapped LEFT_* / RIGHT_*).
    """
    pos = check_positions(clip.positions, what=f"clip written to {path}", joints=None)
    if clip.view == "full":
        joints = KINECT_JOINTS
        picked = pos[:, [JOINT_INDEX[KINECT_TO_JOINT[j]] for j in joints]]
        torso = pos[0, JOINT_INDEX["T8"]]
    else:
        joints = KINECT_UPPER_JOINTS
        picked = pos
        torso = pos[0, _TORSO]
    cam = world_to_camera_mm(picked - torso) + (0.0, 0.0, _CAMERA_DEPTH_MM)
    labels = [(_swap_side(j) if mirrored else j) for j in joints]
    header = ["timestamp_s"] + [f"{j}_{f}" for j in labels for f in (*_AXES, "conf")]
    lines = [",".join(header)]
    for t in range(pos.shape[0]):
        cells = [f"{t / clip.fps:.9f}"]
        for k in range(len(joints)):
            cells += [f"{v:.4f}" for v in cam[t, k]] + ["1"]
        lines.append(",".join(cells))
    path = Path(path)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path

