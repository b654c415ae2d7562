"""RNNPB speed: hand-written BPTT vs a plain torch nn.RNN + autograd version of the same model.

Case 1 size: 10 sequences x 600 frames x 78-D (79 features), H = 100, PB = 2.
Both compute the summed one-step prediction cost and the gradients of every
weight and of the PB values (teacher forcing); epochs/s are measured in the
same run (round-robin, best of R), so the ratio is meaningful even on a loaded
machine. A last line, the matmul floor, times only the matrix products one
teacher-forced epoch needs (float32 BLAS in the fastest layouts found, the
recurrent steps in a compiled loop, nothing element-wise): it bounds the
ratio any float32 BLAS implementation of this model's BPTT can reach here.
Also: the streaming recogniser's per-frame update (60-frame window, 30 Hz
Kinect view).

    python bench/rnnpb.py [--threads N] [--repeats R]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def _time_interleaved(fns: dict, repeats: int) -> dict[str, float]:
    """Best-of-`repeats` seconds per function, run round-robin: on a shared, loaded machine
    every candidate then sees the same load pattern, so the ratios stay meaningful."""
    for fn in fns.values():
        fn()  # warm-up
    best = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def bench_training(T: int, B: int, D: int, H: int, P: int, repeats: int) -> dict[str, float]:
    from emosim.model.rnnpb import RNNPB

    g = torch.Generator().manual_seed(0)
    fns = {}
    for dtype in (torch.float32, torch.float64):
        net = RNNPB(D, H, P, seed=0, dtype=dtype)
        x = torch.randn(T, B, D, generator=g).to(dtype)
        rho = torch.randn(B, P, generator=g, dtype=torch.float64).to(dtype)
        name = str(dtype)[6:]
        fns[f"ours_{name}"] = lambda net=net, x=x, rho=rho: net.loss_and_grads(x, rho, 0.0, loss="sum")
        fns[f"ours_closed_loop_{name}"] = lambda net=net, x=x, rho=rho: net.loss_and_grads(x, rho, 0.5, loss="sum")

    # Baseline: nn.RNN over [x_t, pb] + Linear, autograd through everything.
    rnn = torch.nn.RNN(D + P, H, nonlinearity="tanh", batch_first=False)
    lin = torch.nn.Linear(H, D)
    xb = torch.randn(T, B, D, generator=g)
    rho_b = torch.randn(B, P, generator=g).requires_grad_(True)

    def baseline():
        for p in list(rnn.parameters()) + list(lin.parameters()):
            p.grad = None
        rho_b.grad = None
        pb = torch.sigmoid(rho_b).unsqueeze(0).expand(T - 1, B, P)
        hs, _ = rnn(torch.cat([xb[:-1], pb], dim=2))
        loss = 0.5 * ((lin(hs) - xb[1:]) ** 2).sum()
        loss.backward()

    fns["torch_nn_rnn_autograd_float32"] = baseline

    # Floor: only the matrix products one teacher-forced epoch needs, each in the fastest layout found
    # (6 large ones by torch, as ours: input projection, outputs, e W_out and the 3 weight gradients;
    # plus 2 (T-1) recurrent (B, H) x (H, H) steps in a compiled loop), no element-wise work: no BPTT
    # of this model that uses float32 BLAS can be faster than this on this machine.
    N = (T - 1) * B
    A_nd, A_nh = torch.randn(N, D, generator=g), torch.randn(N, H, generator=g)
    W_hd, W_dh = torch.randn(H, D, generator=g), torch.randn(D, H, generator=g)
    o_nh, o_nd = torch.empty(N, H), torch.empty(N, D)
    try:
        import numba

        @numba.njit
        def steps(h, W, o, n):
            for _ in range(n):
                np.dot(h, W, o)
    except ImportError:  # numpy's per-call overhead then makes the floor a little too high
        def steps(h, W, o, n):
            for _ in range(n):
                np.dot(h, W, out=o)
    rng = np.random.default_rng(0)
    h, W_hh = rng.standard_normal((B, H), dtype=np.float32), rng.standard_normal((H, H), dtype=np.float32)
    o = np.empty((B, H), dtype=np.float32)

    def floor():
        torch.mm(A_nd, W_hd.T, out=o_nh), torch.mm(A_nh, W_dh.T, out=o_nd), torch.mm(A_nd, W_dh, out=o_nh)
        A_nd.T @ A_nh, A_nh.T @ A_nh, A_nh.T @ A_nd
        steps(h, W_hh, o, 2 * (T - 1))

    fns["matmul_floor_float32"] = floor
    return {k: 1.0 / v for k, v in _time_interleaved(fns, repeats).items()}


def bench_streaming(window: int, n_frames: int) -> float:
    from emosim.constants import EMOTIONS
    from emosim.data.synth import synth_kinect_clip
    from emosim.model.config import fast
    from emosim.model.encoding import Encoder
    from emosim.model.recognize import StreamingRecognizer
    from emosim.model.rnnpb import RNNPB
    from emosim.model.trained import TrainedRNNPB

    preset = fast().with_(stream_window=window)
    clips = [synth_kinect_clip(e, "stand", take=0) for e in EMOTIONS]
    enc = Encoder.fit(clips)
    net = RNNPB(enc.dim, 100, 2, seed=0)
    model = TrainedRNNPB(net=net, encoder=enc, preset=preset, rho=torch.randn(5, 2, dtype=torch.float64),
                         emotions=list(EMOTIONS), takes=[0] * 5, subjects=["s2"] * 5, behaviour="stand")
    sr = StreamingRecognizer(model)
    frames = np.concatenate([c.positions for c in clips])[:n_frames]
    for f in frames[:window]:  # fill the window first
        sr.push(f)
    t0 = time.perf_counter()
    for f in frames[window:]:
        sr.push(f)
    return (time.perf_counter() - t0) / max(1, len(frames) - window)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    T, B, D, H, P = 600, 10, 79, 100, 2
    res = bench_training(T, B, D, H, P, args.repeats)
    base = res["torch_nn_rnn_autograd_float32"]
    print(f"training epoch (cost + all gradients), {B} seq x {T} frames x {D}-D, H={H}, PB={P}:")
    for k, v in res.items():
        print(f"  {k:34s} {v:8.2f} epochs/s   x{v / base:5.2f} vs nn.RNN+autograd")
    per = bench_streaming(window=60, n_frames=600)
    print(f"streaming recognition (9-joint view, 60-frame window, alpha=1): {1000 * per:.3f} ms/frame "
          f"= {1.0 / per / 30.0:.1f}x real time at 30 Hz (goal: < 1 ms)")


if __name__ == "__main__":
    main()
