"""Recognition mode: weights frozen, only the PB is fitted to what is observed.

The paper's rule, over the last a frames of the observation:

    rho_i <- rho_i + gamma sum_{t=T-a}^{T} delta_i(t)       (delta = -dC/drho)

iterated until the PB update (max-abs change of sigmoid(rho)) stays below a
threshold for `patience` consecutive iterations (the paper: 0.1, 100), or
`max_iterations`. The emotion is the nearest per-emotion centroid of the
trained PBs.

`recognize` fits many sequences at once (one batch, one PB row each).
`StreamingRecognizer` takes one frame at a time (30 Hz Kinect rate), keeps a
sliding window of the last a frames, and makes `stream_iterations` PB updates
per frame from the previous PB, so its PB trajectory lags behind a change of
emotion -- the lag the paper reads as confidence.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Sequence

import numpy as np
import torch

from emosim.data.clip import Clip
from emosim.errors import DataError, ShapeError
from emosim.model.config import RecognitionConfig
from emosim.model.rnnpb import SinglePBGradient, pb_from_rho, rho_from_pb
from emosim.model.trained import TrainedRNNPB
from emosim.model.windows import chunk_windows, last_window, prepare_batch

__all__ = ["Recognition", "recognize", "StreamStep", "StreamingRecognizer", "FeatureWindow", "stream_frames",
           "distance_table"]


@dataclasses.dataclass
class Recognition:
    """Result of batch recognition of M sequences.

    Attributes:
        pb: (M, P) recognised PBs.
        rho: (M, P) their internal values.
        labels: M nearest emotions.
        distances: (M, E) distance of each PB to each emotion centroid (order `emotions`).
        emotions: E trained emotions (columns of `distances`).
        confidence: (M,) 1 - d_nearest / d_second.
        iterations: (M,) iterations until the stop rule held (or max_iterations).
        converged: (M,) whether the stop rule held.
        trajectory: (iters, M, P) PB after each iteration, if recorded.
    """

    pb: np.ndarray
    rho: np.ndarray
    labels: list[str]
    distances: np.ndarray
    emotions: list[str]
    confidence: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    trajectory: np.ndarray | None = None

    def accuracy(self, truth: Sequence[str]) -> float:
        """Fraction of labels equal to `truth`."""
        truth = list(truth)
        if len(truth) != len(self.labels):
            raise DataError(f"accuracy: {len(truth)} true labels for {len(self.labels)} recognised sequences")
        return float(np.mean([a == b for a, b in zip(self.labels, truth)])) if truth else float("nan")


def _pb_grad(model: TrainedRNNPB, x: torch.Tensor, mask: torch.Tensor, rho: torch.Tensor,
             cfg: RecognitionConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(dC/drho (B, P), cost per sequence (B,)) of the recognition error, pieces summed per sequence."""
    net = model.net
    xc, mc, n = chunk_windows(x, mask, cfg.horizon)
    B = x.shape[1]
    r = rho.to(net.dtype).repeat_interleave(n, 0)
    _, _, drho, per = net.loss_and_grads(xc, r, cfg.alpha, loss=model.preset.train.loss, mask=mc, weights=False)
    return drho.reshape(B, n, -1).sum(1).to(torch.float64), per.reshape(B, n).sum(1)


def _best_start(model: TrainedRNNPB, x: torch.Tensor, mask: torch.Tensor, cfg: RecognitionConfig) -> torch.Tensor:
    """Per sequence, the centroid rho whose recognition error on the window is lowest."""
    _, cand = model.centroid_rho()
    E, B = cand.shape[0], x.shape[1]
    xx = x.repeat(1, E, 1)  # (L, E*B, D), candidate-major
    mm = mask.repeat(1, E)
    rr = cand.repeat_interleave(B, 0)
    _, per = _pb_grad(model, xx, mm, rr, cfg)
    best = per.reshape(E, B).argmin(0)
    return cand[best].clone()


def recognize(model: TrainedRNNPB, clips: Sequence[Clip], config: RecognitionConfig | None = None, *,
              record: bool = False, progress: bool = False) -> Recognition:
    """Fit one PB per clip with the weights frozen (batch recognition mode).

    Args:
        model: a trained network.
        clips: sequences to recognise (the model's view; resampled to its rate).
        config: recognition settings (default: the model's preset).
        record: keep the PB trajectory over iterations.
        progress: tqdm bar on stderr.
    """
    if not clips:
        raise DataError("recognize: no clips given")
    cfg = config or model.preset.recognition
    net, enc = model.net, model.encoder
    x, _, lengths = prepare_batch(enc, clips, net.dtype)
    xw, mw = last_window(x, None, lengths, cfg.window, cfg.burn_in)
    B = xw.shape[1]
    if cfg.init == "best":
        rho = _best_start(model, xw, mw, cfg)
    else:
        rho = torch.from_numpy(rho_from_pb(model.pb.mean(0))).reshape(1, -1).repeat(B, 1)
    rho = rho.to(torch.float64)
    quiet = torch.zeros(B, dtype=torch.long)
    done = torch.zeros(B, dtype=torch.bool)
    iters = torch.zeros(B, dtype=torch.long)
    traj = []
    it = range(cfg.max_iterations)
    if progress:
        from emosim.progress import progress as bar

        it = bar(it, desc="recognize", total=cfg.max_iterations, unit="iter")
    for _ in it:
        drho, _ = _pb_grad(model, xw, mw, rho, cfg)
        new = rho - cfg.gamma * drho  # rho += gamma * sum_t delta
        change = (pb_from_rho(new) - pb_from_rho(rho)).abs().amax(1)
        active = ~done
        rho = torch.where(active[:, None], new, rho)
        iters += active.long()
        quiet = torch.where(change < cfg.threshold, quiet + 1, torch.zeros_like(quiet))
        done |= quiet >= cfg.patience
        if record:
            traj.append(pb_from_rho(rho).numpy().copy())
        if bool(done.all()):
            break
    pb = pb_from_rho(rho).numpy()
    labels, dist, conf = model.classify(pb)
    return Recognition(pb=pb, rho=rho.numpy(), labels=labels, distances=dist, emotions=model.emotion_names,
                       confidence=conf, iterations=iters.numpy(), converged=done.numpy(),
                       trajectory=np.stack(traj) if record else None)


