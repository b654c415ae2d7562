"""Size limits on what emosim reads and makes: frames, joints, seconds, fps, decompressed bytes, metres.

A careless or hostile input (a 10 GB motion, `--fps 1e9`, a .npz that
decompresses to gigabytes, a hierarchy of 20,000 joints) fails at once with
one line naming the value, the limit and how to raise it, instead of
allocating until the machine runs out of memory.

One mechanism raises a limit: an environment variable per field,
``EMOSIM_<FIELD>`` in capitals, read when a check runs::

    EMOSIM_MAX_FRAMES=2000000 emosim data convert long.bvh --out long.npz

`Limits()` holds the defaults; `current_limits()` the defaults with the
environment applied. Library code calls `check_limit`.
"""

from __future__ import annotations

import dataclasses
import math
import os

from emosim.errors import ConfigError, LimitError

__all__ = ["Limits", "current_limits", "check_limit", "check_fps", "env_name"]


@dataclasses.dataclass(frozen=True)
class Limits:
    """The limits, with defaults far above any real take and far below what exhausts a workstation.

    Attributes:
        max_frames: frames of one clip, reference, BVH or generated motion (an hour at 120 fps is 432,000).
        max_joints: joints (End Sites included) of one BVH hierarchy (mocap rigs with fingers and a face have
            a few hundred).
        max_seconds: length of one synthesised or generated motion, s.
        max_fps: frame rate of any motion or video, frames/s.
        min_fps: the lowest frame rate (a clip at 1e-300 fps would ask the tracker for 1e300 physics steps).
        max_npz_bytes: total decompressed size of the arrays in one .npz (the zip headers say it before reading).
        max_position_m: largest |coordinate| of a clip's joint positions, m (a lab is metres; 10 km is nonsense).
    """

    max_frames: int = 500_000
    max_joints: int = 1_000
    max_seconds: float = 3_600.0
    max_fps: float = 1_000.0
    min_fps: float = 1.0
    max_npz_bytes: int = 2 * 1024**3
    max_position_m: float = 10_000.0


def env_name(field: str) -> str:
    """The environment variable that sets a limit: EMOSIM_MAX_FRAMES for max_frames."""
    return f"EMOSIM_{field.upper()}"


def current_limits() -> Limits:
    """The defaults with any EMOSIM_MAX_* environment variables applied (read on every call)."""
    changes = {}
    for f in dataclasses.fields(Limits):
        text = os.environ.get(env_name(f.name))
        if text is None or not text.strip():
            continue
        kind = int if f.type in (int, "int") else float
        try:
            value = kind(float(text)) if kind is int else float(text)
        except (ValueError, OverflowError):
            raise ConfigError(f"{env_name(f.name)}={text[:40]!r}: expected a positive number") from None
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{env_name(f.name)}={text[:40]!r}: expected a positive number")
        changes[f.name] = value
    return dataclasses.replace(Limits(), **changes) if changes else Limits()


def check_limit(field: str, value: float, what: str) -> None:
    """Raise `LimitError` if `value` exceeds the current limit `field` (a `Limits` attribute name).

    Args:
        field: e.g. "max_frames".
        value: the amount asked for or found.
        what: names the input in the message, e.g. "walk.bvh: frames".
    """
    limit = getattr(current_limits(), field)
    if not value <= limit:  # NaN fails too
        shown = f"{value:,}" if isinstance(value, int) else f"{value:.6g}"
        limit_shown = f"{limit:,}" if isinstance(limit, int) else f"{limit:g}"
        raise LimitError(what, shown, limit_shown, env_name(field))


def check_fps(fps: float, what: str) -> None:
    """Raise `LimitError` unless min_fps <= fps <= max_fps (`what` names the input, e.g. "clip walk: fps")."""
    limits = current_limits()
    if fps < limits.min_fps:
        raise LimitError(what, f"{fps:.6g}", f"{limits.min_fps:g}", env_name("min_fps"), below=True)
    check_limit("max_fps", fps, what)
