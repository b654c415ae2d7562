"""Speed of `emosim batch`: the process pool with 1 vs 2 workers, and Ray on 2 CPUs vs the pool with 2.

    python bench/batch.py [--items 40] [--work pipeline|cpu] [--clip-seconds 1.0] [--no-ray]

Runs the same items three times into fresh folders (so nothing is skipped) and prints the
wall time of each and two ratios: the pool's speed-up from 1 to 2 workers (goal >= 1.7x on
2 free cores) and Ray's overhead over the pool with 2 workers (goal <= 15 %). The Ray
cluster is started before its run is timed (its start-up is printed apart); every run
starts its own worker processes, which import emosim and warm up within the timing.

--work pipeline (default): the batch's own item (retarget fast -> balance -> report,
no feasibility QP or self-collision probe) on synthetic clips of --clip-seconds at 30 fps,
five emotions x stand / walk x takes. --work cpu: a fixed amount of arithmetic per item
(eigenvalues of 200 x 200 matrices), which measures the batch machinery alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

# bench/retarget.py is named like the package: keep this folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("EMOSIM_NO_PROGRESS", "1")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core per worker
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from emosim.batch import BatchItem, PipelineConfig, folder_items, item_key, run_batch  # noqa: E402


def cpu_item(item: BatchItem, shared) -> dict:
    """A fixed amount of work: eigenvalues of seeded random symmetric matrices."""
    rng = np.random.default_rng(item.payload["i"])
    total = 0.0
    for _ in range(item.payload["repeats"]):
        a = rng.standard_normal((200, 200))
        total += float(np.linalg.eigvalsh(a + a.T)[-1])
    return {"largest_eigenvalue_sum": total}


def pipeline_items(folder: Path, n: int, seconds: float) -> list[BatchItem]:
    from emosim.constants import EMOTIONS
    from emosim.data.synth import synth_clip

    k = 0
    while k < n:
        emotion, behaviour, take = EMOTIONS[k % 5], ("stand", "walk")[(k // 5) % 2], k // 10
        synth_clip(emotion, behaviour, take=take, duration_s=seconds, fps=30.0).save(
            folder / f"{emotion}_{behaviour}_{take}.npz")
        k += 1
    config = PipelineConfig(modes=("balance",), feasibility=False, self_collision=False, retarget="fast")
    return folder_items(folder, config.to_dict())


def timed(items, fn, out: Path, **kwargs) -> float:
    start = time.perf_counter()
    res = run_batch(items, out, fn, **kwargs)
    seconds = time.perf_counter() - start
    assert res.computed == len(items), res.summary()
    failed = [r["item"] for r in res.rows if r["status"] != "ok"]
    print(f"  {out.name:>8}: {seconds:7.1f} s  ({len(items) / seconds:.2f} items/s, {len(failed)} failed)", flush=True)
    return seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=40)
    ap.add_argument("--work", choices=("pipeline", "cpu"), default="pipeline")
    ap.add_argument("--clip-seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=60, help="--work cpu: matrices per item")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="emosim-bench-batch-") as tmp:
        tmp = Path(tmp)
        if args.work == "cpu":
            items = [BatchItem(f"item_{i:03d}", item_key(str(i), {"repeats": args.repeats}),
                               {"i": i, "repeats": args.repeats}) for i in range(args.items)]
            fn = cpu_item
        else:
            (tmp / "clips").mkdir()
            items, fn = pipeline_items(tmp / "clips", args.items, args.clip_seconds), None
        print(f"{len(items)} items ({args.work}), {os.cpu_count()} CPUs, load average "
              f"{', '.join(f'{v:.1f}' for v in os.getloadavg())}", flush=True)
        t1 = timed(items, fn, tmp / "local-1", backend="local", workers=1)
        t2 = timed(items, fn, tmp / "local-2", backend="local", workers=2)
        print(f"local 2 workers vs 1: {t1 / t2:.2f}x faster (goal >= 1.7x)")
        if args.no_ray:
            return 0
        try:
            import ray  # noqa: F401
        except ImportError:
            print("ray: not installed (pip install 'emosim[ray]'), its run skipped")
            return 0
        from emosim.batch import init_ray

        start = time.perf_counter()
        init_ray(num_cpus=2)
        print(f"  ray cluster start: {time.perf_counter() - start:.1f} s (not timed below)")
        try:
            tr = timed(items, fn, tmp / "ray-2", backend="ray")
        finally:
            import ray

            ray.shutdown()
        print(f"ray 2 CPUs vs local 2 workers: {100 * (tr / t2 - 1):+.1f} % time (goal <= +15 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
