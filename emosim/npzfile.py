"""Reading emosim's .npz files (clips, references, rollouts): one checked path for all of them.

`read_npz` opens the file without pickles, refuses a zip whose arrays would
decompress past `emosim.limits.Limits.max_npz_bytes` (the zip headers say it
before anything is inflated), checks the format version, the required keys
and each array's dtype and finiteness, and turns every failure (not a zip,
truncated, wrong dtype, NaN) into one `DataError` naming the file. Writing is
`emosim.io.atomic_save_npz`.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Mapping

import numpy as np

from emosim.errors import DataError, LimitError
from emosim.limits import check_limit

__all__ = ["read_npz", "KINDS"]

#: What an array may hold: "float" real numbers (ints and floats, not bool, complex or text), "finite" the
#: same without NaN/inf, "int" integers, "bool" booleans (or 0/1 integers), "str" text.
KINDS: tuple[str, ...] = ("float", "finite", "int", "bool", "str")


def _check(path: Path, what: str, key: str, arr: np.ndarray, kind: str) -> np.ndarray:
    dtype = arr.dtype
    if kind == "str":
        if dtype.kind not in "US" or arr.ndim != 0:
            raise DataError(f"{path}: {what} field {key!r} has dtype {dtype} shape {arr.shape}; expected a text scalar")
        return arr
    if kind == "bool":
        if dtype.kind == "b":
            return arr
        if dtype.kind in "iu" and np.isin(arr, (0, 1)).all():
            return arr.astype(bool)
        raise DataError(f"{path}: {what} field {key!r} has dtype {dtype}; expected booleans")
    if kind == "int":
        if dtype.kind not in "iu":
            raise DataError(f"{path}: {what} field {key!r} has dtype {dtype}; expected integers")
        return arr
    if dtype.kind not in "iuf":
        raise DataError(f"{path}: {what} field {key!r} has dtype {dtype}; expected real numbers "
                        "(not bool, complex, text or objects)")
    if kind == "finite" and dtype.kind == "f":
        bad = ~np.isfinite(arr)
        if bad.any():
            at = np.argwhere(bad)[0].tolist() if arr.ndim else []
            raise DataError(f"{path}: {what} field {key!r} has {int(bad.sum())} non-finite value(s) "
                            f"(first {float(arr[tuple(at)])!r} at index {at}); NaN/inf are refused")
    return arr


def _check_member(path: Path, what: str, zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """An .npy member's header must describe no more bytes than the member holds (numpy allocates what it says)."""
    if not info.filename.endswith(".npy"):
        return
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                       else np.lib.format.read_array_header_2_0)
        shape, _, dtype = read_header(fh, max_header_size=10_000)  # the header only, never the data
    nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if nbytes > info.file_size:
        raise DataError(f"{path}: {what} field {info.filename[:-4][:40]!r} claims shape {shape} ({nbytes:,} bytes) "
                        f"but holds {info.file_size:,} bytes; the file is damaged")


def read_npz(path: str | os.PathLike, what: str, fields: Mapping[str, str], *, required: tuple[str, ...] = (),
             version: int | None = None, version_required: bool = False, hint: str = "") -> dict[str, np.ndarray]:
    """The checked arrays of an emosim .npz.

    Args:
        path: the file (named in every error as given).
        what: "clip", "reference", "rollout": names the kind of file in errors.
        fields: key -> one of `KINDS`; only these keys are read (others are ignored).
        required: keys that must be present.
        version: the newest `format_version` this reader understands, or None for no version check.
        version_required: a file without `format_version` is refused (else it reads as version 1).
        hint: appended to the "missing keys" error (how such a file is made).
    Returns:
        {key: array} for the keys of `fields` present in the file; "format_version" included when checked.
    Raises:
        DataError: naming the file and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {what} file")
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            check_limit("max_npz_bytes", sum(info.file_size for info in infos), f"{path}: decompressed size in bytes")
            for info in infos:
                _check_member(path, what, zf, info)
    except (DataError, LimitError):
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise DataError(f"{path}: cannot read {what}: not a .npz file ({type(exc).__name__}: {str(exc)[:120]})") from None
    try:
        with np.load(path, allow_pickle=False) as z:
            present = set(z.files)
            missing = sorted(k for k in required if k not in present)
            if missing:
                raise DataError(f"{path}: not an emosim {what}, missing {', '.join(missing)}" + (f"; {hint}" if hint else ""))
            out: dict[str, np.ndarray] = {}
            if version is not None:
                if "format_version" not in present and version_required:
                    raise DataError(f"{path}: not an emosim {what}, missing format_version")
                v = z["format_version"] if "format_version" in present else np.int64(1)
                if v.dtype.kind not in "iu" or v.ndim != 0 or not 1 <= int(v) <= version:
                    shown = str(v.tolist())[:40] if v.dtype.kind != "O" else "?"
                    raise DataError(f"{path}: {what} format version {shown}; this emosim reads versions 1 to {version}")
                out["format_version"] = v
            for key, kind in fields.items():
                if key in present:
                    out[key] = _check(path, what, key, z[key], kind)
            return out
    except DataError:
        raise
    except Exception as exc:  # a damaged member, pickled objects, a header numpy cannot read
        raise DataError(f"{path}: cannot read {what} ({type(exc).__name__}: {str(exc)[:120]})") from None
