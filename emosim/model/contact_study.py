"""Does generated motion keep its feet? Plausibility of retargeted generated clips, contact path on and off.

For one trained network: every trained PB and every midpoint is generated
(`generate`, `foot_lock` on: the feet locked to the network's contact
channels; off: the network's joints alone, the retargeter detecting stance),
retargeted to the humanoid and scored with the reference part of the
plausibility report (no physics tracking): foot skate, floating feet, centre
of mass over the support polygon, inverse-dynamics root residual, penetration;
with the lock on, also how far a locked foot rises over the network's own
swing (`swing_overshoot_cm`, before retargeting).
The figures of issue 13's "Done when":

    emosim experiment contacts --model out/walk.pt --out walk_plaus.json [--points trained,midpoints]
        [--foot-lock on,off] [--seconds 4] [--fps 60] [--sources] [--threads 1]

`--sources` adds the synthetic source clip of each trained emotion (subject s2,
take 0: Case 1's first training take) for comparison.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from emosim.errors import ConfigError
from emosim.io import atomic_write_json
from emosim.model.footlock import swing_overshoot_m
from emosim.model.generate import generate, pb_targets
from emosim.model.trained import TrainedRNNPB

__all__ = ["KEYS", "OVERSHOOT", "plausibility_study", "summarise"]

#: reference metrics kept per clip (emosim.evaluate.evaluate_reference, "reference" part)
KEYS = ("foot_skate_cm_s_mean", "floating_frac", "floating_mm_mean", "com_over_support_frac",
        "root_residual_force_bw_mean", "root_residual_force_bw_max", "required_residual_bw_mean", "penetration_mm_mean")
#: kept per clip of the "on" run besides KEYS: how far a locked foot point rises over the network's own swing
#: (`emosim.model.footlock.swing_overshoot_m`, cm; the skeleton before retargeting)
OVERSHOOT = "swing_overshoot_cm"


def _score(clip, retarget_config) -> dict:
    from retarget import retarget

    from emosim.evaluate import ReportConfig, evaluate_reference

    t0 = time.time()
    ref = retarget(clip, config=retarget_config)
    rep = evaluate_reference(ref, ReportConfig(modes=(), self_collision=False))["reference"]
    return {**{k: float(rep[k]) for k in KEYS if k in rep}, "seconds_to_score": round(time.time() - t0, 1)}


def summarise(rows: dict[str, dict]) -> dict:
    """Per group ("trained", "midpoints", "sources"): mean and max of each metric over its clips."""
    out = {}
    for group in ("trained", "midpoints", "sources"):
        sel = [r for r in rows.values() if r["group"] == group]
        if not sel:
            continue
        out[group] = {"n": len(sel), **{f"{k}:{agg.__name__}": float(agg([r[k] for r in sel]))
                                        for k in (*KEYS, OVERSHOOT) if all(k in r for r in sel) for agg in (np.mean, np.max)}}
    return out


def plausibility_study(model: TrainedRNNPB, points: Sequence[str] = ("trained", "midpoints"),
                       foot_lock: Sequence[bool] = (True, False), seconds: float = 4.0, fps: float = 60.0,
                       sources: bool = False, retarget_config=None, out: str | os.PathLike | None = None,
                       progress: bool = False) -> dict:
    """Retarget and score each generated clip; `out` (json) is rewritten atomically after every clip.

    Returns:
        {"behaviour", "seconds", "fps", "runs": {"on"|"off": {"clips": {name: {group, metrics...}},
         "summary": summarise(clips)}}, "sources": {...} (when asked)}
    """
    from retarget import RetargetConfig

    if not points or any(p not in ("trained", "midpoints") for p in points):
        raise ConfigError(f"points={list(points)}: expected trained and/or midpoints")
    if model.behaviour not in ("walk", "stand") and sources:
        raise ConfigError(f"sources: the network's behaviour {model.behaviour!r} has no synthetic source (walk, stand)")
    rcfg = retarget_config or RetargetConfig()
    report: dict = {"behaviour": model.behaviour, "seconds": seconds, "fps": fps, "runs": {}}

    def save():
        if out is not None:
            atomic_write_json(Path(out), report)

    targets = [t for p in points for t in pb_targets(model, p)]
    for lock in foot_lock:
        run = report["runs"].setdefault("on" if lock else "off", {"clips": {}})
        for name, pb in targets:
            clip = generate(model, pb, seconds, out_fps=fps, foot_lock=lock)
            run["clips"][name] = {"group": "midpoints" if "+" in name else "trained", **_score(clip, rcfg)}
            if lock and clip.contacts is not None:
                free = generate(model, pb, seconds, out_fps=fps, foot_lock=False)
                run["clips"][name][OVERSHOOT] = 100.0 * swing_overshoot_m(clip.positions, free.positions, clip.contacts,
                                                                         model.encoder.contact_floor_m)
            run["summary"] = summarise(run["clips"])
            if progress:
                r = run["clips"][name]
                print(f"{model.behaviour} lock={'on' if lock else 'off'} {name:14s} skate {r['foot_skate_cm_s_mean']:.2f} cm/s "
                      f"floating {r['floating_frac']:.3f} root {r['root_residual_force_bw_mean']:.3f} BW "
                      f"({r['seconds_to_score']:.0f} s)", flush=True)
            save()
    if sources:
        from emosim.data.synth import synth_clip

        run = report.setdefault("sources", {"clips": {}})
        for name, _ in pb_targets(model, "trained"):
            src = synth_clip(name, model.behaviour, subject="s2", take=0, duration_s=seconds, fps=fps)
            run["clips"][name] = {"group": "sources", **_score(src, rcfg)}
            run["summary"] = summarise(run["clips"])
            save()
    save()
    return report


def run_cli(args) -> dict:
    """`emosim experiment contacts` (emosim/cli/experiment_cmd.py): score, write --out, print the summaries."""
    import json

    from emosim.model.checkpoint import load_checkpoint

    locks = []
    for v in args.foot_lock.split(","):
        if v not in ("on", "off"):
            raise ConfigError(f"--foot-lock {args.foot_lock!r}: expected on, off or on,off")
        locks.append(v == "on")
    if not args.model.is_file():
        raise ConfigError(f"--model {args.model}: no such checkpoint file")
    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    model, _ = load_checkpoint(args.model)
    rep = plausibility_study(model, points=tuple(args.points.split(",")), foot_lock=tuple(locks), seconds=args.seconds,
                             fps=args.fps, sources=args.sources, out=args.out, progress=True)
    summary = {k: r["summary"] for k, r in rep["runs"].items()}
    if "sources" in rep:
        summary["sources"] = rep["sources"]["summary"]
    print(json.dumps(summary, indent=1))
    return summary
