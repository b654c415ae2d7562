"""`emosim retarget CLIP --out REF.npz`: retarget a clip onto the humanoid (whole-sequence solve)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from emosim.cli.argtypes import int_in
from emosim.jsonout import to_json

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `retarget` command."""
    p = sub.add_parser("retarget", help="retarget a clip (BVH, MVNX, Kinect CSV or .npz) onto the MuJoCo humanoid")
    p.add_argument("clip", type=Path, help="any clip file emosim.data.loaders.load_clip reads")
    p.add_argument("--out", required=True, type=Path, help="output reference .npz (its resolved config goes beside it as .json)")
    p.add_argument("--map", default=None, help="joint map: full, upper or a JSON file (default: by the clip's view)")
    p.add_argument("--calibrate", default="model", choices=("model", "none"),
                   help="scale the humanoid to the performer's bones (model, default) or keep it as is")
    p.add_argument("--iterations", type=int_in(1, 1_000_000), default=None, help="whole-sequence iterations (default: RetargetConfig)")
    p.add_argument("--fast", action="store_true", help="few iterations (preview quality)")
    p.add_argument("--json", action="store_true", help="print the quality figures as JSON")
    p.set_defaults(func=_retarget)


def _load_clip(path: Path):
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such clip file")
    try:
        from emosim.data.loaders import load_clip
    except ImportError:  # the loaders module is optional; .npz clips need only Clip
        from emosim.data.clip import Clip

        return Clip.load(path)
    return load_clip(path)


def _retarget(args: argparse.Namespace) -> int:
    import torch

    from emosim.io import atomic_write_json
    from retarget import RetargetConfig, evaluate, retarget

    torch.set_num_threads(1)
    clip = _load_clip(args.clip)
    config = RetargetConfig.fast() if args.fast else RetargetConfig()
    changes = {"joint_map": args.map, "calibrate": args.calibrate}
    if args.iterations is not None:
        changes["iterations"] = args.iterations
    config = config.replace(**changes)
    start = time.perf_counter()
    reference = retarget(clip, config=config)
    seconds = time.perf_counter() - start
    reference.save(args.out)
    figures = evaluate(reference)
    figures["frames_per_s"] = clip.n_frames / seconds
    figures["seconds"] = seconds
    figures["clip"] = str(args.clip)
    figures["out"] = str(args.out)
    atomic_write_json(args.out.with_suffix(".json"), {"config": reference.config, "figures": figures})
    if args.json:
        print(to_json(figures))
    else:
        print(f"{args.out}: {figures['frames']} frames, keypoint error mean {figures['mean_error_mm']:.1f} mm "
              f"(max {figures['max_error_mm']:.1f}), jitter {figures['jitter_rad_s2_mean']:.1f} rad/s^2, "
              f"foot skate {figures['foot_skate_mps_mean']:.3f} m/s, penetration (max) {figures['penetration_mm_max']:.1f} mm, "
              f"{figures['frames_per_s']:.0f} frames/s")
    return 0
