"""Atomic file output: write to a temporary name beside the target, then rename.

A crash or Ctrl-C never leaves half a clip, checkpoint or video behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_json", "atomic_save_npz"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto `path` on success.

    Args:
        path: final file path. Its parent folders are created.
        suffix: suffix of the temporary file (defaults to the target's), for
            writers that pick a format from the file name (ffmpeg, numpy).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix or path.suffix)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write an object as indented JSON, atomically."""
    from emosim.jsonout import to_json

    atomic_write_text(path, to_json(obj) + "\n")  # strict JSON: NaN/inf become null, noted under "non_finite"


def atomic_save_npz(path: str | os.PathLike, **arrays: Any) -> None:
    """Save arrays to a compressed .npz atomically (no pickled objects)."""
    import numpy as np

    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
