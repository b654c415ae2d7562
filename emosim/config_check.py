"""Validation of the config dataclasses: fixed choices from their `Literal` types, numeric ranges.

A field that takes one of a fixed set of values is typed `Literal[...]`; its
allowed values are written there once, and `check_choices` reads them from
the type:

    Mode = Literal["pd", "assist", "balance"]

    @dataclasses.dataclass(frozen=True)
    class Config:
        mode: Mode = "pd"

        def __post_init__(self):
            check_choices(self)   # ConfigError: unknown mode 'x'; expected one of pd, assist, balance

`check_range` gives the one message form for a number outside its range.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import types
import typing
from typing import Any, Literal, Mapping

from emosim.errors import ConfigError

__all__ = ["choices", "literal_choices", "literal_fields", "check_choices", "check_range"]


def literal_choices(annotation: Any) -> tuple[tuple, bool] | None:
    """(the values of a `Literal[...]` type, whether None is also allowed), or None if it is no Literal."""
    if typing.get_origin(annotation) is Literal:
        return typing.get_args(annotation), False
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = typing.get_args(annotation)
        literals = [a for a in args if typing.get_origin(a) is Literal]
        if len(literals) == 1 and all(a is type(None) for a in args if a is not literals[0]):
            return typing.get_args(literals[0]), len(args) > 1
    return None


@functools.cache
def literal_fields(cls: type) -> tuple[tuple[str, tuple, bool], ...]:
    """(field name, its allowed values, whether None is allowed) for every `Literal`-typed field of dataclass `cls`."""
    hints = typing.get_type_hints(cls)
    out = []
    for field in dataclasses.fields(cls):
        found = literal_choices(hints.get(field.name))
        if found is not None:
            out.append((field.name, *found))
    return tuple(out)


def choices(cls: type, name: str) -> tuple:
    """The allowed values of the `Literal`-typed field `name` of dataclass `cls`."""
    for field, values, _ in literal_fields(cls):
        if field == name:
            return values
    raise ConfigError(f"{cls.__name__}.{name} is no Literal-typed field")


def check_choices(config: Any, labels: Mapping[str, str] | None = None) -> None:
    """Raise ConfigError unless every `Literal`-typed field of the dataclass `config` holds one of its values.

    Args:
        config: a dataclass instance.
        labels: field name -> the words the message uses for it (default the field name),
            e.g. {"mode": "tracking mode"}: "unknown tracking mode 'x'; expected one of ...".
    """
    for name, values, optional in literal_fields(type(config)):
        value = getattr(config, name)
        if (value is None and optional) or any(isinstance(value, type(v)) and value == v for v in values):
            continue
        what = (labels or {}).get(name, name)
        listed = ", ".join(str(v) for v in values) + (", or None" if optional else "")
        raise ConfigError(f"unknown {what} {value!r}; expected one of {listed}")


def check_range(name: str, value: Any, *, ge: float | None = None, gt: float | None = None,
                le: float | None = None, lt: float | None = None, integer: bool = False) -> None:
    """Raise ConfigError unless `value` is a finite number (an int if `integer`) within the given bounds.

    The message names the field, the value and the range: "iterations must be >= 0, got -1".
    """
    bounds = [(">=", ge), (">", gt), ("<=", le), ("<", lt)]
    wanted = " and ".join(f"{op} {b:g}" for op, b in bounds if b is not None)
    kind = "an integer" if integer else "a number"
    is_number = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not is_number or (integer and not float(value).is_integer()) or not math.isfinite(value):
        raise ConfigError(f"{name} must be {kind}{' ' + wanted if wanted else ''}, got {value!r}")
    ok = ((ge is None or value >= ge) and (gt is None or value > gt) and (le is None or value <= le)
          and (lt is None or value < lt))
    if not ok:
        raise ConfigError(f"{name} must be {wanted}, got {value!r}")
