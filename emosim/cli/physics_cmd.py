"""`emosim track`, `emosim evaluate`, `emosim render`: a motion in physics, its plausibility, its video."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

from emosim.cli.argtypes import fps_arg
from emosim.jsonout import to_json

__all__ = ["register", "load_reference", "balance_arg"]


def load_reference(path: Path, config=None):
    """A retarget.Reference from a reference .npz, or by retargeting any clip file; plus its clip (or None).

    `retarget.pipeline.reference_from_file`, imported when called (the CLI starts without torch).
    """
    from retarget.pipeline import reference_from_file

    return reference_from_file(path, config)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the physics commands."""
    from emosim.sim.config import MODES, PHYSICS_MODES

    p = sub.add_parser("track", help="run a reference (or a clip, retargeted first) in MuJoCo physics")
    p.add_argument("motion", type=Path, help="a reference .npz from 'emosim retarget', or any clip file")
    p.add_argument("--mode", choices=MODES, default="balance",
                   help="balance: the balance controller on the humanoid's own actuators (default); pd: position "
                        "servos only; assist: pd plus a measured pelvis wrench; kinematic: playback")
    p.add_argument("--out", type=Path, default=None, help="write the rollout arrays to this .npz")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _balance_options(p)
    p.set_defaults(func=_track)

    p = sub.add_parser("evaluate", help="physical plausibility report of one or more motions, side by side")
    p.add_argument("motions", type=Path, nargs="+", help="references (.npz) or clip files")
    p.add_argument("--modes", default=",".join(PHYSICS_MODES),
                   help=f"physics modes to run (default {','.join(PHYSICS_MODES)})")
    p.add_argument("--no-feasibility", action="store_true", help="skip the per-frame contact QP (required residual)")
    p.add_argument("--no-self-collision", action="store_true", help="skip the self-collision probe")
    p.add_argument("--out", type=Path, default=None, help="also write REPORT.json and REPORT.md here (a folder)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a markdown table")
    _balance_options(p)
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("render", help="render a motion to .mp4 or .gif, headless (EGL)")
    p.add_argument("motion", type=Path, help="a reference .npz or any clip file")
    p.add_argument("--out", type=Path, required=True, help="output .mp4 or .gif")
    p.add_argument("--mode", choices=MODES, default="balance",
                   help="balance (physics, default), pd, assist, or kinematic playback of the reference")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default 640x480)")
    p.add_argument("--fps", type=fps_arg, default=30.0, help="video frame rate (default 30)")
    p.add_argument("--ghost", choices=("beside", "over", "none"), default="beside",
                   help="draw the 26-point skeleton beside or over the humanoid")
    p.add_argument("--caption", default=None, help="caption text (default: emotion, PB and mode)")
    _balance_options(p)
    p.set_defaults(func=_render)


def _balance_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--search", action="store_true",
                   help="balance only: at each failure rewind and search corrections of the controller's targets, "
                        "and where that does not complete, try again with other controller settings "
                        "(emosim.sim.search; slower, offline)")
    balance_arg(p)


def balance_arg(p: argparse.ArgumentParser) -> None:
    """The repeatable --balance KEY=VALUE option: one BalanceConfig setting of the balance mode."""
    p.add_argument("--balance", action="append", default=None, metavar="KEY=VALUE",
                   help="balance only: one setting of the controller (a BalanceConfig field, e.g. --balance "
                        "com_margin_m=0.03 or --balance com_plan=false; repeatable)")


def _track_config(args: argparse.Namespace, mode: str, **changes):
    """The TrackConfig of a command: `mode`, plus the search when --search was given and the
    controller's settings of --balance."""
    from emosim.errors import ConfigError
    from emosim.sim import TrackConfig
    from emosim.sim.balance import BalanceConfig
    from emosim.sim.search import SearchConfig

    if args.search and mode != "balance":
        raise ConfigError(f"--search: corrections are searched over the balance controller; --mode is {mode!r}")
    settings = args.balance or []
    if settings and mode != "balance":
        raise ConfigError(f"--balance {args.balance[0]!r}: it sets the balance controller; --mode is {mode!r}")
    return TrackConfig(mode=mode, search=SearchConfig() if args.search else None,
                       balance=BalanceConfig.from_settings(settings), **changes)


