"""Distributions over emotions and the context tables that give them (the E of both equations).

Eq. 1, P(S|A,E) ∝ P(S) P(A|S), takes a prior P(S); Eq. 2,
P(A|S) ∝ P(A) P(S|E) + P(A) P(S|·), takes the state S from the
environment E and from other factors. Both need a distribution over
emotions, written on the command line as

    joy:0.4,sadness:0.1        listed emotions get their value; the unlisted
                               ones share what is left of 1 equally
    joy                        a bare name means probability 1

and a context table maps a context label ("praised", "threatened", or an
emotion perceived in someone else) to such a distribution. Tables are data
files (JSON, {"name": ..., "contexts": {label: {emotion: p, ...}}}); the
shipped one is `emosim/model/contexts/default.json`. Any callable from a
label to a {emotion: p} mapping serves wherever a table does.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Callable, Mapping, Sequence, Union

import numpy as np

from emosim.errors import ConfigError, DataError

__all__ = ["ContextTable", "ContextSource", "parse_distribution", "as_distribution", "context_distribution",
           "load_context_table", "default_context_table", "DEFAULT_CONTEXT_TABLE", "format_distribution"]

#: The shipped table of everyday contexts.
DEFAULT_CONTEXT_TABLE = Path(__file__).with_name("contexts") / "default.json"

_TOL = 1e-6


def parse_distribution(text: str, emotions: Sequence[str]) -> np.ndarray:
    """(E,) probabilities, in `emotions` order, from "joy:0.4,sadness:0.1" or "joy".

    Listed emotions get their value; unlisted ones share the rest of 1
    equally. Raises ConfigError for an unknown emotion, a repeated one, a
    value that is not a number in [0, 1], or values summing above 1.
    """
    emotions = list(emotions)
    text = str(text).strip()
    if not text:
        raise ConfigError(f"emotion distribution {text!r}: expected e.g. joy:0.7,sadness:0.3 or joy")
    given: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.strip().partition(":")
        name = name.strip()
        if name not in emotions:
            raise ConfigError(f"unknown emotion {name!r} in {text!r}; expected one of {', '.join(emotions)}")
        if name in given:
            raise ConfigError(f"emotion {name!r} given twice in {text!r}")
        if not sep and len(text.split(",")) == 1:
            given[name] = 1.0
            continue
        try:
            given[name] = float(value)
        except ValueError:
            raise ConfigError(f"{part.strip()!r} in {text!r}: expected emotion:probability, e.g. joy:0.4") from None
    return as_distribution(given, emotions, what=repr(text))


def as_distribution(spec: Mapping[str, float] | Sequence[float] | np.ndarray | str | None, emotions: Sequence[str],
                    what: str = "distribution") -> np.ndarray:
    """(E,) probabilities in `emotions` order from a mapping, an array, a "joy:0.4" string or None (uniform).

    A mapping may leave emotions out (they share the rest of 1 equally); an
    array must have one value per emotion and sum to 1.
    """
    emotions = list(emotions)
    E = len(emotions)
    if spec is None:
        return np.full(E, 1.0 / E)
    if isinstance(spec, str):
        return parse_distribution(spec, emotions)
    if isinstance(spec, Mapping):
        unknown = [k for k in spec if k not in emotions]
        if unknown:
            raise ConfigError(f"{what}: unknown emotion {unknown[0]!r}; expected one of {', '.join(emotions)}")
        vals = {k: float(v) for k, v in spec.items()}
        bad = [k for k, v in vals.items() if not (np.isfinite(v) and 0.0 <= v <= 1.0)]
        if bad:
            raise ConfigError(f"{what}: {bad[0]}={vals[bad[0]]}: expected a probability in [0, 1]")
        total = sum(vals.values())
        if total > 1.0 + _TOL:
            raise ConfigError(f"{what}: probabilities sum to {total:.6g}; expected at most 1 "
                              "(unlisted emotions share the rest)")
        rest = [e for e in emotions if e not in vals]
        p = np.array([vals.get(e, max(0.0, 1.0 - total) / len(rest) if rest else 0.0) for e in emotions])
        if not rest and abs(total - 1.0) > _TOL:
            raise ConfigError(f"{what}: every emotion listed but the probabilities sum to {total:.6g}; expected 1")
        return p / p.sum()
    p = np.asarray(spec, dtype=np.float64)
    if p.shape != (E,):
        raise ConfigError(f"{what}: expected {E} probabilities ({', '.join(emotions)}), got shape {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0) or abs(p.sum() - 1.0) > _TOL:
        raise ConfigError(f"{what}: {np.round(p, 6).tolist()}: expected non-negative probabilities summing to 1")
    return p / p.sum()


def format_distribution(p: np.ndarray, emotions: Sequence[str], top: int | None = None, digits: int = 2) -> str:
    """"joy 0.82, sadness 0.10, ..." from (E,) probabilities, most probable first (`top` of them)."""
    order = np.argsort(-np.asarray(p), kind="stable")[: top or len(emotions)]
    return ", ".join(f"{emotions[i]} {p[i]:.{digits}f}" for i in order)


@dataclasses.dataclass(frozen=True, eq=False)
class ContextTable:
    """A map from context labels to distributions over emotions (P(S|E) of Eq. 2, or a prior of Eq. 1).

    Attributes:
        name: what the table is (shown in reports).
        emotions: the emotions its rows are over, in column order.
        rows: {context label: (E,) probabilities}.
        source: the file it came from ("" if built in code).
    """

    name: str
    emotions: tuple[str, ...]
    rows: Mapping[str, np.ndarray]
    source: str = ""

    def __post_init__(self) -> None:
        if not self.rows:
            raise DataError(f"context table {self.name!r}{self._where()}: no contexts")
        rows = {}
        for label, p in self.rows.items():
            rows[str(label)] = as_distribution(p, self.emotions, what=f"context {label!r} of table {self.name!r}{self._where()}")
            rows[str(label)].setflags(write=False)
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "emotions", tuple(self.emotions))

    def _where(self) -> str:
        return f" ({self.source})" if self.source else ""

    @property
    def contexts(self) -> list[str]:
        """The context labels, in file order."""
        return list(self.rows)

    def __call__(self, context: str) -> dict[str, float]:
        """{emotion: probability} of one context."""
        if context not in self.rows:
            raise ConfigError(f"unknown context {context!r} in table {self.name!r}{self._where()}; "
                              f"expected one of {', '.join(self.rows)}")
        return {e: float(v) for e, v in zip(self.emotions, self.rows[context])}

    def to_dict(self) -> dict:
        """The JSON form `load_context_table` reads."""
        return {"name": self.name, "contexts": {k: self(k) for k in self.rows}}


#: A context table, or any callable from a context label to {emotion: probability}.
ContextSource = Union[ContextTable, Callable[[str], Mapping[str, float]]]


def context_distribution(context: str, source: ContextSource, emotions: Sequence[str]) -> np.ndarray:
    """(E,) probabilities over `emotions` for a context label, from a table or a callable.

    The source's distribution is conditioned on `emotions` (a network that
    knows only some emotions): mass on others is dropped and the rest
    renormalised, as Bayes' rule conditions on S being one of them. Emotions
    the source leaves out share what is left of 1 before that.
    ConfigError when none of its mass falls on `emotions`.
    """
    given = {k: float(v) for k, v in dict(source(context)).items()}
    from emosim.constants import LABELS

    full = list(dict.fromkeys(list(emotions) + [k for k in given if k in LABELS]))
    p = as_distribution(given, full, what=f"context {context!r}")[: len(emotions)]
    if p.sum() <= 0:
        raise ConfigError(f"context {context!r} puts no probability on {', '.join(emotions)}")
    return p / p.sum()


def load_context_table(path: str | os.PathLike) -> ContextTable:
    """Read a context table JSON file (see the module docstring); errors name the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"{path}: no such context table") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a JSON context table ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("contexts"), dict):
        raise DataError(f"{path}: expected {{\"name\": ..., \"contexts\": {{label: {{emotion: p}}}}}}")
    from emosim.constants import EMOTIONS

    rows = data["contexts"]
    bad = [k for k, v in rows.items() if not isinstance(v, dict)]
    if bad:
        raise DataError(f"{path}: context {bad[0]!r} is not a mapping of emotion to probability")
    try:
        return ContextTable(name=str(data.get("name", path.stem)), emotions=EMOTIONS, rows=rows, source=str(path))
    except ConfigError as exc:
        raise DataError(str(exc)) from None


def default_context_table() -> ContextTable:
    """The shipped table (`DEFAULT_CONTEXT_TABLE`)."""
    return load_context_table(DEFAULT_CONTEXT_TABLE)
