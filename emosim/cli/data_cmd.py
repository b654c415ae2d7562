"""`emosim data ...`: synthesise, convert and inspect motion clips."""

from __future__ import annotations

import argparse
from pathlib import Path

from emosim.cli.argtypes import int_in, limited_float, seed
from emosim.jsonout import to_json

__all__ = ["register"]

_RIG_HELP = ("BVH joint map: bandai, cmu, xsens, emosim, 'infer' or a rig .json file (default: a shipped map "
             "detected from the joint names, else one inferred from the skeleton)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `data` command group."""
    data = sub.add_parser("data", help="synthesise, convert and inspect motion clips")
    dsub = data.add_subparsers(dest="data_command", metavar="ACTION", required=True)

    p = dsub.add_parser("synth", help="write the embedded synthetic emotional stand/walk clips as .npz")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--takes", type=int_in(1, 1000), default=3, help="takes per emotion, behaviour and subject (default 3)")
    p.add_argument("--duration", type=limited_float("max_seconds"), default=5.0, help="seconds per clip (default 5)")
    p.add_argument("--kinect", action="store_true", help="also write the 30 Hz 9-joint Kinect-style variant")
    p.set_defaults(func=_synth)

    p = dsub.add_parser("convert", help="convert BVH / MVNX / Kinect CSV (or .npz) to an emosim clip .npz")
    p.add_argument("file", type=Path)
    p.add_argument("--out", required=True, type=Path, help="output .npz")
    p.add_argument("--rig", default=None, help=_RIG_HELP)
    p.add_argument("--unit", default=None, choices=("m", "cm", "mm", "inch", "cmu"), help="BVH length unit (default: detected)")
    p.add_argument("--up", default=None, choices=("y", "z"), help="BVH up axis (default: detected)")
    p.add_argument("--save-rig", default=None, type=Path, metavar="RIG.json",
                   help="BVH only: also write the joint map used (inferred or shipped) as a rig file to edit "
                        "and pass back with --rig")
    p.add_argument("--emotion", default=None, help="emotion label to store (overrides what the file says)")
    p.add_argument("--behaviour", default=None, help="behaviour label to store: stand or walk")
    p.set_defaults(func=_convert)

    p = dsub.add_parser("inspect", help="print a summary of a clip file (frames, fps, bone lengths, speed, foot skate)")
    p.add_argument("file", type=Path)
    p.add_argument("--rig", default=None, help=_RIG_HELP)
    p.add_argument("--rig-report", action="store_true",
                   help="BVH only: also print which source joint(s) each of the 26 joints reads, and how that was decided")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_inspect)


def _load(path: Path, rig: str | None = None, want_rig: bool = False, **kwargs):
    """The clip, and with `want_rig` the rig a BVH file was read with (an error for other files)."""
    from emosim.data.loaders import load_bvh_with_rig, load_clip
    from emosim.errors import DataError

    if not want_rig:
        return load_clip(path, rig=rig, **kwargs), None
    if path.suffix.lower() != ".bvh":
        raise DataError(f"{path}: --rig-report and --save-rig apply to .bvh files only; got {path.suffix or 'no suffix'}")
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    return load_bvh_with_rig(path, rig=rig, **kwargs)


def _synth(args: argparse.Namespace) -> int:
    from emosim.data.synth import SynthConfig, synth_dataset, synth_kinect_clip
    from emosim.errors import ConfigError
    from emosim.progress import progress

    if args.takes < 1:
        raise ConfigError(f"--takes {args.takes}: expected a positive number of takes")
    if not args.duration > 0:
        raise ConfigError(f"--duration {args.duration}: expected a positive number of seconds")
    config = SynthConfig(takes=tuple(range(args.takes)), duration_s=args.duration, seed=args.seed)
    clips = synth_dataset(config)
    out: Path = args.out
    for clip in progress(clips, desc="writing clips", unit="clip"):
        clip.save(out / f"{clip.name}.npz")
        if args.kinect:
            k = synth_kinect_clip(clip.emotion, clip.behaviour, subject=clip.subject, take=clip.take,
                                  seed=args.seed, duration_s=args.duration)
            k.save(out / "kinect" / f"{k.name}.npz")
    n = len(clips) * (2 if args.kinect else 1)
    print(f"wrote {n} clips to {out}")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from emosim.data.rigmap import save_rig_file

    clip, resolved = _load(args.file, rig=args.rig, want_rig=args.save_rig is not None, unit=args.unit, up=args.up)
    changes = {}
    if args.emotion is not None:
        changes["emotion"] = args.emotion
    if args.behaviour is not None:
        changes["behaviour"] = args.behaviour
    if changes:
        clip = clip.replace(**changes)
    path = clip.save(args.out)
    print(f"wrote {path}: {clip.n_frames} frames at {clip.fps:g} fps, {clip.positions.shape[1]} joints")
    if resolved is not None:
        save_rig_file(resolved.rig, args.save_rig)
        print(f"wrote {args.save_rig}: rig {resolved.rig.name} ({resolved.origin}); pass it back with --rig {args.save_rig}")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from emosim.data.metrics import inspect

    clip, resolved = _load(args.file, rig=args.rig, want_rig=args.rig_report)
    summary = inspect(clip)
    if args.json:
        if resolved is not None:
            summary["rig"] = resolved.report()
        print(to_json(summary))
        return 0
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        shown = f"{value:.4g}" if isinstance(value, float) else value
        print(f"{key:<{width}}  {shown}")
    if resolved is not None:
        print()
        print("\n".join(resolved.report_lines()))
    return 0
