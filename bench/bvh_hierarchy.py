"""How BVH hierarchy parsing scales with the joint count (wide: siblings; deep: one chain).

Parses generated hierarchies of n, 2n, 4n, ... joints (one frame each) and
prints the best-of-3 time and the ratio to the previous size: ~2 per doubling
is linear, ~4 quadratic (the parser before the explicit stack and the name set
took 0.24 / 0.85 / 3.0 s for 1k / 2k / 4k siblings and ended 10,000-deep
chains in RecursionError). The joint limit is raised for the run.

Usage: python bench/bvh_hierarchy.py [--start 1000] [--steps 5]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ["EMOSIM_MAX_JOINTS"] = "10000000"

from emosim.data.bvh import parse_bvh, stress_hierarchy_bvh  # noqa: E402


def wide(n: int) -> str:
    return stress_hierarchy_bvh("wide", n)


def deep(n: int) -> str:
    return stress_hierarchy_bvh("deep", n)


def best_of(text: str, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        parse_bvh(text)
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--start", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    print(f"{'shape':>5} {'joints':>8} {'seconds':>9} {'x prev':>7}")
    for shape, make in (("wide", wide), ("deep", deep)):
        prev = None
        for k in range(args.steps):
            n = args.start * 2**k
            t = best_of(make(n))
            print(f"{shape:>5} {n:>8} {t:>9.4f} {t / prev if prev else float('nan'):>7.2f}")
            prev = t


if __name__ == "__main__":
    main()
