"""emosim.batch: the same table on the local pool and on Ray, crashes retried once, reruns resume, failures kept.

Most tests run a tiny item function (a few arithmetic operations on a shared array), so the
scheduling is what they test; the pipeline item (retarget -> track -> report) runs in the
slow tests on 1 s synthetic clips.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from emosim.batch import BatchItem, item_key, read_parquet_rows, run_batch
from emosim.errors import ConfigError

pytest.importorskip("pyarrow")

N_ITEMS = 12


def toy_item(item: BatchItem, shared) -> dict:
    """A deterministic row from the item's number and the shared array; logs each call; crashes or fails on demand."""
    p = item.payload
    if p.get("log"):
        with open(p["log"], "a") as fh:
            fh.write(item.name + "\n")
    if p.get("crash_always") or (p.get("crash_marker") and not os.path.exists(p["crash_marker"])):
        if p.get("crash_marker"):
            Path(p["crash_marker"]).touch()
        os._exit(3)  # the worker process dies mid-item, once
    if p.get("fail"):
        raise ValueError(f"item {item.name}: cannot be read")
    x = shared["array"]
    return {"emotion": ("joy", "sadness", "fear")[p["i"] % 3], "value": float(x[p["i"]::N_ITEMS].sum()),
            "completed": p["i"] % 4 != 0, "frames": int(x.shape[0]) + p["i"]}


def shared_view_item(item: BatchItem, shared) -> dict:
    """Where the shared array came from: which process and object, and whether it is writeable."""
    x = shared["array"]
    return {"pid": os.getpid(), "object": id(x), "writeable": bool(x.flags.writeable)}


def toy_items(tmp_path: Path, **extra) -> list[BatchItem]:
    items = []
    for i in range(N_ITEMS):
        payload = {"i": i, **{k: (v(i) if callable(v) else v) for k, v in extra.items()}}
        payload = {k: v for k, v in payload.items() if v is not None}
        items.append(BatchItem(f"clip_{i:02d}.npz", item_key(f"input {i}", {"toy": 1}), payload))
    return items


@pytest.fixture(scope="module")
def shared():
    return {"array": np.arange(240_000, dtype=np.float64) / 7.0}  # 1.9 MB: crosses once, not per task


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    from emosim.batch import init_ray

    init_ray(num_cpus=2)
    yield ray
    ray.shutdown()


def table_without_timing(out: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "seconds"} for row in read_parquet_rows(out / "results.parquet")]


