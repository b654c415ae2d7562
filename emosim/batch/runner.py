"""`run_batch`: run items on a backend, one result file per item, one table for the batch.

Each item's record goes to DIR/items/NAME-KEY.json (atomically) as soon as it arrives, so an
interrupted batch keeps everything finished; a rerun reads those files and computes only the
items without one (and, with `retry_failed`, the failed ones). Every item appears in the
table exactly once, in the order given, whatever order and however many attempts it took.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from emosim.batch.backends import BACKENDS, ItemFunction, local_events, ray_events
from emosim.batch.items import BatchItem
from emosim.batch.table import write_table
from emosim.errors import ConfigError
from emosim.io import atomic_write_json

__all__ = ["BatchResult", "run_batch", "item_path", "read_record"]


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What `run_batch` did.

    Attributes:
        rows: the table, one row per item in the order given.
        computed: items run by this call (ok or failed).
        skipped: items whose result was already there.
        failed: rows with status failed (this call's and earlier ones).
        retried: attempts repeated because a worker process died.
        out_dir: the batch folder.
    """

    rows: list[dict[str, Any]]
    computed: int
    skipped: int
    failed: int
    retried: int
    out_dir: Path

    def summary(self) -> dict[str, Any]:
        """The counts, JSON-able."""
        return {"items": len(self.rows), "computed": self.computed, "skipped": self.skipped, "failed": self.failed,
                "retried": self.retried, "out": str(self.out_dir)}


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+=-]+", "_", name).strip("_.")[:80] or "item"


def item_path(out_dir: str | Path, item: BatchItem) -> Path:
    """DIR/items/NAME-KEY.json: where an item's record lives."""
    return Path(out_dir) / "items" / f"{_slug(item.name)}-{item.key}.json"


def read_record(out_dir: str | Path, item: BatchItem) -> dict | None:
    """The item's finished record, or None when there is none (or it is not this item's)."""
    path = item_path(out_dir, item)
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("key") != item.key or record.get("status") not in ("ok", "failed"):
        return None
    return record


def _json_safe(value: Any) -> Any:
    """Plain JSON: numpy scalars as numbers, NaN and infinities as null (strict parsers refuse them)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()  # a numpy scalar
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "tolist"):
        return _json_safe(value.tolist())
    return str(value)


def _row(record: dict) -> dict[str, Any]:
    return {"item": record["item"], "status": record["status"], "error": record.get("error"),
            "seconds": record.get("seconds"), **record.get("result", {})}


def run_batch(
    items: Sequence[BatchItem],
    out_dir: str | Path,
    fn: ItemFunction | None = None,
    shared: Any = None,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    max_retries: int = 2,
    retry_failed: bool = False,
    on_result: Callable[[BatchItem, dict], None] | None = None,
    markdown_columns: Sequence[str] | None = None,
    desc: str = "batch",
) -> BatchResult:
    """Run every unfinished item and write the table (DIR/results.parquet, .csv, .md).

    Args:
        items: the work; names and keys must be unique.
        out_dir: the batch folder (items/ holds one JSON record per item).
        fn: the item function, fn(item, shared) -> row dict (default
            `emosim.batch.pipeline.evaluate_item`); module-level, so workers can import it.
        shared: one object every item reads (networks, large arrays), sent to each worker once.
        backend: "local" (a process pool) or "ray".
        workers: processes (local) or concurrent tasks (ray); default the CPU count / the cluster.
        address: Ray cluster address (ray.init(address=...)); None starts a local cluster.
        max_retries: how often an item is tried again after its worker process died.
        retry_failed: compute again the items recorded as failed.
        on_result: called with (item, record) after each record is written.
        markdown_columns: the columns of results.md (default all).
        desc: the progress bar's label.
    Raises:
        ConfigError: unknown backend, bad counts, duplicate items.
    """
    from emosim.progress import progress_bar

    if backend not in BACKENDS:
        raise ConfigError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if workers is not None and workers < 1:
        raise ConfigError(f"workers={workers}: expected a positive count")
    if max_retries < 0:
        raise ConfigError(f"max_retries={max_retries}: expected 0 or more")
    if address is not None and backend != "ray":
        raise ConfigError(f"address {address!r}: only the ray backend connects to a cluster (use --backend ray)")
    for what in ("name", "key"):
        values = [getattr(i, what) for i in items]
        dupes = sorted({v for v in values if values.count(v) > 1})
        if dupes:
            raise ConfigError(f"batch items with the same {what}: {', '.join(dupes[:5])}")
    if fn is None:
        from emosim.batch.pipeline import evaluate_item as fn
    out_dir = Path(out_dir)
    records: dict[str, dict] = {}
    for item in items:
        record = read_record(out_dir, item)
        if record is not None and (record["status"] == "ok" or not retry_failed):
            records[item.key] = record
    todo = [i for i in items if i.key not in records]
    skipped = len(records)
    computed = retried = 0
    failed = sum(r["status"] == "failed" for r in records.values())
    started = time.time()
    bar = progress_bar(desc, total=len(items), unit="item", initial=skipped)
    try:
        if todo:
            events = (local_events(fn, todo, shared, workers, max_retries) if backend == "local"
                      else ray_events(fn, todo, shared, workers, max_retries, address))
            for event, item, outcome in events:
                if event == "retry":
                    retried += 1
                else:
                    record = _json_safe({"item": item.name, "key": item.key, **outcome, "payload": item.payload})
                    record.pop("attempt", None)
                    atomic_write_json(item_path(out_dir, item), record)
                    records[item.key] = record
                    computed += 1
                    failed += record["status"] == "failed"
                    bar.update(1)
                    if on_result is not None:
                        on_result(item, record)
                bar.set_postfix(done=len(records), failed=failed, retried=retried, refresh=False)
    finally:
        bar.close()
    rows = [_row(records[i.key]) for i in items]
    write_table(rows, out_dir, markdown_columns=markdown_columns)
    result = BatchResult(rows, computed, skipped, failed, retried, out_dir)
    atomic_write_json(out_dir / "batch.json", {**result.summary(), "backend": backend, "workers": workers,
                                               "address": address, "seconds": time.time() - started})
    return result
