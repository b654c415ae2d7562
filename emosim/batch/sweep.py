"""`emosim sweep`: the case studies over seeds and settings, one batch item per run, aggregated.

Each run is the case-study driver (`case1`, `case2`, `case_bandai`) with the preset's seed
and `--set` settings changed (a comma list of values makes a grid); its outputs go to
DIR/runs/NAME-KEY/, its figures to one row of DIR/results.* (per seed), and
DIR/summary.* holds, per setting and figure, the number of seeds, mean, standard
deviation (n - 1), min and max.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
from pathlib import Path
from typing import Any, Callable, Sequence

from emosim.batch.items import BatchItem, file_digest, item_key
from emosim.batch.pipeline import flatten
from emosim.errors import ConfigError, DataError

__all__ = ["CASES", "case_drivers", "parse_seeds", "parse_settings", "sweep_items", "sweep_item", "case_summary",
           "aggregate", "run_sweep"]

CASES: tuple[str, ...] = ("case1", "case2", "bandai")

#: The most seeds one sweep takes (a typo such as 0-19999 would queue days of training).
MAX_SEEDS = 1000


def case_drivers() -> dict[str, Callable[..., dict]]:
    """The case-study drivers by case name: the one place this package imports them from."""
    from emosim.model.case_studies import bandai_walk_study, case1_generation, case2_recognition

    return {"case1": case1_generation, "case2": case2_recognition, "bandai": bandai_walk_study}


def parse_seeds(text: str) -> list[int]:
    """Seeds from "0-19", "3" or "0,2,5-7" (sorted, without repeats)."""
    seeds: set[int] = set()
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ConfigError(f"--seeds {text!r}: expected seeds such as 0-19, 3 or 0,2,5-7") from None
        if a < 0 or b < a:
            raise ConfigError(f"--seeds {text!r}: {part!r} is not a range of seeds >= 0 (low-high)")
        if b - a + 1 + len(seeds) > MAX_SEEDS:
            raise ConfigError(f"--seeds {text!r}: more than {MAX_SEEDS} seeds")
        seeds.update(range(a, b + 1))
    return sorted(seeds)


def _value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"--set value {text!r}: expected a finite number")
        return value
    return text.strip()


def parse_settings(pairs: Sequence[str]) -> list[dict[str, Any]]:
    """The grid of `--set key=value[,value...]` settings: one dict per combination (one empty dict if none)."""
    grid: dict[str, list[Any]] = {}
    for pair in pairs:
        key, sep, values = pair.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ConfigError(f"--set {pair!r}: expected key=value or key=v1,v2 (a field of the preset)")
        if key == "seed":
            raise ConfigError("--set seed=...: give the seeds with --seeds")
        if key in grid:
            raise ConfigError(f"--set {key}: given twice; list its values once (key=v1,v2)")
        grid[key] = [_value(v) for v in values.split(",")]
    return [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]


def _settings_label(settings: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in settings.items()) or "-"


def _data_digest(folder: Path) -> str:
    files = sorted(folder.glob("*.bvh"))
    if not files:
        raise DataError(f"{folder}: no .bvh files (expected the Bandai folder of dataset-1_*.bvh)")
    return hashlib.sha256("".join(f"{p.name}:{file_digest(p)};" for p in files).encode()).hexdigest()


def sweep_items(case: str, seeds: Sequence[int], settings: Sequence[dict[str, Any]], out_dir: str | os.PathLike,
                preset: str = "fast", data: str | os.PathLike | None = None) -> list[BatchItem]:
    """One item per (settings, seed): payload {case, seed, preset, set, data, out}.

    Every combination of settings is checked against the preset here, so a bad key fails
    before any run starts.
    """
    from emosim.batch.runner import item_path
    from emosim.model.config import get_preset

    if case not in CASES:
        raise ConfigError(f"case {case!r}: expected one of {', '.join(CASES)}")
    if case == "bandai":
        if data is None:
            raise ConfigError("sweep bandai needs --data (the folder of dataset-1_*.bvh files)")
        data = Path(data).resolve()
        if not data.is_dir():
            raise DataError(f"{data}: no such folder")
        digest = _data_digest(data)
    else:
        data, digest = None, "synthetic"
    for s in settings:
        get_preset(preset).with_(**s)
    items = []
    for s, seed in itertools.product(settings, seeds):
        config = {"case": case, "seed": seed, "preset": preset, "set": s}
        name = f"{case}/seed={seed}" + (f"/{_settings_label(s)}" if s else "")
        item = BatchItem(name, item_key(digest, config), {**config, "data": None if data is None else str(data)})
        run = Path(out_dir).resolve() / "runs" / item_path(out_dir, item).stem
        items.append(BatchItem(item.name, item.key, {**item.payload, "out": str(run)}))
    return items


def case_summary(case: str, report: dict) -> dict[str, Any]:
    """The figures of one case-study report that a sweep aggregates (numbers and flags)."""
    flat = flatten(report)
    if case == "case1":
        keys = []
        for b in report.get("behaviours", {}):
            keys += [f"behaviours.{b}.{k}" for k in (
                "final_loss", "min_pb_distance", "min_centroid_distance", "midpoints_between_ge2",
                "unseen_takes.accuracy", "round_trip.trained_correct_frac", "round_trip.trained_pb_distance_mean",
                "round_trip.midpoints_nearer", "train_seconds")]
        out = {k.removeprefix("behaviours."): flat.get(k) for k in keys}
        for b, e in report.get("behaviours", {}).items():
            out[f"{b}.still_by_end_of_long"] = len(e.get("still_by_end_of_long", []))
        return out
    if case == "case2":
        keys = ("accuracy", "iterations_mean", "diagonal_dominant", "min_centroid_distance", "min_pb_distance",
                "final_loss", "streaming.per_frame_ms", "train_seconds")
        return {k: flat.get(k) for k in keys}
    out = {"accuracy": report.get("accuracy"), "n_recognised": report.get("n_recognised")}
    out.update({f"fold.{f['held_out']}.accuracy": f["accuracy"] for f in report.get("folds", [])})
    for k in ("midpoints_between_ge2", "round_trip.trained_correct_frac", "round_trip.midpoints_nearer",
              "min_centroid_distance"):
        out[f"generation.{k}"] = flat.get(f"generation.{k}")
    return out


def sweep_item(item: BatchItem, shared: Any = None) -> dict[str, Any]:
    """Run one case study (the item's case, seed and settings) and return its `case_summary` row."""
    from emosim.model.config import get_preset

    p = item.payload
    preset = get_preset(p["preset"]).with_(seed=p["seed"], **p["set"])
    driver = case_drivers()[p["case"]]
    if p["case"] == "bandai":
        report = driver(p["data"], p["out"], preset)
    else:
        report = driver(p["out"], preset)
    return {"seed": p["seed"], "settings": _settings_label(p["set"]), **case_summary(p["case"], report)}


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return None


def aggregate(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per settings and figure over the ok rows: n, mean, std (n - 1; 0 for one seed), min, max."""
    skip = {"item", "status", "error", "seconds", "seed", "settings"}
    out = []
    ok = [r for r in rows if r.get("status") == "ok"]
    for label in dict.fromkeys(r["settings"] for r in ok):
        group = [r for r in ok if r["settings"] == label]
        figures = dict.fromkeys(k for r in group for k in r if k not in skip)
        for figure in figures:
            values = [v for v in (_number(r.get(figure)) for r in group) if v is not None]
            if not values:
                continue
            n, mean = len(values), sum(values) / len(values)
            std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
            out.append({"settings": label, "figure": figure, "n": n, "mean": mean, "std": std,
                        "min": min(values), "max": max(values)})
    return out


def run_sweep(case: str, seeds: Sequence[int], settings: Sequence[dict[str, Any]], out_dir: str | os.PathLike,
              preset: str = "fast", data: str | os.PathLike | None = None, **batch) -> tuple[Any, list[dict]]:
    """Run the sweep as a batch (`run_batch` keyword arguments in `batch`) and write DIR/summary.*.

    Returns:
        (BatchResult, the aggregated rows).
    """
    from emosim.batch.runner import run_batch
    from emosim.batch.table import write_table
    from emosim.io import atomic_write_json

    items = sweep_items(case, seeds, settings, out_dir, preset, data)
    result = run_batch(items, out_dir, sweep_item, desc=f"sweep {case}", **batch)
    summary = aggregate(result.rows)
    if summary:
        write_table(summary, out_dir, stem="summary")
    atomic_write_json(Path(out_dir) / "summary.json", {"case": case, "seeds": list(seeds), "preset": preset,
                                                       "settings": list(settings), "summary": summary})
    return result, summary
