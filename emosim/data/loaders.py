"""One entry point for every motion file: `load_clip(path)` picks the reader by suffix.

- .npz: a clip written by `Clip.save`.
- .bvh: parsed by `emosim.data.bvh`, mapped to the 26 joints by a rig map
  (`emosim.data.rigmap`): the one given, else a shipped map detected from
  the joint names, else one inferred from the skeleton
  (`emosim.data.rigresolve`), converted to metres, Z up, and canonicalised.
  A file read with a shipped rig that has a registered labeller also gets
  the labels its dataset gives it (`register_labeller`; `emosim.data.bandai`
  registers the Bandai takes' emotion / behaviour labels).
- .mvnx: Xsens MVN XML (`emosim.data.mvnx.load_mvnx`).
- .csv: Kinect-style skeleton CSV (`emosim.data.kinect.load_kinect_csv`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np

from emosim.data.bvh import UNIT_TO_M, Bvh, read_bvh, to_world_m
from emosim.data.clip import Clip
from emosim.data.rigmap import RigMap
from emosim.data.rigresolve import RIGS, ResolvedRig, detect_rig, resolve_rig
from emosim.data.rigtree import RigTree, rest_pose
from emosim.errors import DataError

__all__ = ["RIGS", "SUFFIXES", "LABELLERS", "load_clip", "load_bvh", "load_bvh_with_rig", "bvh_to_clip",
           "resolved_bvh_to_clip", "detect_rig", "register_labeller"]

SUFFIXES: tuple[str, ...] = (".npz", ".bvh", ".mvnx", ".csv")

#: Clip labellers by rig name: labeller(clip, path) -> the clip with the labels (emotion,
#: behaviour, subject, take) its dataset gives the file at `path`, or the clip unchanged
#: when the file is not one of that dataset's. Filled by `register_labeller`.
LABELLERS: dict[str, Callable[[Clip, Path], Clip]] = {}


def register_labeller(rig: str, labeller: Callable[[Clip, Path], Clip]) -> None:
    """Label every BVH file read with the shipped rig `rig` by `labeller(clip, path)` (see `LABELLERS`)."""
    if rig not in RIGS:
        raise DataError(f"register_labeller: unknown rig {rig!r}; expected one of {', '.join(RIGS)}")
    LABELLERS[rig] = labeller


def resolved_bvh_to_clip(bvh: Bvh, resolved: ResolvedRig, fk: tuple[np.ndarray, np.ndarray] | None = None) -> Clip:
    """Map a parsed BVH with a resolved rig to a 26-joint `Clip` in metres, Z up (not canonicalised).

    Args:
        bvh: the parsed file.
        resolved: its map, unit and up axis (`emosim.data.rigresolve.resolve_rig`).
        fk: `bvh.forward_kinematics()` when the caller has it.
    """
    pos, rot = fk if fk is not None else bvh.forward_kinematics()
    mapped = resolved.rig.apply(pos, rot, bvh.names, UNIT_TO_M[resolved.unit], bvh.source, rest_pose(bvh)[1])
    fps = bvh.fps
    # Frame Time is usually printed to 6-7 digits (0.0333333): snap to the
    # integer rate it stands for, so 30 fps data compares equal to 30.
    if abs(fps - round(fps)) < 1e-4 * fps:
        fps = float(round(fps))
    return Clip(to_world_m(mapped, resolved.unit, resolved.up), fps=fps, source=bvh.source)


def bvh_to_clip(
    bvh: Bvh,
    rig: str | os.PathLike | RigMap | None = None,
    unit: str | None = None,
    up: str | None = None,
) -> tuple[Clip, str, str]:
    """Map a parsed BVH to a 26-joint `Clip` in metres, Z up (not canonicalised).

    Args:
        bvh: the parsed file.
        rig: rig name, "infer", rig .json path, a `RigMap`, or None: a shipped
            map if one fits the joint names, else one inferred from the skeleton.
        unit: file length unit (`emosim.data.bvh.UNIT_TO_M`), or None: the
            rig's declared unit, else detected from the head height.
        up: "y" or "z", or None: the rig's declared axis, else detected.
    Returns:
        (clip, unit, up): the clip and the unit and up axis used.
    """
    fk = bvh.forward_kinematics()
    resolved = resolve_rig(bvh, rig, unit, up, RigTree.from_bvh(bvh, fk))
    return resolved_bvh_to_clip(bvh, resolved, fk), resolved.unit, resolved.up


def load_bvh_with_rig(
    path: str | os.PathLike,
    rig: str | os.PathLike | RigMap | None = None,
    unit: str | None = None,
    up: str | None = None,
) -> tuple[Clip, ResolvedRig]:
    """Read a BVH file as a canonicalised 26-joint `Clip` and the rig it was read with.

    A file read with a shipped (not inferred) rig that has a labeller in
    `LABELLERS` also gets its labels. See `bvh_to_clip` for the arguments.
    """
    bvh = read_bvh(path)
    fk = bvh.forward_kinematics()
    resolved = resolve_rig(bvh, rig, unit, up, RigTree.from_bvh(bvh, fk))
    clip = resolved_bvh_to_clip(bvh, resolved, fk).canonicalise()
    labeller = LABELLERS.get(resolved.rig.name) if resolved.origin != "inferred" else None
    if labeller is not None:
        clip = labeller(clip, Path(path))
    return clip, resolved


def load_bvh(
    path: str | os.PathLike,
    rig: str | os.PathLike | RigMap | None = None,
    unit: str | None = None,
    up: str | None = None,
    canonicalise: bool = True,
) -> Clip:
    """Read a BVH file as a 26-joint `Clip` (see `bvh_to_clip`), canonicalised by default."""
    clip, _, _ = bvh_to_clip(read_bvh(path), rig, unit, up)
    return clip.canonicalise() if canonicalise else clip


def load_clip(
    path: str | os.PathLike,
    rig: str | os.PathLike | None = None,
    unit: str | None = None,
    up: str | None = None,
) -> Clip:
    """Load any supported motion file as a `Clip`, choosing the reader by suffix.

    Args:
        path: a .npz, .bvh, .mvnx or .csv file.
        rig: BVH only: rig name (one of `RIGS`), "infer" or rig .json; None
            detects a shipped one, else infers one.
        unit: BVH only: length unit, or None to use the rig's / detect it.
        up: BVH only: "y" or "z", or None to use the rig's / detect it.
    Raises:
        DataError: unknown suffix (listing the supported ones), missing file,
            malformed content (`ParseError` with the line for BVH).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise DataError(f"{path}: unsupported file type {suffix or '(none)'!r}; expected one of {', '.join(SUFFIXES)}")
    if suffix != ".bvh" and (rig is not None or unit is not None or up is not None):
        raise DataError(f"{path}: rig/unit/up apply to .bvh files only")
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    if suffix == ".npz":
        return Clip.load(path)
    if suffix == ".mvnx":
        from emosim.data.mvnx import load_mvnx

        return load_mvnx(path)
    if suffix == ".csv":
        from emosim.data.kinect import load_kinect_csv

        return load_kinect_csv(path)
    return load_bvh_with_rig(path, rig, unit, up)[0]
