"""The sequences the RNNPB runs on: clips -> one padded batch -> recognition windows -> pieces of `horizon` frames.

Learning (`emosim.model.train`), recognition (`emosim.model.recognize`) and
the likelihood of Eq. 1 (`emosim.model.posterior`) cut their sequences the
same way, here; `fit_noise` fits the likelihood's noise model on the training
windows at the end of learning.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from emosim.data.clip import Clip
from emosim.errors import DataError
from emosim.model.encoding import Encoder
from emosim.model.likelihood import VAR_FLOOR, LikelihoodModel
from emosim.model.trained import TrainedRNNPB

__all__ = ["prepare_batch", "last_window", "chunk_windows", "clip_windows", "fit_noise"]


def prepare_batch(encoder: Encoder, clips: Sequence[Clip], dtype: torch.dtype = torch.float32
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Encode clips into one time-major batch.

    Returns:
        x (T_max, B, D), mask (T_max - 1, B) of valid prediction steps (shorter
        clips are padded with their last frame and masked), lengths (B,).
    """
    feats = [encoder.encode(c) for c in clips]
    lengths = torch.tensor([len(f) for f in feats])
    if int(lengths.min()) < 2:
        raise DataError("every training clip needs at least 2 frames at the model rate")
    T = int(lengths.max())
    x = np.zeros((T, len(feats), encoder.dim))
    mask = np.zeros((T - 1, len(feats)))
    for b, f in enumerate(feats):
        x[: len(f), b] = f
        x[len(f):, b] = f[-1]
        mask[: len(f) - 1, b] = 1.0
    return torch.from_numpy(x).to(dtype), torch.from_numpy(mask).to(dtype), lengths


def last_window(x: torch.Tensor, mask: torch.Tensor, lengths: torch.Tensor, window: int, burn_in: int
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Right-aligned last (window + burn_in) frames of each sequence, with a mask of the last `window` steps."""
    T, B, D = x.shape
    L = min(int(lengths.max()), window + burn_in)
    xs = x.new_zeros((L, B, D))
    ms = x.new_zeros((L - 1, B))
    for b in range(B):
        n = int(lengths[b])
        take = min(n, L)
        xs[L - take:, b] = x[n - take:n, b]
        xs[: L - take, b] = x[n - take, b]  # pad at the front with the first frame, masked out
        steps = min(take - 1, window)
        ms[L - 1 - steps:, b] = 1.0
    return xs, ms


def chunk_windows(x: torch.Tensor, mask: torch.Tensor, horizon: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Cut (L, B, D) windows into pieces of `horizon` predicted frames: (horizon+1, B*n, D), mask, n.

    Piece c of sequence b is column b * n + c; the pieces overlap by one frame
    (the last target of one piece is the first input of the next).
    """
    L, B, D = x.shape
    if horizon <= 0 or horizon >= L - 1:
        return x, mask, 1
    starts = list(range(0, L - 1 - horizon + 1, horizon))
    n = len(starts)
    xs = torch.stack([x[s:s + horizon + 1] for s in starts], 2).reshape(horizon + 1, B * n, D)
    ms = torch.stack([mask[s:s + horizon] for s in starts], 2).reshape(horizon, B * n)
    return xs, ms, n


def clip_windows(model: TrainedRNNPB, clips: Sequence[Clip]) -> tuple[torch.Tensor, torch.Tensor]:
    """Recognition windows of the clips: x (L, M, D) and the mask (L-1, M) of counted steps."""
    if not clips:
        raise DataError("likelihood: no clips given")
    cfg = model.preset.recognition
    x, _, lengths = prepare_batch(model.encoder, clips, model.net.dtype)
    return last_window(x, None, lengths, cfg.window, cfg.burn_in)


def fit_noise(model: TrainedRNNPB, clips: Sequence[Clip], pb_mode: str = "centroid") -> LikelihoodModel:
    """The per-feature residual variance of the training sequences, each run with its own trained PB.

    Args:
        model: the trained network.
        clips: its training sequences, in training order (row i of `model.rho` is clip i's PB).
        pb_mode: stored in the result.
    Returns:
        A LikelihoodModel with temperature 1 (not yet calibrated).
    """
    if len(clips) != len(model.emotions):
        raise DataError(f"fit_noise: {len(clips)} clips for {len(model.emotions)} trained PBs; "
                        "expected the training sequences in training order")
    xw, mw = clip_windows(model, clips)
    cfg = model.preset.recognition
    xc, mc, n = chunk_windows(xw, mw, cfg.horizon)
    y = model.net.predict(xc, model.rho.to(model.net.dtype).repeat_interleave(n, 0), cfg.alpha)
    r = y - xc[1:].double().numpy()
    m = mc.double().numpy()[:, :, None]
    count = float(m.sum())
    if count < 1:
        raise DataError("fit_noise: the training windows have no predicted frames")
    var = np.maximum((r * r * m).sum((0, 1)) / count, VAR_FLOOR)
    return LikelihoodModel(noise_var=var, pb_mode=pb_mode, n_frames=int(count))
