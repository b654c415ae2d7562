"""Where items run: a local process pool (the default) or Ray (`pip install emosim[ray]`).

Both run the same `run_item(fn, item, shared)` and yield the same events. The shared object
(networks, large arrays) crosses once: to each pool worker through its initializer, to Ray
through one `ray.put` whose reference every task receives (Ray hands numpy arrays over from
its object store without copying them). A worker that dies takes its item with it: the pool
is rebuilt and the items that were running on it are submitted again, Ray retries the task
itself (`max_retries`); after `max_retries` retries the item is recorded as failed.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
import sys
import time
import traceback
from typing import Any, Callable, Iterable, Iterator

from emosim.batch.items import BatchItem
from emosim.errors import ConfigError

__all__ = ["BACKENDS", "ItemFunction", "run_item", "local_events", "ray_events", "init_ray", "import_ray"]

BACKENDS: tuple[str, ...] = ("local", "ray")

#: fn(item, shared) -> a flat dict of results (one table row); raising marks the item failed.
ItemFunction = Callable[[BatchItem, Any], dict]

#: (event, item, record): event "done" with the item's record, or "retry" (record None).
Event = tuple[str, BatchItem, "dict | None"]


def _limit_threads() -> None:
    # One torch thread per worker: N workers on N cores, not N x N threads.
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _ray_attempt() -> int | None:
    """0 on a Ray task's first attempt, 1 on its first retry, ...; None outside Ray."""
    if "ray" not in sys.modules:
        return None
    try:
        import ray

        if not ray.is_initialized():
            return None
        return int(ray._private.worker.global_worker.core_worker.get_current_task_attempt_number())
    except Exception:  # not inside a task, or a Ray without this call: the retry count is unknown
        return None


def run_item(fn: ItemFunction, item: BatchItem, shared: Any) -> dict:
    """Run one item and describe the outcome: {status ok|failed, error, seconds, result, attempt}.

    Any exception of the item (a bad file, a diverged simulation) becomes status "failed" with
    its message; only the death of the process itself escapes (and is retried by the backend).
    """
    _limit_threads()
    start = time.perf_counter()
    try:
        result, status, error = dict(fn(item, shared)), "ok", None
    except Exception as exc:
        result, status = {}, "failed"
        error = f"{type(exc).__name__}: {exc}".strip()
        error = error if len(error) < 2000 else error[:2000] + "..."
        if os.environ.get("EMOSIM_BATCH_TRACEBACK"):
            traceback.print_exc()
    return {"status": status, "error": error, "seconds": time.perf_counter() - start, "result": result,
            "attempt": _ray_attempt()}


def _crashed(attempts: int, why: str) -> dict:
    return {"status": "failed", "error": f"the worker process died on each of {attempts} attempts ({why})",
            "seconds": None, "result": {}, "attempts": attempts}


# ---- local process pool ---------------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(fn: ItemFunction, shared: Any) -> None:
    _WORKER["fn"], _WORKER["shared"] = fn, shared


def _pool_task(item: BatchItem) -> dict:
    return run_item(_WORKER["fn"], item, _WORKER["shared"])


def _stop_pool(pool) -> None:
    """Cancel what waits and end the workers now (an interrupted batch does not wait for running items)."""
    processes = list(getattr(pool, "_processes", {}).values())  # the pool's own children
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()


