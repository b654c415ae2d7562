"""What a batch runs: items named after their input and keyed by a hash of that input and the config.

A folder of clips gives one item per motion file (any suffix `emosim.data.loaders.load_clip`
reads, or a reference .npz); a generation spec (JSON or TOML: models x PB targets x seconds)
gives one item per generated motion. The key names the item's result file, so a rerun finds
what is finished, and a changed file, model or setting is computed anew.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterable

from emosim.errors import ConfigError, DataError

__all__ = ["BatchItem", "item_key", "file_digest", "folder_items", "generation_items", "read_spec", "RESULT_FORMAT"]

#: Bumped when the result of an item changes meaning, so old results are not reused.
RESULT_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class BatchItem:
    """One unit of work of a batch.

    Attributes:
        name: the input, as the table's `item` column shows it (a file's path in its folder,
            model/target/seconds for a generated motion, case/seed/settings for a sweep run).
        key: hex digest of the input (file bytes or generation spec) and the config.
        payload: JSON-able description the item function reads.
    """

    name: str
    key: str
    payload: dict[str, Any]


def item_key(input_digest: str, config: Any) -> str:
    """A 20-hex-digit key from an input's digest and a JSON-able config."""
    text = json.dumps({"input": input_digest, "config": config, "format": RESULT_FORMAT}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def file_digest(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def folder_items(folder: str | os.PathLike, config: dict, skip: Iterable[str | os.PathLike] = ()) -> list[BatchItem]:
    """One item per motion file under `folder` (recursively, sorted), payload {"kind": "clip", "path", "config"}.

    Args:
        folder: the folder to scan; files with a suffix of `emosim.data.loaders.SUFFIXES`.
        config: the pipeline config (part of every key).
        skip: folders to leave out (the batch's own output, when it lies inside).
    """
    from emosim.data.loaders import SUFFIXES

    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder")
    skipped = [Path(s).resolve() for s in skip]
    items = []
    for path in sorted(folder.rglob("*")):
        if (not path.is_file() or path.suffix.lower() not in SUFFIXES or path.name.startswith(".")
                or any(s == path.resolve() or s in path.resolve().parents for s in skipped)):
            continue
        name = path.relative_to(folder).as_posix()
        items.append(BatchItem(name, item_key(file_digest(path), config),
                               {"kind": "clip", "path": str(path.resolve()), "config": config}))
    if not items:
        raise DataError(f"{folder}: no motion files; expected files ending in {', '.join(SUFFIXES)}")
    return items


def read_spec(path: str | os.PathLike) -> dict:
    """A generation spec from a .json or .toml file, checked.

    Keys: models (checkpoint paths, relative to the spec's folder), pb (targets:
    "trained", "midpoints" or "X,Y"; default ["trained"]), seconds (lengths; default [5.0]),
    fps (output rate; default 120 for a full-body model, else the model's).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such folder or file; expected a folder of motion files or a .json / .toml "
                        "generation spec")
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            spec = json.loads(path.read_text())
        elif suffix == ".toml":
            import tomllib

            spec = tomllib.loads(path.read_text())
        else:
            raise ConfigError(f"{path}: unsupported spec type {suffix or '(none)'!r}; expected a folder of clips, "
                              ".json or .toml")
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ConfigError(f"{path}: cannot parse the generation spec ({exc})") from None
    if not isinstance(spec, dict):
        raise ConfigError(f"{path}: expected a table with models, pb and seconds, got {type(spec).__name__}")
    unknown = sorted(set(spec) - {"models", "pb", "seconds", "fps"})
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)}; expected models, pb, seconds, fps")
    as_list = lambda v: v if isinstance(v, list) else [v]  # noqa: E731
    models, pbs, seconds = as_list(spec.get("models", [])), as_list(spec.get("pb", ["trained"])), \
        as_list(spec.get("seconds", [5.0]))
    if not models or not all(isinstance(m, str) for m in models):
        raise ConfigError(f"{path}: models={spec.get('models')!r}; expected a list of checkpoint paths")
    if not pbs or not all(isinstance(p, str) for p in pbs):
        raise ConfigError(f"{path}: pb={spec.get('pb')!r}; expected a list of 'trained', 'midpoints' or 'X,Y'")
    if not seconds or not all(isinstance(s, (int, float)) and not isinstance(s, bool) and 0 < s <= 3600
                              for s in seconds):
        raise ConfigError(f"{path}: seconds={spec.get('seconds')!r}; expected lengths in (0, 3600]")
    fps = spec.get("fps")
    if fps is not None and not (isinstance(fps, (int, float)) and not isinstance(fps, bool) and 0 < fps <= 1000):
        raise ConfigError(f"{path}: fps={fps!r}; expected a rate in (0, 1000]")
    resolved = [str((path.parent / m).resolve()) for m in models]
    return {"models": resolved, "pb": pbs, "seconds": [float(s) for s in seconds],
            "fps": None if fps is None else float(fps)}


def generation_items(spec_path: str | os.PathLike, config: dict) -> tuple[list[BatchItem], dict]:
    """The items of a generation spec (`read_spec`) and the shared objects they read.

    Returns:
        (items, shared): payload {"kind": "generate", "model", "target", "pb", "emotion",
        "seconds", "fps", "config"}; shared {"models": {path: TrainedRNNPB}}, loaded once
        here and sent to the workers once.
    """
    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.generate import pb_targets

    spec = read_spec(spec_path)
    items, models = [], {}
    for model_path in spec["models"]:
        model, _ = load_checkpoint(model_path)
        models[model_path] = model
        digest = file_digest(model_path)
        fps = spec["fps"] or (120.0 if model.encoder.view == "full" else float(model.encoder.fps))
        stem = Path(model_path).stem
        for pb_spec in spec["pb"]:
            for target, pb in pb_targets(model, pb_spec):
                emotion = target if target in model.emotion_names else None
                for seconds in spec["seconds"]:
                    gen = {"target": target, "pb": [float(v) for v in pb], "emotion": emotion,
                           "seconds": seconds, "fps": fps}
                    key = item_key(digest, {"generate": gen, "pipeline": config})
                    items.append(BatchItem(f"{stem}/{target}/{seconds:g}s", key,
                                           {"kind": "generate", "model": model_path, **gen, "config": config}))
    return items, {"models": models}
