"""Strict JSON for everything emosim prints or writes: never NaN or Infinity (which JSON does not have).

`to_json(obj)` dumps with ``allow_nan=False`` after `json_safe` replaced each
non-finite float by null and recorded why in a "non_finite" object of the
nearest enclosing dict ({"final_loss": "nan"}), so a program reading the
output parses it with any strict parser and still learns that a value could
not be computed. numpy scalars and arrays become plain numbers and lists.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import PurePath
from typing import Any

__all__ = ["json_safe", "to_json", "NON_FINITE_KEY"]

#: The key under which a dict lists its values that were NaN or infinite (key or path -> "nan", "inf", "-inf").
NON_FINITE_KEY = "non_finite"


def _plain(obj: Any) -> Any:
    """numpy values as Python ones; paths as text."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if np is not None:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
    if isinstance(obj, (PurePath, os.PathLike)):
        return str(obj)
    return obj


def _clean(obj: Any, where: str, reasons: dict[str, str]) -> Any:
    obj = _plain(obj)
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        reasons[where] = "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
        return None
    if isinstance(obj, dict):
        inner: dict[str, str] = {}
        out = {str(k): _clean(v, str(k), inner) for k, v in obj.items()}
        if inner:
            out[NON_FINITE_KEY] = inner
        return out
    if isinstance(obj, (list, tuple)):
        return [_clean(v, f"{where}[{i}]", reasons) for i, v in enumerate(obj)]
    return obj  # json.dumps says what it cannot encode


def json_safe(obj: Any) -> Any:
    """`obj` with every NaN/inf float replaced by None, noted under "non_finite" in its dict."""
    return _clean(obj, "", {})


def to_json(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of `obj` (see the module docstring); never contains NaN or Infinity."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)
