"""Eq. 1 streaming speed: the Bayes filter's posterior per frame as a multiple of real time.

A Case 2 size network (9-joint Kinect view at 30 Hz, H = 100, PB = 2, five
emotions) with a fitted likelihood model; 600 frames of a stitched stream
are pushed one at a time. Reported for each filter window: wall time per
frame and the real-time factor (stream seconds / wall seconds; the goal is
>= 30x). Beside it, in the same run and round-robin: the paper's PB-lag
`StreamingRecognizer` (one PB gradient step per frame over its 60-frame
window), the baseline the filter replaces, and the ensemble filter
(`EnsembleFilter`) of five such networks at the default window: its cost
is about five members' filters. The factors are ratios of time
measured on the same load, so they mean something on a busy machine; the
milliseconds alone do not. The factor by CPU time (this process's CPU
seconds per frame) is what the filter costs when it has a core to itself.

    python bench/posterior.py [--threads N] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch


def _model(seed: int = 0):
    """An untrained Case 2 size network with its noise model fitted (speed does not depend on training)."""
    from emosim.constants import EMOTIONS
    from emosim.data.synth import synth_kinect_clip
    from emosim.model.config import fast
    from emosim.model.train import train

    clips = [synth_kinect_clip(e, "stand", take=0) for e in EMOTIONS]
    return train(clips, fast().with_(epochs=0, seed=seed), view="upper").model, clips


def _per_frame(make, frames: np.ndarray, warm: int) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) per pushed frame after `warm` frames filled the window."""
    streamer = make()
    for f in frames[:warm]:
        streamer.push(f)
    t0, c0 = time.perf_counter(), time.process_time()
    for f in frames[warm:]:
        streamer.push(f)
    n = max(1, len(frames) - warm)
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="round-robin repeats, best kept")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from emosim.model.bayes_filter import BayesFilter, FilterConfig
    from emosim.model.ensemble import EnsembleFilter
    from emosim.model.recognize import StreamingRecognizer

    model, clips = _model()
    frames = np.concatenate([c.positions for c in clips])[:600]
    fps = model.encoder.fps
    makers = {f"bayes filter, window {w}": (lambda w=w: BayesFilter(model, FilterConfig(window=w))) for w in (20, 30, 60)}
    makers["PB lag (StreamingRecognizer), window 60"] = lambda: StreamingRecognizer(model)
    members = [model] + [_model(seed)[0] for seed in range(1, 5)]
    makers["ensemble filter, 5 networks, window 30"] = lambda: EnsembleFilter(members, FilterConfig(window=30))
    best = {k: (float("inf"), float("inf")) for k in makers}
    for _ in range(args.repeats):
        for name, make in makers.items():
            wall, cpu = _per_frame(make, frames, 60)
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    base = best["PB lag (StreamingRecognizer), window 60"][0]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}; {len(frames)} frames at {fps:g} Hz, "
          f"{len(model.emotion_names)} emotions; load average {load:.1f} on {os.cpu_count()} cores")
    for name, (wall, cpu) in best.items():
        print(f"  {name:42s} {1000 * wall:7.3f} ms/frame  {1.0 / wall / fps:6.1f}x real time "
              f"({1.0 / cpu / fps:6.1f}x by CPU time)  x{base / wall:5.2f} the PB lag's speed")


if __name__ == "__main__":
    main()
