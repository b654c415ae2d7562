"""Stage times of `emosim demo`: the old inline run_demo (git revision --old) against today's, same settings.

Runs, one after the other on fresh caches:
  1. the old path: emosim/demo.py and emosim/demo_contacts.py of --old, loaded from git
     (its stages inline, one process, no physics or video cache),
  2. the new path (stage functions, --workers processes, physics and video cache), cold,
  3. the new path again on the same cache (the cached rerun).
Each prints its stage times (wall and CPU; the new path's CPU includes its workers'); the
last lines give totals and the ratios old / new. The same settings go to both: --quick or the
full run, --emotions, --seconds, --epochs, --iterations (train epochs and recognition
iterations of the fast preset; defaults keep it a smoke run of a few minutes).

Usage: python bench/demo_stages.py [--old 0347948] [--full] [--emotions joy,sadness]
       [--seconds 1] [--epochs 30] [--iterations 20] [--workers 2] [--out DIR]
The machine may be shared: the CPU seconds say what the wall seconds do not.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# bench/retarget.py would shadow the retarget package: import from the repository root instead.
sys.path[:] = [str(ROOT)] + [p for p in sys.path if Path(p or ".").resolve() != ROOT / "bench"]


def _old_demo(rev: str, folder: Path):
    """The old emosim.demo as a module, its demo_contacts import pointed at the old demo_contacts."""
    for name in ("demo", "demo_contacts"):
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:emosim/{name}.py"], check=True,
                              capture_output=True, text=True).stdout
        text = text.replace("from emosim.demo_contacts import", "from old_demo_contacts import")
        (folder / f"old_{name}.py").write_text(text)
    sys.path.insert(0, str(folder))
    spec = importlib.util.spec_from_file_location("old_demo", folder / "old_demo.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_demo"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _run(label: str, fn) -> tuple[float, float, dict]:
    wall, cpu = time.perf_counter(), time.process_time()
    index = fn()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    summary = json.loads((Path(index).parent / "summary.json").read_text())
    print(f"\n{label}: {wall:.1f} s wall, {cpu:.1f} s CPU in this process")
    for key, seconds in summary["timings_s"].items():
        print(f"  {key:28s} {seconds:8.1f} s")
    for t in summary.get("stage_times", []):
        print(f"  {t['stage']:28s} cpu {t['cpu_s']:7.1f} s here + {t['workers_cpu_s']:7.1f} s in workers")
    return wall, cpu + sum(t["workers_cpu_s"] for t in summary.get("stage_times", [])), summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old", default="0347948", help="git revision of the old demo")
    parser.add_argument("--full", action="store_true", help="the full run (default: --quick)")
    parser.add_argument("--emotions", default="joy,sadness")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: a temporary one)")
    args = parser.parse_args()
    os.environ.setdefault("EMOSIM_NO_PROGRESS", "1")

    from emosim import demo
    from emosim.model import config as model_config

    emotions = tuple(args.emotions.split(","))
    changes = (("epochs", args.epochs), ("max_iterations", args.iterations))
    out = args.out or Path(tempfile.mkdtemp(prefix="demo_stages_"))
    out.mkdir(parents=True, exist_ok=True)
    old = _old_demo(args.old, out)
    old.EMOTIONS = emotions  # the old demo reads the module constant
    base_preset = model_config.get_preset

    @dataclasses.dataclass(frozen=True)
    class OldConfig(old.DemoConfig):
        @property
        def seconds(self) -> float:
            return args.seconds

    def run_old():
        model_config.get_preset = lambda name: base_preset(name).with_(**dict(changes))
        import emosim.model as model_pkg

        model_pkg.get_preset = model_config.get_preset
        try:
            return old.run_demo(OldConfig(out_dir=out / "old", quick=not args.full))
        finally:
            model_config.get_preset = model_pkg.get_preset = base_preset

    def run_new(folder: str):
        return demo.run_demo(demo.DemoConfig(out_dir=out / folder, quick=not args.full, emotions=emotions,
                                             clip_seconds=args.seconds, preset_changes=changes, workers=args.workers))

    os.environ["EMOSIM_CACHE"] = str(out / "cache_old")
    old_wall, old_cpu, _ = _run(f"old ({args.old}, one process)", run_old)
    os.environ["EMOSIM_CACHE"] = str(out / "cache_new")
    new_wall, new_cpu, _ = _run(f"new ({args.workers} workers), cold cache", lambda: run_new("new"))
    re_wall, re_cpu, _ = _run("new, cached rerun", lambda: run_new("rerun"))
    print(f"\ntotal wall: old {old_wall:.1f} s, new {new_wall:.1f} s (old/new {old_wall / new_wall:.2f}), "
          f"cached rerun {re_wall:.1f} s (old/rerun {old_wall / re_wall:.2f})")
    print(f"total CPU:  old {old_cpu:.1f} s, new {new_cpu:.1f} s, cached rerun {re_cpu:.1f} s")
    print(f"outputs under {out}")


if __name__ == "__main__":
    main()
