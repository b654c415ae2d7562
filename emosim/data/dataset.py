"""`Dataset`: an ordered collection of clips with label filters, take splits and saving."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from emosim.constants import BEHAVIOURS, LABELS, VIEWS
from emosim.data.clip import Clip, check_label
from emosim.data.loaders import SUFFIXES, load_clip
from emosim.errors import DataError

__all__ = ["Dataset", "SUPPORTED_SUFFIXES", "SUMMARY_COLUMNS"]

#: File suffixes `Dataset.from_dir` loads: those `emosim.data.loaders.load_clip` reads.
SUPPORTED_SUFFIXES: tuple[str, ...] = SUFFIXES
#: Columns of the rows `Dataset.summary` returns.
SUMMARY_COLUMNS: tuple[str, ...] = ("emotion", "behaviour", "subject", "take", "frames", "fps")


def _as_set(value: Any) -> set | None:
    """A filter value (one value or a collection of them) as a set; None means no filter."""
    if value is None:
        return None
    if isinstance(value, (str, bytes, int)) or not isinstance(value, Iterable):
        return {value}
    return set(value)


def _unique_names(clips: list[Clip]) -> tuple[str, ...]:
    """Clip.name for each clip, with "-2", "-3", ... appended to repeats so files never collide."""
    seen: dict[str, int] = {}
    taken = {c.name for c in clips}
    names = []
    for clip in clips:
        name = clip.name
        if name in seen:
            k = seen[name]
            while f"{name}-{k}" in taken:
                k += 1
            seen[name] = k + 1
            name = f"{name}-{k}"
            taken.add(name)
        else:
            seen[name] = 2
        names.append(name)
    return tuple(names)


def _labels_from_name(stem: str) -> dict[str, Any]:
    """Labels from a `Clip.name`-style stem, subject_emotion_behaviour_take[-k]; {} if it is not one."""
    parts = stem.split("_")
    if len(parts) != 4:
        return {}
    subject, emotion, behaviour, take = parts
    take = take.split("-", 1)[0]  # "-2": a repeat made unique by Dataset.names
    if emotion not in (*LABELS, "unlabelled") or behaviour not in (*BEHAVIOURS, "any") or not take.isdigit():
        return {}
    labels: dict[str, Any] = {"take": int(take)}
    if emotion != "unlabelled":
        labels["emotion"] = emotion
    if behaviour != "any":
        labels["behaviour"] = behaviour
    if subject != "anon":
        labels["subject"] = subject
    return labels


def _load_one(path: Path, rig: Any) -> Clip:
    """One file through emosim.data.loaders.load_clip.

    MVNX and CSV files carry no emotion / behaviour / take, so a file named
    like `Clip.name` (subject_emotion_behaviour_take, as `save` and the
    writers' callers use) gets them from its name.
    """
    suffix = path.suffix.lower()
    clip = load_clip(path, rig=rig) if suffix == ".bvh" else load_clip(path)
    if suffix in (".mvnx", ".csv"):
        labels = _labels_from_name(path.stem)
        if labels:
            clip = clip.replace(**labels)
    return clip


class Dataset:
    """An ordered, immutable collection of clips.

    Clips keep their order; `names` gives each a unique file-name-safe id
    (`Clip.name`, with "-2", "-3", ... appended to repeated ids, so clips
    with the same subject / emotion / behaviour / take are all kept).

    Args:
        clips: the clips, any iterable of `Clip`.
    """

    def __init__(self, clips: Iterable[Clip] = ()):
        clips = list(clips)
        for k, clip in enumerate(clips):
            if not isinstance(clip, Clip):
                raise DataError(f"Dataset item {k}: expected a Clip, got {type(clip).__name__}")
        self._clips: tuple[Clip, ...] = tuple(clips)
        self._names: tuple[str, ...] = _unique_names(clips)

    # ------------------------------------------------------------ creation
    @classmethod
    def from_dir(cls, path: str | os.PathLike, pattern: str = "*", rig: Any = None) -> "Dataset":
        """Load every supported file (.npz, .bvh, .mvnx, .csv) in a folder that matches `pattern`.

        Files load through `emosim.data.loaders.load_clip`, in sorted path order;
        .mvnx / .csv files named subject_emotion_behaviour_take take their labels
        from the name.

        Args:
            path: the folder.
            pattern: glob pattern relative to it ("**/*" to recurse).
            rig: BVH rig (name or mapping) passed on to `load_clip`; None lets it detect.
        Raises:
            DataError: not a folder, or no supported file matches.
        """
        folder = Path(path)
        if not folder.is_dir():
            raise DataError(f"{folder}: not a folder")
        files = sorted(p for p in folder.glob(pattern) if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES)
        if not files:
            raise DataError(f"{folder}: no clip files matching {pattern!r}; supported suffixes are {', '.join(SUPPORTED_SUFFIXES)}")
        return cls(_load_one(p, rig) for p in files)

    @classmethod
    def synthetic(cls, config: Any = None) -> "Dataset":
        """The synthetic data set of `emosim.data.synth.synth_dataset` (default `SynthConfig()`)."""
        from emosim.data.synth import SynthConfig, synth_dataset

        return cls(synth_dataset(SynthConfig() if config is None else config))

    # ------------------------------------------------------------ sequence
    def __len__(self) -> int:
        return len(self._clips)

    def __iter__(self) -> Iterator[Clip]:
        return iter(self._clips)

    def __getitem__(self, key: int | slice | str) -> "Clip | Dataset":
        """A clip by position or by name; a slice gives a Dataset."""
        if isinstance(key, slice):
            return Dataset(self._clips[key])
        if isinstance(key, str):
            try:
                return self._clips[self._names.index(key)]
            except ValueError:
                raise KeyError(f"no clip named {key!r}; names are {', '.join(self._names) or 'none (empty dataset)'}") from None
        return self._clips[key]

    def __repr__(self) -> str:
        return f"Dataset({len(self)} clips, emotions={list(self.emotions)}, behaviours={list(self.behaviours)})"

    @property
    def clips(self) -> tuple[Clip, ...]:
        """The clips, in order."""
        return self._clips

    @property
    def names(self) -> tuple[str, ...]:
        """Unique file-name-safe id of each clip, in order."""
        return self._names

    # ------------------------------------------------------------- labels
    @staticmethod
    def _sorted(values: Iterable) -> tuple:
        return tuple(sorted({v for v in values if v is not None}))

    @property
    def emotions(self) -> tuple[str, ...]:
        """Sorted unique emotion labels (unlabelled clips left out)."""
        return self._sorted(c.emotion for c in self._clips)

    @property
    def behaviours(self) -> tuple[str, ...]:
        """Sorted unique behaviour labels (unlabelled clips left out)."""
        return self._sorted(c.behaviour for c in self._clips)

    @property
    def subjects(self) -> tuple[str, ...]:
        """Sorted unique subject ids."""
        return self._sorted(c.subject for c in self._clips)

    @property
    def takes(self) -> tuple[int, ...]:
        """Sorted unique take numbers."""
        return self._sorted(c.take for c in self._clips)

    # ------------------------------------------------------------ filters
    def select(self, emotion=None, behaviour=None, subject=None, take=None, view=None) -> "Dataset":
        """The clips matching every given filter; each filter is a value or a collection.

        Args:
            emotion: label(s) from `emosim.constants.LABELS`.
            behaviour: "stand" and/or "walk".
            subject: subject id(s).
            take: take number(s).
            view: "full" and/or "upper".
        Raises:
            DataError: an emotion, behaviour or view that is not a valid label
                (a valid one absent from the data just selects nothing).
        """
        emotions, behaviours, views = _as_set(emotion), _as_set(behaviour), _as_set(view)
        for values, valid, what in ((emotions, LABELS, "emotion"), (behaviours, BEHAVIOURS, "behaviour"), (views, VIEWS, "view")):
            for v in sorted(values or (), key=str):
                check_label(v, valid, what)
        subjects, takes = _as_set(subject), _as_set(take)
        takes = None if takes is None else {int(t) for t in takes}

        def keep(c: Clip) -> bool:
            return ((emotions is None or c.emotion in emotions)
                    and (behaviours is None or c.behaviour in behaviours)
                    and (subjects is None or c.subject in subjects)
                    and (takes is None or c.take in takes)
                    and (views is None or c.view in views))

        return Dataset(c for c in self._clips if keep(c))

    def split(self, test_takes: int | Iterable[int]) -> tuple["Dataset", "Dataset"]:
        """(train, test) by take: clips whose take is in `test_takes` go to test.

        Raises:
            DataError: a requested take that no clip has (the takes present are listed).
        """
        wanted = {int(t) for t in _as_set(test_takes)}
        absent = sorted(wanted - set(self.takes))
        if absent:
            raise DataError(f"split: take(s) {', '.join(map(str, absent))} not in the dataset; "
                            f"takes are {', '.join(map(str, self.takes)) or 'none (empty dataset)'}")
        train = Dataset(c for c in self._clips if c.take not in wanted)
        test = Dataset(c for c in self._clips if c.take in wanted)
        return train, test

    # ----------------------------------------------------------- outputs
    def save(self, folder: str | os.PathLike) -> list[Path]:
        """Write one `<name>.npz` per clip (Clip.save, atomic) into `folder`; returns the paths."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return [clip.save(folder / f"{name}.npz") for clip, name in zip(self._clips, self._names)]

    def summary(self) -> list[tuple[str, str, str, int, int, float]]:
        """One row per clip: (emotion, behaviour, subject, take, frames, fps); see `SUMMARY_COLUMNS`."""
        return [(c.emotion or "", c.behaviour or "", c.subject, c.take, c.n_frames, c.fps) for c in self._clips]