def distance_table(model: TrainedRNNPB, rec: Recognition, truth: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """The paper's Table 2: mean distance between trained and recognised PBs.

    Entry [i, j] is the mean over recognised sequences whose true emotion is
    emotions[j] of the distance between their PB and the trained centroid of
    emotions[i] (rows: training emotion, columns: recognised emotion).
    """
    names = model.emotion_names
    table = np.full((len(names), len(names)), np.nan)
    truth = list(truth)
    for j, e in enumerate(names):
        sel = [k for k, t in enumerate(truth) if t == e]
        if sel:
            table[:, j] = rec.distances[sel].mean(0)
    return names, table


def stream_frames(model: TrainedRNNPB, clip: Clip) -> np.ndarray:
    """(T, J, 3) frames of a clip in the model's view and rate, as a stream feeds them."""
    c = clip.upper() if model.encoder.view == "upper" and clip.view == "full" else clip
    c = c.resample(model.encoder.fps) if abs(c.fps - model.encoder.fps) > 1e-6 else c
    return c.positions


class FeatureWindow:
    """The sliding window of normalised features a stream feeds to the network.

    A frame's feature needs the next frame (its velocity), so the window
    lags one frame behind the stream; "offset" root features are measured
    from the stream's first frame.

    Args:
        model: the trained network (its encoder).
        size: frames kept.
    """

    def __init__(self, model: TrainedRNNPB, size: int):
        self.encoder = model.encoder
        self.joints = 26 if self.encoder.view == "full" else 9
        self._positions: collections.deque = collections.deque(maxlen=2)
        self._first: np.ndarray | None = None
        self.features: collections.deque = collections.deque(maxlen=int(size))
        self.frame = -1

    def push(self, positions: np.ndarray) -> np.ndarray | None:
        """Add one frame (J, 3) metres; the window (L, D) once it holds 3 features or more, else None."""
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != (self.joints, 3):
            raise ShapeError("streamed frame", f"({self.joints}, 3)", pos.shape)
        self.frame += 1
        self._positions.append(pos)
        if self._first is None:
            self._first = pos
        if len(self._positions) == 2:
            self.features.append(self.encoder.encode_streamed(self._first, *self._positions))
        return np.stack(self.features) if len(self.features) >= 3 else None


@dataclasses.dataclass(frozen=True)
class StreamStep:
    """One streaming update: frame index, PB (P,), nearest emotion, confidence, distances (E,)."""

    frame: int
    pb: np.ndarray
    emotion: str | None
    confidence: float
    distances: np.ndarray


class StreamingRecognizer:
    """Frame-by-frame recognition over a sliding window of the last `stream_window` frames.

    Each frame the PB makes `stream_iterations` steps of the recognition rule
    on the window (whole window counted, from a zero hidden state), starting
    from where it was: the PB follows the observation with a lag.

    Args:
        model: a trained network.
        config: recognition settings (window, gamma, stream_iterations).
        rho0: starting internal PB value (P,); default: the centroid of trained PBs.
    """

    def __init__(self, model: TrainedRNNPB, config: RecognitionConfig | None = None,
                 rho0: np.ndarray | None = None):
        self.model = model
        self.config = cfg = config or model.preset.recognition
        self.loss = model.preset.train.loss
        if rho0 is None:
            rho0 = rho_from_pb(model.pb.mean(0))
        self._window = FeatureWindow(model, cfg.stream_window)
        self._centroids = model.centroids()  # fixed while streaming
        self._grad = SinglePBGradient(model.net, cfg.alpha, self.loss)
        self._rho = np.asarray(rho0, dtype=np.float64).reshape(-1).copy()
        self.trajectory: list[np.ndarray] = []

    @property
    def rho(self) -> np.ndarray:
        """Current internal PB value (P,)."""
        return self._rho.copy()

    def push(self, positions: np.ndarray) -> StreamStep:
        """Add one frame (J, 3) metres at the model's rate; update the PB; return the current estimate."""
        x = self._window.push(positions)
        if x is not None:
            h = self.config.horizon if 0 < self.config.horizon < len(x) - 1 else len(x) - 1
            for _ in range(self.config.stream_iterations):
                drho = sum(self._grad(x[s:s + h + 1], self._rho)[1] for s in range(0, len(x) - h, h))
                self._rho = self._rho - self.config.gamma * drho  # rho += gamma * sum_t delta
        pb = 1.0 / (1.0 + np.exp(-self._rho))
        self.trajectory.append(pb)
        labels, dist, conf = self.model.classify(pb[None], self._centroids)
        return StreamStep(frame=self._window.frame, pb=pb, emotion=labels[0], confidence=float(conf[0]), distances=dist[0])

    def run(self, clip: Clip) -> list[StreamStep]:
        """Push every frame of a clip (resampled to the model's rate)."""
        return [self.push(p) for p in stream_frames(self.model, clip)]
