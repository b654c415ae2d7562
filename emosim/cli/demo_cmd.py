"""`emosim demo`: run the whole pipeline and write renders/demo/index.html."""

from __future__ import annotations

import argparse
from pathlib import Path

from emosim.cli.argtypes import int_in, seed

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `demo` command."""
    p = sub.add_parser("demo", help="run the whole pipeline on the embedded data and write an HTML report")
    p.add_argument("--data", type=Path, default=None, help="a folder of mocap files instead of the embedded synthetic data")
    p.add_argument("--out", type=Path, default=Path("renders/demo"), help="output folder (default renders/demo)")
    p.add_argument("--quick", action="store_true", help="the ~1-minute version")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--no-cache", action="store_true",
                   help="recompute the networks, physics and videos even if a cached copy exists")
    p.add_argument("--workers", type=int_in(1, 64), default=None,
                   help="processes for the training, physics and videos (default: the CPUs available, at most 4)")
    p.add_argument("--video-quality", choices=("fast", "full"), default="fast",
                   help="fast (default): the bodies alone; full: also shadows, floor reflection and anti-aliasing "
                        "(about 10x the rendering time on a software renderer)")
    p.add_argument("--search", action=argparse.BooleanOptionalAction, default=True,
                   help="balance rollouts with the correction search (default; rewind at each failure, try "
                        "corrections of the controller's targets; slower where a motion fails); --no-search: "
                        "the controller alone")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from emosim.demo import DemoConfig, run_demo

    if args.data is not None and not args.data.is_dir():
        from emosim.errors import DataError

        raise DataError(f"--data {args.data}: not a folder; expected a folder of .bvh/.mvnx/.csv/.npz clips")
    index = run_demo(DemoConfig(out_dir=args.out, data=args.data, quick=args.quick, seed=args.seed,
                                cache=not args.no_cache, workers=args.workers, video_quality=args.video_quality,
                                search=args.search))
    print(index)
    return 0
