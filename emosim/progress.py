"""Progress bars on stderr (tqdm), so stdout stays clean for --json output."""

from __future__ import annotations

import os
import sys
from typing import Iterable, Iterator, TypeVar

__all__ = ["progress", "progress_bar", "stage"]

T = TypeVar("T")


def _disabled() -> bool:
    return bool(os.environ.get("EMOSIM_NO_PROGRESS"))


def progress(iterable: Iterable[T], desc: str, total: int | None = None, unit: str = "it") -> Iterator[T]:
    """Wrap an iterable in a tqdm bar on stderr (EMOSIM_NO_PROGRESS=1 turns it off)."""
    return iter(progress_bar(desc, total=total, unit=unit, iterable=iterable))


def progress_bar(desc: str, total: int | None = None, unit: str = "it", initial: int = 0,
                 iterable: Iterable[T] | None = None):
    """A tqdm bar on stderr to update by hand (`update`, `set_postfix`); EMOSIM_NO_PROGRESS=1 turns it off."""
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, unit=unit, initial=initial, file=sys.stderr,
                mininterval=0.5, disable=_disabled(), dynamic_ncols=True)


def stage(message: str) -> None:
    """Print one progress line for a pipeline stage on stderr."""
    if not _disabled():
        print(f"[emosim] {message}", file=sys.stderr, flush=True)