def _caption(reference, clip, mode: str) -> str:
    """emotion | PB (x, y) | mode, from the clip labels and a 'pb=' tag in its source."""
    source = (clip.source if clip is not None else reference.source) or ""
    parts = []
    if clip is not None and clip.emotion:
        parts.append(clip.emotion + (f" {clip.behaviour}" if clip.behaviour else ""))
    match = re.search(r"pb=\(?([-0-9.eE]+),\s*([-0-9.eE]+)\)?", source)
    if match:
        parts.append(f"PB ({float(match.group(1)):.2f}, {float(match.group(2)):.2f})")
    parts.append(mode)
    return " | ".join(parts)


def _track(args: argparse.Namespace) -> int:
    from emosim.evaluate import rollout_summary
    from emosim.evaluate.report import clock_summary
    from emosim.sim import track

    reference, _ = load_reference(args.motion)
    roll = track(reference, _track_config(args, args.mode))
    if args.out is not None:
        roll.save(args.out)
    summary = {"motion": str(args.motion), **rollout_summary(roll, reference.n_frames), **clock_summary(roll),
               "physics_steps": roll.physics_steps,
               "steps_per_s": roll.physics_steps / max(roll.wall_time_s, 1e-9)}
    print(to_json(summary) if args.json else "\n".join(f"{k}: {v}" for k, v in summary.items()))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from emosim.errors import ConfigError
    from emosim.evaluate import ReportConfig, evaluate_reference, report_markdown, write_reports
    from emosim.progress import progress

    from emosim.sim import PHYSICS_MODES

    modes = tuple(m for m in args.modes.split(",") if m)
    bad = [m for m in modes if m not in PHYSICS_MODES]
    if bad:
        raise ConfigError(f"--modes {args.modes!r}: unknown {', '.join(bad)}; expected a comma list of {', '.join(PHYSICS_MODES)}")
    if args.search and "balance" not in modes:
        raise ConfigError(f"--search: corrections are searched over the balance controller; --modes is {args.modes!r}")
    if args.balance and "balance" not in modes:
        raise ConfigError(f"--balance {args.balance[0]!r}: it sets the balance controller; --modes is {args.modes!r}")
    config = ReportConfig(modes=modes, self_collision=not args.no_self_collision, feasibility=not args.no_feasibility)
    if args.search or args.balance:
        config = dataclasses.replace(config, track=_track_config(args, "balance"))
    reports = []
    for path in progress(args.motions, desc="evaluating", unit="motion"):
        reference, _ = load_reference(path)
        reports.append(evaluate_reference(reference, config, name=path.stem))
    if args.out is not None:
        write_reports(reports, args.out / "REPORT.json", args.out / "REPORT.md")
    print(to_json(reports) if args.json else report_markdown(reports), end="" if not args.json else "\n")
    return 0


def _render(args: argparse.Namespace) -> int:
    from emosim.render import CameraConfig, parse_size, render_video, select_gl_backend

    width, height = parse_size(args.size)
    select_gl_backend()  # before mujoco is imported: EGL, else OSMesa with a message
    from emosim.sim import model_and_spec, track

    reference, clip = load_reference(args.motion)
    model, spec = model_and_spec(reference)
    if args.mode == "kinematic":
        qpos = reference.qpos
    else:
        roll = track(reference, _track_config(args, args.mode, stop_on_fall=False), model=model, spec=spec)
        qpos = roll.qpos
    n = qpos.shape[0]
    skeleton = None if args.ghost == "none" else reference.target_positions_m[:n]
    offset = (0.0, 0.0, 0.0) if args.ghost == "over" else (0.0, -0.9, 0.0)
    caption = args.caption if args.caption is not None else _caption(reference, clip, args.mode)
    path = render_video(args.out, model, qpos, fps=reference.fps, out_fps=args.fps, width=width, height=height,
                        camera=CameraConfig(), skeleton=skeleton, ghost_offset_m=offset, captions=caption)
    print(path, file=sys.stdout)
    return 0
