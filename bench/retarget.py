"""Bench: our whole-sequence retargeter vs a per-frame mink IK baseline, on the same humanoid.

Both retarget the same calibrated targets onto the same (scaled) model with the
same joint map weights; the baseline runs mink's differential IK frame by frame
(FrameTask per keypoint site, a weak PostureTask, ConfigurationLimit, daqp),
warm-started from the previous frame and iterated to convergence. Prints, for a
synthetic walk and a Bandai walk (when ../shared/data is there): frames/s, mean
and max keypoint error, jitter (mean |hinge acceleration|, rad/s^2), stance foot
skate and floor penetration, and the ratios ours/baseline measured in this run.
Both run single-threaded on the CPU (torch / OMP threads = 1).

    python bench/retarget.py [--seconds 5] [--bandai PATH.bvh] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
# This file is named like the package it measures: keep its own folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from emosim.constants import FOOT_INDICES, HUMANOID_JOINTS, NUM_JOINTS  # noqa: E402
from emosim.data.clip import Clip  # noqa: E402
from emosim.data.synth import synth_clip  # noqa: E402
from retarget import RetargetConfig, joint_jitter, load_joint_map, retarget  # noqa: E402
from emosim.contact import skate_mps  # noqa: E402
from retarget.solve import sole_points  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BANDAI = REPO.parent / "shared" / "data" / "bandai-namco-1" / "data" / "dataset-1_walk_normal_001.bvh"


def mink_per_frame(model: mujoco.MjModel, targets_m: np.ndarray, sites: tuple[str, ...], weights: tuple[float, ...],
                   max_iters: int = 20, tol_m: float = 1e-4, posture_cost: float = 1e-2) -> tuple[np.ndarray, float]:
    """Per-frame mink IK. Returns qpos (T, nq) and wall seconds.

    Each frame starts from the previous frame's solution and iterates mink's QP step
    (dt = 1) until the largest keypoint moves less than `tol_m` or `max_iters` is hit.
    """
    import mink

    config = mink.Configuration(model)
    w = np.asarray(weights, dtype=np.float64)
    w = w / w.max()
    tasks = [mink.FrameTask(s, "site", position_cost=float(c), orientation_cost=0.0, lm_damping=1e-3)
             for s, c in zip(sites, w)]
    posture = mink.PostureTask(model, cost=posture_cost)
    posture.set_target(model.qpos0)
    limits = [mink.ConfigurationLimit(model)]
    site_ids = [model.site(s).id for s in sites]
    T = targets_m.shape[0]
    qpos = np.zeros((T, model.nq))
    q = model.qpos0.copy()
    # Start the first frame at the clip's pelvis so IK does not walk there from the origin.
    q[0:3] = targets_m[0, list(sites).index("kp_pelvis")]
    config.update(q)
    t0 = time.perf_counter()
    for t in range(T):
        for task, target in zip(tasks, targets_m[t]):
            task.set_target(mink.SE3.from_translation(target))
        prev = config.data.site_xpos[site_ids].copy()
        for _ in range(max_iters):
            vel = mink.solve_ik(config, tasks + [posture], 1.0, "daqp", damping=1e-3, limits=limits)
            config.integrate_inplace(vel, 1.0)
            now = config.data.site_xpos[site_ids]
            if np.abs(now - prev).max() < tol_m:
                break
            prev = now.copy()
        qpos[t] = config.q
    return qpos, time.perf_counter() - t0


def _figures(model: mujoco.MjModel, qpos: np.ndarray, targets_m: np.ndarray, contacts: np.ndarray, fps: float,
             seconds: float) -> dict:
    """The same figures for any qpos track, measured the same way (FK through MuJoCo).

    foot_skate_mps_mean: emosim.contact.skate_mps of the Foot / Toe keypoints over consecutive
    frames in which the clip has that point in stance; penetration_mm_max: deepest sole point.
    """
    from emosim.humanoid import keypoint_site_ids

    data = mujoco.MjData(model)
    kp = keypoint_site_ids(model)
    soles = sole_points(model)
    T = qpos.shape[0]
    sites = np.zeros((T, NUM_JOINTS, 3))
    sole_z = np.zeros(T)
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        sites[t] = data.site_xpos[kp]
        sole_z[t] = min((data.xpos[b] + data.xmat[b].reshape(3, 3) @ p)[2] for b, p in soles)
    err = np.linalg.norm(sites - targets_m, axis=-1)
    return {
        "frames": T,
        "frames_per_s": T / seconds,
        "mean_error_mm": float(err.mean() * 1000),
        "max_error_mm": float(err.max() * 1000),
        "jitter_rad_s2_mean": joint_jitter(qpos[:, 7:7 + len(HUMANOID_JOINTS)], fps),
        "foot_skate_mps_mean": skate_mps(sites[:, list(FOOT_INDICES)], contacts, fps),
        "penetration_mm_max": float(max(0.0, -sole_z.min()) * 1000),
    }


def bench_clip(clip: Clip, config: RetargetConfig) -> dict:
    """Ours vs mink on one clip; returns both figure sets and the ratios."""
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    ref = retarget(clip, config=config)
    ours_s = time.perf_counter() - t0
    model = ref.model()
    ours = _figures(model, ref.qpos, ref.target_positions_m, ref.contacts, clip.fps, ours_s)
    jmap = load_joint_map("full")
    qpos_b, base_s = mink_per_frame(model, ref.target_positions_m, jmap.sites, jmap.weights)
    base = _figures(model, qpos_b, ref.target_positions_m, ref.contacts, clip.fps, base_s)
    ratios = {
        "speedup": ours["frames_per_s"] / base["frames_per_s"],
        "mean_error_ratio": ours["mean_error_mm"] / base["mean_error_mm"],
        "jitter_ratio": ours["jitter_rad_s2_mean"] / max(base["jitter_rad_s2_mean"], 1e-12),
    }
    return {"clip": clip.source, "frames": clip.n_frames, "fps": clip.fps, "ours": ours, "mink": base, "ratios": ratios}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of the synthetic walk")
    parser.add_argument("--bandai", type=Path, default=BANDAI, help="a Bandai walk BVH")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    config = RetargetConfig()
    clips = [synth_clip("neutral", "walk", duration_s=args.seconds)]
    if args.bandai.is_file():
        from emosim.data.loaders import load_clip

        clips.append(load_clip(args.bandai))
    else:
        print(f"(no Bandai clip at {args.bandai}; synthetic only)", file=sys.stderr)
    results = []
    for clip in clips:
        res = bench_clip(clip, config)
        results.append(res)
        o, b, r = res["ours"], res["mink"], res["ratios"]
        print(f"{Path(res['clip']).name or 'synth'}: {res['frames']} frames @ {res['fps']:.0f} fps")
        for name, f in (("ours", o), ("mink", b)):
            print(f"  {name:5s} {f['frames_per_s']:8.1f} frames/s  error mean {f['mean_error_mm']:6.2f} mm  "
                  f"max {f['max_error_mm']:6.1f} mm  jitter {f['jitter_rad_s2_mean']:8.1f} rad/s^2  "
                  f"skate {f['foot_skate_mps_mean']:.3f} m/s  penetration (max) {f['penetration_mm_max']:.1f} mm")
        print(f"  ratios: speed x{r['speedup']:.1f}, error x{r['mean_error_ratio']:.2f}, jitter x{r['jitter_ratio']:.2f}")
    if args.json is not None:
        from emosim.io import atomic_write_json

        atomic_write_json(args.json, {"config": config.to_dict(), "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