def local_events(fn: ItemFunction, items: Iterable[BatchItem], shared: Any = None, workers: int | None = None,
                 max_retries: int = 2) -> Iterator[Event]:
    """Run items on a pool of `workers` processes (default: the CPU count), yielding events as they finish.

    At most `workers` items are in flight, so the items charged with a retry when the pool
    breaks are the ones that were running.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    workers = workers or os.cpu_count() or 1
    pending = collections.deque(items)
    attempts: collections.Counter[str] = collections.Counter()
    context = multiprocessing.get_context("spawn")  # fresh interpreters, as on Ray: no forked torch/MuJoCo state
    while pending:
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker, initargs=(fn, shared))
        in_flight: dict[Any, BatchItem] = {}
        broken = None
        try:
            while (pending or in_flight) and broken is None:
                while pending and len(in_flight) < workers:
                    item = pending.popleft()
                    try:
                        future = pool.submit(_pool_task, item)
                    except BrokenProcessPool as exc:  # a worker died since the last wait: the item never ran
                        pending.appendleft(item)
                        broken = exc
                        break
                    attempts[item.key] += 1
                    in_flight[future] = item
                if broken is not None:
                    break
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        record = future.result()
                    except BrokenProcessPool as exc:
                        broken = exc
                        continue
                    item = in_flight.pop(future)
                    yield "done", item, {**record, "attempts": attempts[item.key]}
        finally:
            _stop_pool(pool)
        if broken is not None:
            finished = [f for f in in_flight if f.done() and not f.cancelled() and f.exception() is None]
            for future in finished:  # done just before the pool broke
                item = in_flight.pop(future)
                yield "done", item, {**future.result(), "attempts": attempts[item.key]}
            # Every other item in flight went down with the pool: try each again, in its order.
            for item in reversed(list(in_flight.values())):
                if attempts[item.key] > max_retries:
                    yield "done", item, _crashed(attempts[item.key], f"{type(broken).__name__}: {broken}")
                else:
                    pending.appendleft(item)
            for item in in_flight.values():
                if attempts[item.key] <= max_retries:
                    yield "retry", item, None


# ---- Ray ------------------------------------------------------------------------------------------------------

def import_ray():
    """The ray module, or a ConfigError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'emosim[ray]' (or use --backend local)") from None
    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None) -> None:
    """Connect to a Ray cluster at `address`, or start a local one with `num_cpus` CPUs.

    A local cluster's workers get this process's sys.path (as a spawned pool worker does),
    so they import the same emosim and the same item functions; a cluster's nodes need
    emosim installed and the input files at the same paths (a shared file system).
    """
    ray = import_ray()
    if address is not None:
        ray.init(address=address, log_to_driver=False)
        return
    path = os.pathsep.join(dict.fromkeys(os.path.abspath(p or os.getcwd()) for p in sys.path))
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})


def ray_events(fn: ItemFunction, items: Iterable[BatchItem], shared: Any = None, workers: int | None = None,
               max_retries: int = 2, address: str | None = None) -> Iterator[Event]:
    """Run items as Ray tasks (one CPU each), yielding events as they finish.

    Uses the running Ray if `ray.init` was called, else connects to `address` or starts a
    local cluster (of `workers` CPUs, default all) and shuts it down at the end.
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        init_ray(address, workers)
    try:
        task = ray.remote(num_cpus=1, max_retries=max_retries)(run_item)
        shared_ref = ray.put(shared)
        pending = collections.deque(items)
        limit = workers or len(pending)
        in_flight: dict[Any, BatchItem] = {}
        try:
            while pending or in_flight:
                while pending and len(in_flight) < limit:
                    item = pending.popleft()
                    in_flight[task.remote(fn, item, shared_ref)] = item
                ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0)
                for ref in ready:
                    item = in_flight.pop(ref)
                    try:
                        record = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # the task's process died on every attempt
                        yield "done", item, _crashed(max_retries + 1, type(exc).__name__)
                        continue
                    attempts = (record["attempt"] or 0) + 1
                    for _ in range(attempts - 1):
                        yield "retry", item, None
                    yield "done", item, {**record, "attempts": attempts}
        finally:
            for ref in in_flight:
                ray.cancel(ref, force=True)
            if in_flight:
                # Cancelling is asynchronous: wait until the tasks are gone, so nothing of an interrupted
                # run still runs (or writes) once it has returned.
                ray.wait(list(in_flight), num_returns=len(in_flight), timeout=10.0)
    finally:
        if started:
            ray.shutdown()
