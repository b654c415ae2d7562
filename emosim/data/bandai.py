"""Bandai Namco Research Motion Dataset 1: labels and loading.

Each take is `dataset-1_{content}_{style}_{id}.bvh` with a sidecar `.json`,
{"content": i, "style": j}: 0-based indexes into ../cfg/content_label.txt and
../cfg/style_label.txt (entries "dataset-1_walk", "dataset-1_happy", ...).
The sidecar wins; the file name is the fallback, and when both exist they
must agree (a mismatch means a renamed or mixed-up file).

Styles become emotions (`STYLE_TO_EMOTION`; "not-confident" is the nearest
style to fear, not fear itself) and contents become behaviours
(`CONTENT_TO_BEHAVIOUR`; run, dash, kicks, dances... have none).

`take` is a stable integer per (content, id): 1000 * content index + id,
with the content index into `CONTENTS` (the dataset's own content_label.txt
order), e.g. walk_..._001 -> 1, walk-back_..._001 -> 3001; unknown contents
use index 999. It does not depend on the style, so the same take number
groups one content/id across emotions.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from emosim.data.loaders import load_bvh, register_labeller
from emosim.errors import DataError

__all__ = [
    "CONTENTS",
    "STYLES",
    "STYLE_TO_EMOTION",
    "CONTENT_TO_BEHAVIOUR",
    "SUBJECT",
    "BandaiLabels",
    "bandai_labels",
    "is_bandai",
    "label_clip",
    "load_bandai",
]

#: Content labels in cfg/content_label.txt order (without the "dataset-1_" prefix).
CONTENTS: tuple[str, ...] = (
    "walk", "run", "dash", "walk-back", "walk-left", "walk-right", "bow", "bye", "guide",
    "byebye", "respond", "call", "punch", "kick", "slash", "dance-long", "dance-short",
)
#: Style labels in cfg/style_label.txt order.
STYLES: tuple[str, ...] = (
    "normal", "happy", "sad", "angry", "proud", "not-confident", "masculinity", "feminine",
    "childish", "old", "tired", "active", "musical", "giant", "chimpira",
)
STYLE_TO_EMOTION: dict[str, str] = {
    "happy": "joy", "sad": "sadness", "angry": "anger", "proud": "pride",
    "not-confident": "fear", "normal": "neutral", "tired": "tired",
}
CONTENT_TO_BEHAVIOUR: dict[str, str] = {
    "walk": "walk", "walk-back": "walk", "walk-left": "walk", "walk-right": "walk",
    "bow": "stand", "bye": "stand", "byebye": "stand", "guide": "stand", "respond": "stand",
}
SUBJECT = "bandai"
_PREFIX = "dataset-1_"


@dataclasses.dataclass(frozen=True)
class BandaiLabels:
    """Labels of one Bandai take.

    Attributes:
        content: the dataset's content label, e.g. "walk-back".
        style: the dataset's style label, e.g. "not-confident".
        take_id: the number at the end of the file name (1 for ..._001).
        emotion: emosim label (`STYLE_TO_EMOTION`) or None.
        behaviour: "walk", "stand" or None (`CONTENT_TO_BEHAVIOUR`).
        take: 1000 * content index + take_id (see the module docstring).
    """

    content: str
    style: str
    take_id: int
    emotion: str | None
    behaviour: str | None
    take: int


def _from_name(path: Path) -> tuple[str, str, int] | None:
    stem = path.stem
    if not stem.startswith(_PREFIX):
        return None
    parts = stem[len(_PREFIX):].split("_")
    if len(parts) != 3 or not parts[2].isdigit():
        return None
    return parts[0], parts[1], int(parts[2])


def _read_labels(path: Path) -> list[str] | None:
    if not path.is_file():
        return None
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line:
            out.append(line[len(_PREFIX):] if line.startswith(_PREFIX) else line)
    return out


def is_bandai(path: str | os.PathLike) -> bool:
    """True if `path` looks like a Bandai take: a dataset-1_* name or a sidecar .json."""
    path = Path(path)
    return _from_name(path) is not None or path.with_suffix(".json").is_file()


def bandai_labels(path: str | os.PathLike) -> BandaiLabels:
    """Labels of a Bandai .bvh from its sidecar .json (with ../cfg) or, failing that, its name.

    Raises:
        DataError: neither source gives labels, an index is out of range, or
            the sidecar and the file name disagree.
    """
    path = Path(path)
    named = _from_name(path)
    content = style = None
    sidecar = path.with_suffix(".json")
    cfg = path.parent.parent / "cfg"
    contents = _read_labels(cfg / "content_label.txt")
    styles = _read_labels(cfg / "style_label.txt")
    if sidecar.is_file() and contents is not None and styles is not None:
        try:
            data = json.loads(sidecar.read_text())
            ci, si = data["content"], data["style"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise DataError(f"{sidecar}: expected {{\"content\": i, \"style\": j}}, could not read it ({exc})") from None
        for what, i, labels in (("content", ci, contents), ("style", si, styles)):
            if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(labels):
                raise DataError(f"{sidecar}: {what} index {i!r}; expected an integer in 0..{len(labels) - 1} "
                                f"(lines of {cfg / (what + '_label.txt')})")
        content, style = contents[ci], styles[si]
        if named is not None and (named[0], named[1]) != (content, style):
            raise DataError(f"{path}: the sidecar says content {content!r}, style {style!r} but the file name says "
                            f"{named[0]!r}, {named[1]!r}; fix or remove one of them")
    elif named is not None:
        content, style = named[0], named[1]
    else:
        raise DataError(f"{path}: no Bandai labels: expected a sidecar {sidecar.name} with ../cfg/*_label.txt, "
                        f"or a name dataset-1_{{content}}_{{style}}_{{id}}.bvh")
    take_id = named[2] if named is not None else 0
    content_index = CONTENTS.index(content) if content in CONTENTS else 999
    return BandaiLabels(
        content=content,
        style=style,
        take_id=take_id,
        emotion=STYLE_TO_EMOTION.get(style),
        behaviour=CONTENT_TO_BEHAVIOUR.get(content),
        take=1000 * content_index + take_id,
    )


def label_clip(clip, path: str | os.PathLike):
    """`clip` with the emotion, behaviour, subject and take of the Bandai file at `path`."""
    labels = bandai_labels(path)
    return clip.replace(emotion=labels.emotion, behaviour=labels.behaviour, subject=SUBJECT, take=labels.take)


def _label_if_bandai(clip, path: Path):
    return label_clip(clip, path) if is_bandai(path) else clip


register_labeller("bandai", _label_if_bandai)


def load_bandai(path: str | os.PathLike, unit: str | None = None, up: str | None = None):
    """A canonicalised, labelled `Clip` of a Bandai .bvh (rig "bandai"); source is the path."""
    bandai_labels(path)  # fail on bad labels before parsing
    return label_clip(load_bvh(path, rig="bandai", unit=unit, up=up, canonicalise=True), path)