def test_local_batch_writes_one_row_per_item_in_order(tmp_path, shared):
    res = run_batch(toy_items(tmp_path), tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert [r["item"] for r in rows] == [f"clip_{i:02d}.npz" for i in range(N_ITEMS)]
    assert all(r["status"] == "ok" and r["error"] is None for r in rows)
    assert rows[5]["value"] == pytest.approx(float(shared["array"][5::N_ITEMS].sum()))
    assert res.computed == N_ITEMS and res.skipped == 0 and res.failed == 0
    csv_lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("item,status,error,seconds,emotion,value") and len(csv_lines) == N_ITEMS + 1
    assert (tmp_path / "out" / "results.md").read_text().count("\n| clip_") == N_ITEMS
    records = sorted((tmp_path / "out" / "items").glob("*.json"))
    assert len(records) == N_ITEMS and json.loads(records[0].read_text())["status"] == "ok"


def test_local_pool_sends_the_shared_object_once_per_worker(tmp_path, shared):
    res = run_batch(toy_items(tmp_path), tmp_path / "out", shared_view_item, shared, workers=2)
    by_pid: dict[int, set[int]] = {}
    for row in res.rows:
        by_pid.setdefault(row["pid"], set()).add(row["object"])
    assert all(len(objects) == 1 for objects in by_pid.values()), by_pid  # one unpickled copy per process


def test_a_failing_item_is_recorded_and_the_rest_complete(tmp_path, shared):
    items = toy_items(tmp_path, fail=lambda i: True if i == 7 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert [r["status"] for r in rows].count("ok") == N_ITEMS - 1
    assert rows[7]["status"] == "failed" and "ValueError: item clip_07.npz: cannot be read" in rows[7]["error"]
    assert res.failed == 1
    # a rerun keeps the failure unless asked to try it again
    assert run_batch(items, tmp_path / "out", toy_item, shared).computed == 0
    assert run_batch(items, tmp_path / "out", toy_item, shared, retry_failed=True).computed == 1


def test_a_killed_worker_is_retried_and_its_item_appears_once(tmp_path, shared):
    items = toy_items(tmp_path, crash_marker=lambda i: str(tmp_path / "crashed") if i == 4 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert (tmp_path / "crashed").exists()  # the crash did happen
    assert sorted(r["item"] for r in rows) == sorted({i.name for i in items}) and len(rows) == N_ITEMS
    assert all(r["status"] == "ok" for r in rows)
    assert res.retried >= 1


def test_an_item_that_always_kills_its_worker_fails_after_the_retries(tmp_path, shared):
    items = toy_items(tmp_path)[:3]
    items[1] = BatchItem(items[1].name, items[1].key, {**items[1].payload, "crash_always": True})
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=1, max_retries=1)
    assert [r["status"] for r in res.rows] == ["ok", "failed", "ok"]
    assert "died on each of 2 attempts" in res.rows[1]["error"]


def test_a_rerun_after_an_interruption_computes_only_the_unfinished_items(tmp_path, shared):
    log = tmp_path / "calls.log"
    items = toy_items(tmp_path, log=str(log))
    seen = []

    def stop_after_five(item, record):
        seen.append(item.name)
        if len(seen) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(items, tmp_path / "out", toy_item, shared, workers=2, on_result=stop_after_five)
    finished = len(list((tmp_path / "out" / "items").glob("*.json")))
    assert finished == 5
    log.write_text("")
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=2)
    recomputed = log.read_text().split()
    assert res.skipped == 5 and res.computed == N_ITEMS - 5
    assert len(recomputed) == N_ITEMS - 5 and not set(recomputed) & set(seen)
    assert len(res.rows) == N_ITEMS and all(r["status"] == "ok" for r in res.rows)


def test_a_changed_config_is_computed_again(tmp_path, shared):
    items = toy_items(tmp_path)
    run_batch(items, tmp_path / "out", toy_item, shared, workers=1)
    changed = [BatchItem(i.name, item_key(f"input {i.payload['i']}", {"toy": 2}), i.payload) for i in items]
    assert run_batch(changed, tmp_path / "out", toy_item, shared, workers=1).computed == N_ITEMS


def test_bad_batch_settings_are_refused(tmp_path, shared):
    items = toy_items(tmp_path)
    with pytest.raises(ConfigError, match="backend 'dask'"):
        run_batch(items, tmp_path, toy_item, shared, backend="dask")
    with pytest.raises(ConfigError, match="workers=0"):
        run_batch(items, tmp_path, toy_item, shared, workers=0)
    with pytest.raises(ConfigError, match="same name: clip_00.npz"):
        run_batch(items + items[:1], tmp_path, toy_item, shared)


@pytest.mark.slow
def test_ray_gives_the_same_table_as_the_local_pool(tmp_path, shared, ray_cluster):
    items = toy_items(tmp_path)
    run_batch(items, tmp_path / "local", toy_item, shared, backend="local", workers=2)
    res = run_batch(items, tmp_path / "ray", toy_item, shared, backend="ray")
    assert res.computed == N_ITEMS
    assert table_without_timing(tmp_path / "ray") == table_without_timing(tmp_path / "local")


@pytest.mark.slow
def test_ray_tasks_read_the_shared_array_from_the_object_store(tmp_path, shared, ray_cluster):
    res = run_batch(toy_items(tmp_path)[:4], tmp_path / "out", shared_view_item, shared, backend="ray")
    assert not any(r["writeable"] for r in res.rows)  # zero-copy views of one put, not per-task copies


@pytest.mark.slow
def test_ray_retries_a_killed_worker_and_its_item_appears_once(tmp_path, shared, ray_cluster):
    items = toy_items(tmp_path, crash_marker=lambda i: str(tmp_path / "crashed") if i == 4 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, backend="ray")
    rows = table_without_timing(tmp_path / "out")
    assert (tmp_path / "crashed").exists()
    assert [r["item"] for r in rows] == [i.name for i in items]
    assert all(r["status"] == "ok" for r in rows)
    assert res.retried == 1
    local = run_batch(toy_items(tmp_path), tmp_path / "local", toy_item, shared, workers=2)
    assert rows == [{k: v for k, v in r.items() if k != "seconds"} for r in local.rows]
