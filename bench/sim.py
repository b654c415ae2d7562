"""Speed of tracking and rendering against bare MuJoCo loops, measured in the same run.

    python bench/sim.py [--seconds 10] [--size 640x480] [--frames 60] [--walk REF.npz]

Prints physics steps/s of emosim.sim.track_arrays (pd and assist) against a raw
mj_step loop on the same model and the same number of steps (goal >= 0.8x); the
balance controller's steps/s against raw mj_step on its motor model, its real-time
factor (goal >= 1x: a 10 s walk in <= 10 s) and the share of time in the QP solver,
on one core (BLAS threads pinned to 1), at 500 and 250 Hz control; and frames/s of
emosim.render.render_video (with mp4 encoding overlapped) against a bare
mujoco.Renderer loop at the same size (goal >= 0.9x).

The balance walk is a synthetic neutral walk retargeted with the fast settings (made
here, ~1 min), or --walk, a saved retarget.Reference.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

# bench/retarget.py is named like the package: keep this folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

os.environ.setdefault("MUJOCO_GL", "egl")
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core: the goal is per core
    os.environ.setdefault(_var, "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from emosim.humanoid import load_model  # noqa: E402
from emosim.render import CameraConfig, parse_size, render_video  # noqa: E402
from emosim.sim import TrackConfig, assist_model, track_arrays  # noqa: E402


def reference(model, seconds: float, fps: float = 120.0) -> np.ndarray:
    """Standing with a slow sway of every hinge: a reference that stays up in pd."""
    T = int(seconds * fps) + 1
    q = np.tile(model.qpos0, (T, 1))
    t = np.arange(T) / fps
    q[:, 7:] += 0.05 * np.sin(2 * np.pi * 0.5 * t)[:, None]
    return q


def raw_steps(model, n_steps: int, ctrl: np.ndarray) -> float:
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.ctrl[:] = ctrl
    start = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return n_steps / (time.perf_counter() - start)


def raw_render(model, qpos: np.ndarray, width: int, height: int) -> float:
    """A bare mujoco.Renderer loop with the same tracking free camera as emosim's default."""
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    cfg = CameraConfig()
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = cfg.distance_m, cfg.azimuth_deg, cfg.elevation_deg
    start = time.perf_counter()
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        cam.lookat[:] = data.xpos[1] + np.asarray(cfg.lookat_offset_m)
        renderer.update_scene(data, camera=cam)
        renderer.render()
    elapsed = time.perf_counter() - start
    renderer.close()
    return len(qpos) / elapsed


def balance_rows(walk_path: str | None, seconds: float) -> None:
    """The balance controller on a walk: steps/s against raw mj_step on its model, real-time factor, QP share."""
    from emosim.sim import track
    from emosim.sim.balance import BalanceConfig, balance_model
    from retarget import Reference, RetargetConfig, retarget

    if walk_path:
        ref = Reference.load(walk_path)
    else:
        import torch

        from emosim.data.synth import synth_clip

        torch.set_num_threads(1)
        ref = retarget(synth_clip("neutral", "walk", duration_s=seconds, fps=60.0), config=RetargetConfig.fast())
    motor = balance_model(ref.spec())
    print(f"\nbalance controller on a {ref.duration_s if hasattr(ref, 'duration_s') else (ref.n_frames - 1) / ref.fps:.1f} s "
          f"walk ({ref.n_frames} frames at {ref.fps:g} fps), one core")
    print(f"{'what':<28}{'steps/s':>12}{'ratio':>9}{'real time':>11}{'QP share':>10}")
    for hz in (500.0, 250.0):
        cfg = TrackConfig(mode="balance", stop_on_fall=False, balance=BalanceConfig(control_hz=hz))
        roll = track(ref, cfg)
        base = raw_steps(motor, roll.physics_steps, np.zeros(motor.nu))
        ours = roll.physics_steps / roll.wall_time_s
        qp = roll.qp_seconds
        print(f"{'raw mj_step (motor model)':<28}{base:>12.0f}{1.0:>9.2f}")
        print(f"{f'balance, {hz:.0f} Hz control':<28}{ours:>12.0f}{ours / base:>9.2f}{roll.realtime_factor:>10.2f}x"
              f"{qp / roll.wall_time_s:>10.2f}   ({roll.stop_reason}; goal >= 1x real time)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per physics run")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--frames", type=int, default=60, help="frames per render run")
    parser.add_argument("--walk", default=None, help="a retarget.Reference .npz for the balance rows")
    parser.add_argument("--walk-seconds", type=float, default=10.0, help="length of the synthetic walk made otherwise")
    args = parser.parse_args()

    model = load_model()
    q = reference(model, args.seconds)
    print(f"model nq={model.nq} nv={model.nv} nu={model.nu} timestep={model.opt.timestep} s, "
          f"{args.seconds:g} s simulated")
    print(f"{'what':<28}{'steps/s':>12}{'ratio':>9}")
    for mode in ("pd", "assist"):
        m = assist_model() if mode == "assist" else model
        ours_runs, base_runs = [], []
        for _ in range(3):  # alternate, best of 3: other load hits both alike
            roll = track_arrays(m, q, 120.0, config=TrackConfig(mode=mode, stop_on_fall=False))
            ours_runs.append(roll.physics_steps / roll.wall_time_s)
            base_runs.append(raw_steps(m, roll.physics_steps, q[0, 7:]))
        ours, base = max(ours_runs), max(base_runs)
        print(f"{'raw mj_step (' + mode + ' model)':<28}{base:>12.0f}{1.0:>9.2f}")
        print(f"{'emosim track ' + mode:<28}{ours:>12.0f}{ours / base:>9.2f}   (goal >= 0.80; {roll.stop_reason})")

    balance_rows(args.walk, args.walk_seconds)

    width, height = parse_size(args.size)
    frames = q[:: max(1, len(q) // args.frames)][: args.frames]
    base = raw_render(model, frames, width, height)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        render_video(os.path.join(tmp, "bench.mp4"), model, frames, fps=30.0, out_fps=30.0, width=width,
                     height=height, show_progress=False)
        ours = len(frames) / (time.perf_counter() - start)
    print(f"\n{'what (' + args.size + ')':<28}{'frames/s':>12}{'ratio':>9}")
    print(f"{'bare mujoco.Renderer':<28}{base:>12.1f}{1.0:>9.2f}")
    print(f"{'emosim render_video mp4':<28}{ours:>12.1f}{ours / base:>9.2f}   (goal >= 0.90)")


if __name__ == "__main__":
    main()
