"""argparse `type=` helpers that range-check every number the CLI reads.

A bad value is refused while parsing, with one line naming the option's
value and the range: ``--fps: 'nan' is not a number in (0, 1000]``. The
upper ends that are size limits come from `emosim.limits` (raised with its
EMOSIM_MAX_* environment variables).
"""

from __future__ import annotations

import argparse
import math
from typing import Callable

from emosim.limits import current_limits, env_name

__all__ = ["int_in", "float_in", "positive_float", "seed", "limited_float", "fps_arg"]


def _show(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:40] + "...")


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An integer in [lo, hi] (hi None: no upper end)."""
    def parse(text: str) -> int:
        try:
            value = int(text.strip()) if len(text) < 40 else None
        except ValueError:
            value = None
        if value is None or value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"{_show(text)} is not an integer in [{lo}, {'inf' if hi is None else hi}]")
        return value

    parse.__name__ = "integer"
    return parse


def float_in(lo: float, hi: float, lo_open: bool = True, hi_open: bool = False) -> Callable[[str], float]:
    """A finite number in the interval from lo to hi (open or closed at each end)."""
    def parse(text: str) -> float:
        try:
            value = float(text) if len(text) < 64 else math.nan
        except ValueError:
            value = math.nan
        ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"{_show(text)} is not a number in "
                                             f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}")
        return value

    parse.__name__ = "number"
    return parse


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return float_in(0.0, math.inf, hi_open=True)(text)


def limited_float(field: str) -> Callable[[str], float]:
    """A number in (0, limit] for a `emosim.limits.Limits` field (seconds, fps); says how to raise the limit."""
    def parse(text: str) -> float:
        limit = getattr(current_limits(), field)
        value = positive_float(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"{_show(text)} exceeds the limit of {limit:g} (raise it with the "
                                             f"environment variable {env_name(field)}=N)")
        return value

    parse.__name__ = "number"
    return parse


def fps_arg(text: str) -> float:
    """A frame rate in [min_fps, max_fps] of `emosim.limits` (each end moved by its environment variable)."""
    value = limited_float("max_fps")(text)
    low = current_limits().min_fps
    if value < low:
        raise argparse.ArgumentTypeError(f"{_show(text)} is below the minimum of {low:g} frames/s (lower it with the "
                                         f"environment variable {env_name('min_fps')}=N)")
    return value


#: A random seed: numpy and torch take 0 .. 2**32 - 1.
seed = int_in(0, 2**32 - 1)


def preset_from_args(name: str, **options):
    """The named preset with every option the user gave (not None) set on it: --seed, --pb-init, ..."""
    from emosim.model.config import get_preset

    return get_preset(name).with_(**{key: value for key, value in options.items() if value is not None})
