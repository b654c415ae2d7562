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

--against REV instead runs `emosim demo` of git revision REV (exported with git archive) and of this
tree, each in its own process on a fresh cache with the same settings, and prints their stage times
side by side (CPU here + in workers) and whether the report's numbers are the same (plausibility,
contact path, recognition tables, features). OMP/MKL thread settings are cleared for both, as for a
user. --epochs 0 --iterations 0 keep the fast preset's own training and recognition lengths.

--render prints the CPU per frame of the demo's grid cell and single clip (a retargeted synthetic walk
with its skeleton ghost) at each emosim.render.RenderQuality, in this process.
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


_CHILD = """
import sys, json
from pathlib import Path
from emosim.demo import DemoConfig, run_demo
kw = json.loads(sys.argv[1])
kw["out_dir"] = Path(kw["out_dir"])
kw["emotions"] = tuple(kw["emotions"])
kw["preset_changes"] = tuple(tuple(c) for c in kw["preset_changes"])
if __name__ == "__main__":
    run_demo(DemoConfig(**kw))
"""

#: Files whose numbers must not depend on how the demo is scheduled or rendered.
_SAME_FILES = ("plausibility.json", "contact_path.json", "data_features.md", "generated_features.md")
#: Report fields that are wall-clock measurements of the run itself.
_CLOCK_FIELDS = ("wall_time_s", "realtime_factor")


def _without_clock(value):
    if isinstance(value, dict):
        return {k: _without_clock(v) for k, v in value.items() if k not in _CLOCK_FIELDS}
    if isinstance(value, list):
        return [_without_clock(v) for v in value]
    return value


def against(args) -> None:
    """`emosim demo` of revision args.against and of this tree, each in a fresh process and cache."""
    out = args.out or Path(tempfile.mkdtemp(prefix="demo_against_"))
    out.mkdir(parents=True, exist_ok=True)
    base = out / f"tree_{args.against}"
    if not base.is_dir():
        base.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.against], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
    changes = [[k, v] for k, v in (("epochs", args.epochs), ("max_iterations", args.iterations)) if v]
    times = {}
    for label, tree in ((args.against, base), ("this tree", ROOT)):
        folder = out / ("before" if tree == base else "after")
        kw = {"out_dir": str(folder), "quick": not args.full, "emotions": args.emotions.split(","),
              "clip_seconds": args.seconds, "preset_changes": changes, "workers": args.workers}
        env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
        env.update(PYTHONPATH=str(tree), EMOSIM_CACHE=str(folder) + "_cache", EMOSIM_NO_PROGRESS="1")
        (out / "child.py").write_text(_CHILD)
        wall = time.perf_counter()
        subprocess.run([sys.executable, str(out / "child.py"), json.dumps(kw)], cwd=str(tree), env=env, check=True)
        wall = time.perf_counter() - wall
        summary = json.loads((folder / "summary.json").read_text())
        times[label] = ({t["stage"]: t for t in summary["stage_times"]}, wall)
    (before, wall_b), (after, wall_a) = times[args.against], times["this tree"]
    print(f"\n{'stage':14s} {'CPU before':>11s} {'CPU after':>10s} {'wall before':>12s} {'wall after':>11s}")
    for name in before:
        cpu = [t[name]["cpu_s"] + t[name]["workers_cpu_s"] for t in (before, after)]
        print(f"{name:14s} {cpu[0]:11.1f} {cpu[1]:10.1f} {before[name]['wall_s']:12.1f} {after[name]['wall_s']:11.1f}")
    total = [sum(t[n]["cpu_s"] + t[n]["workers_cpu_s"] for n in t) for t in (before, after)]
    print(f"{'total':14s} {total[0]:11.1f} {total[1]:10.1f} {wall_b:12.1f} {wall_a:11.1f}   (wall: the whole process)")
    print(f"CPU before / after: {total[0] / total[1]:.2f}; wall before / after: {wall_b / wall_a:.2f}")
    files = list(_SAME_FILES) + sorted(p.name for p in (out / "before").glob("table2*.csv"))
    for name in files:
        a, b = out / "before" / name, out / "after" / name
        if not (a.is_file() and b.is_file()):
            print(f"  {name}: missing")
        elif a.suffix == ".json":
            same = _without_clock(json.loads(a.read_text())) == _without_clock(json.loads(b.read_text()))
            print(f"  {name}: {'the same numbers' if same else 'DIFFERENT'} (apart from {', '.join(_CLOCK_FIELDS)})")
        else:
            print(f"  {name}: {'identical' if a.read_bytes() == b.read_bytes() else 'DIFFERENT'}")
    print(f"outputs under {out}")


def render_costs() -> None:
    """CPU per frame of the demo's cell and single-clip sizes at each RenderQuality."""
    from retarget import RetargetConfig, retarget

    from emosim.data.synth import synth_clip
    from emosim.demo import DemoConfig
    from emosim.render import RenderQuality, render_frames

    ref = retarget(synth_clip("joy", "walk", duration_s=1.0, fps=60.0), config=RetargetConfig.fast())
    qpos, skeleton = ref.qpos, ref.target_positions_m
    frames = list(range(0, qpos.shape[0], 2))
    config = DemoConfig()
    print(f"{'size':>9s} {'quality':>8s} {'ms CPU / frame':>15s}")
    for size in (config.cell_size, config.video_size):
        costs = {}
        for name, quality in (("full", RenderQuality()), ("fast", RenderQuality.fast())):
            next(render_frames(ref.model(), qpos, *size, skeleton=skeleton, frame_indices=[0], quality=quality))
            cpu = time.process_time()
            for _ in render_frames(ref.model(), qpos, *size, skeleton=skeleton, captions="joy walk",
                                   frame_indices=frames, quality=quality):
                pass
            costs[name] = (time.process_time() - cpu) / len(frames) * 1000
            print(f"{size[0]:>4d}x{size[1]:<4d} {name:>8s} {costs[name]:15.1f}")
        print(f"{'':9s} full / fast {costs['full'] / costs['fast']:.1f}")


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
    parser.add_argument("--against", default=None, metavar="REV",
                        help="compare `emosim demo` of git revision REV with this tree instead (see above)")
    parser.add_argument("--render", action="store_true", help="only the per-frame render cost of each quality")
    args = parser.parse_args()
    os.environ.setdefault("EMOSIM_NO_PROGRESS", "1")
    if args.render:
        return render_costs()
    if args.against:
        return against(args)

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
