"""Streaming Eq. 1: a Bayes filter over emotions, one posterior per frame.

The emotion is a hidden Markov chain: from one frame to the next it stays
with probability 1 - q and switches to each other emotion with q / (E - 1),
q = 1 - exp(-rate / fps) for a switching rate in switches per second. The
forward recursion

    alpha_t(s) ∝ P(x_t | s) sum_s' A(s', s) alpha_{t-1}(s')

needs a per-frame likelihood. Each frame the network runs over the sliding
window of the last `window` frames (from a zero hidden state, with the
recognition mix alpha) once per emotion centroid, in one batch
(`WindowPredictor`); the frame's
log-likelihood of emotion s is the mean Gaussian log-density
(`LikelihoodModel`) of the last `emission_frames` predictions of that
window, divided by the temperature. Taking the mean keeps each frame's
residual counted about once over the stream although it sits in
`emission_frames` consecutive windows, so a stream of n frames gathers
about the evidence a batch window of n frames does.

The temperature of the stream (`calibrate_stream`) is fitted on stitched
validation streams for what the filter's MAP is used for: to be right on
every frame except in the first `SWITCH_DEADLINE_S` after a change
(objective "switch", `switch_error`). Per-frame NLL (objective "nll", the
former default) picks a responsive filter that also follows the short
stretches of an unseen take where another emotion's PB predicts it better.

Unlike the PB-lag reading of `StreamingRecognizer` (one gradient step of
the PB per frame; the distance to the centroids as confidence), the
filter's output is a probability, and how fast it follows a change is set
by the switching rate, not by a learning rate.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Mapping, Sequence

import numpy as np

from emosim.constants import ROOT_JOINT, view_index
from emosim.data.clip import Clip
from emosim.data.skeleton import heading_angles
from emosim.errors import ConfigError, DataError
from emosim.geometry import rotation_z
from emosim.model.posterior import likelihood_of, log_prior
from emosim.model.recognize import FeatureWindow, stream_frames
from emosim.model.rnnpb import WindowPredictor
from emosim.model.trained import TrainedRNNPB

__all__ = ["FilterConfig", "FilterStep", "BayesFilter", "transition_matrix", "forward_step", "hmm_forward",
           "hmm_forward_many", "stream_log_likelihoods", "switch_error", "fit_stream_temperature", "fit_filter_temperature", "calibrate_stream",
           "validation_streams",
           "stitch", "SWITCH_DEADLINE_S", "STREAM_OBJECTIVES"]

#: Seconds after a change of emotion (and after the start of a stream) in
#: which the filter's MAP may still be wrong: the deadline of the switching
#: figure and the grace period of the "switch" objective.
SWITCH_DEADLINE_S = 1.5

#: What `fit_filter_temperature` minimises on validation streams: "switch"
#: (`switch_error`) or "nll" (the mean per-frame NLL of the true emotion).
STREAM_OBJECTIVES = ("switch", "nll")


@dataclasses.dataclass(frozen=True)
class FilterConfig:
    """Settings of the streaming Bayes filter.

    The defaults were picked on validation streams (Case 2, seed 0, every
    ordered pair of take-2 clips stitched; the temperature fitted for each
    setting by per-frame NLL): windows of 20 and 30 frames, 1, 3 and 10
    emission frames, rates 0.2-2 per second. The per-frame NLL was lowest
    at 30 frames, 1 emission frame and rate 1 (0.117 nats; 20 frames:
    0.120; 10 emission frames: 0.21), and every one of those settings at its
    fitted temperature (20-40) settled on the new emotion within 1.5 s on
    all 20 pairs. At the batch temperature (1.3) single noisy frames flip
    the MAP and 8 of 20 settled in time: the stream needs its own
    temperature. The temperature is now fitted by the "switch" objective
    (`fit_filter_temperature`), see there.

    Attributes:
        switch_rate_hz: expected emotion switches per second (the chain's rate).
        window: frames of the sliding window (None: the recognition `stream_window`).
        emission_frames: predictions at the end of the window whose mean
            log-density is the frame's log-likelihood (the rest warms the
            hidden state up).
        temperature: T dividing the log-likelihood (None: the likelihood
            model's `stream_temperature`, else its `temperature`).
    """

    switch_rate_hz: float = 1.0
    window: int | None = 30
    emission_frames: int = 1
    temperature: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.switch_rate_hz) and self.switch_rate_hz >= 0):
            raise ConfigError(f"switch_rate_hz={self.switch_rate_hz}: expected a rate >= 0 (switches per second)")
        if self.window is not None and self.window < 3:
            raise ConfigError(f"window={self.window}: expected at least 3 frames")
        if self.emission_frames < 1 or (self.window is not None and self.emission_frames > self.window - 1):
            raise ConfigError(f"emission_frames={self.emission_frames}: expected 1 to window - 1 predicted frames")
        if self.temperature is not None and not (np.isfinite(self.temperature) and self.temperature > 0):
            raise ConfigError(f"temperature={self.temperature}: expected a positive value")


def transition_matrix(n: int, switch_rate_hz: float, fps: float) -> np.ndarray:
    """(n, n) per-frame transition probabilities: stay 1 - q, each other emotion q / (n - 1)."""
    if n < 2:
        return np.ones((n, n))
    q = 1.0 - np.exp(-switch_rate_hz / fps)
    A = np.full((n, n), q / (n - 1))
    np.fill_diagonal(A, 1.0 - q)
    return A


def forward_step(log_post: np.ndarray, log_lik: np.ndarray, log_A: np.ndarray | None) -> np.ndarray:
    """One step of the forward recursion: log P(S_t | x_<=t) (E,), or (S, E) for S streams at once.

    Args:
        log_post: (..., E) log P(S_{t-1} | x_<t), or the log-prior at the first frame.
        log_lik: (..., E) log P(x_t | S_t).
        log_A: (E, E) log transition matrix; None at the first frame (the prior is P(S_0)).
    """
    if log_A is None:
        z = log_post + log_lik
    else:
        pred = log_post[..., :, None] + log_A
        top = pred.max(-2)
        z = top + np.log(np.exp(pred - top[..., None, :]).sum(-2)) + log_lik  # log P(S_t | x_<t) + log P(x_t | S_t)
    m = z.max(-1, keepdims=True)
    return z - (m + np.log(np.exp(z - m).sum(-1, keepdims=True)))


def hmm_forward(log_lik: np.ndarray, log_A: np.ndarray, log_prior_: np.ndarray) -> np.ndarray:
    """(N, E) log-posteriors of the forward recursion over N frames' (N, E) log-likelihoods, from P(S_0)."""
    return hmm_forward_many(np.asarray(log_lik)[None], log_A, log_prior_)[0]


def hmm_forward_many(log_lik: np.ndarray, log_A: np.ndarray, log_prior_: np.ndarray) -> np.ndarray:
    """`hmm_forward` of S streams of equal length at once: (S, N, E) log-likelihoods -> (S, N, E) log-posteriors."""
    ll = np.asarray(log_lik, dtype=np.float64)
    out = np.empty_like(ll)
    lp = np.broadcast_to(np.asarray(log_prior_, dtype=np.float64), (ll.shape[0], ll.shape[2]))
    for t in range(ll.shape[1]):
        lp = out[:, t] = forward_step(lp, ll[:, t], log_A if t else None)
    return out


def _graced(truth: np.ndarray, frames: int) -> np.ndarray:
    """(N,) mask of the frames counted by `switch_error`: not the first `frames` of the stream or after a change."""
    keep = np.ones(len(truth), bool)
    for start in [0, *(np.flatnonzero(truth[1:] != truth[:-1]) + 1)]:
        keep[start:start + frames] = False
    return keep


def switch_error(labels: Sequence[np.ndarray], truths: Sequence[np.ndarray], fps: float,
                 grace_s: float = SWITCH_DEADLINE_S) -> float:
    """Fraction of frames whose label is wrong, over the frames outside the grace periods of every stream.

    A grace period is the first `grace_s` of a stream and of each change of
    its true label: there the filter may still hold the old emotion. Every
    other frame must be right: a filter that flips to another emotion for a
    few frames, or takes longer than `grace_s` to follow a change, loses them.

    Args:
        labels: per stream, (N,) predicted label indices.
        truths: per stream, (N,) true label indices.
        fps: frame rate.
        grace_s: the grace period (s).
    """
    g = int(round(grace_s * fps))
    wrong = counted = 0
    for lab, y in zip(labels, truths):
        keep = _graced(np.asarray(y), g)
        wrong += int(np.sum((np.asarray(lab) != y) & keep))
        counted += int(keep.sum())
    if counted == 0:
        raise DataError(f"switch_error: no frame outside the {grace_s} s grace periods; the streams are too short")
    return wrong / counted


@dataclasses.dataclass(frozen=True)
class FilterStep:
    """One frame of the filter: index, posterior (E,), MAP emotion, frame log-likelihood (E,) (tempered, nats)."""

    frame: int
    posterior: np.ndarray
    emotion: str
    log_likelihood: np.ndarray


class BayesFilter:
    """The HMM forward recursion over emotions on a stream of frames.

    Args:
        model: a trained network with a likelihood model.
        config: filter settings.
        prior: the initial P(S) (None: uniform; a mapping, "joy:0.4,..." or an (E,) array).
    """

    def __init__(self, model: TrainedRNNPB, config: FilterConfig = FilterConfig(),
                 prior: Mapping[str, float] | np.ndarray | str | None = None):
        self.model, self.config = model, config
        self.likelihood = likelihood_of(model)
        rc = model.preset.recognition
        self.alpha = rc.alpha
        size = config.window or rc.stream_window
        if config.emission_frames > size - 1:
            raise ConfigError(f"emission_frames={config.emission_frames}: expected at most window - 1 = {size - 1}")
        self.temperature = config.temperature or self.likelihood.stream_temperature or self.likelihood.temperature
        names, cents = model.centroids()
        self.emotions = tuple(names)
        self._predict = WindowPredictor(model.net, cents, self.alpha)
        with np.errstate(divide="ignore"):
            self.log_A = np.log(transition_matrix(len(names), config.switch_rate_hz, model.encoder.fps))
        self._log_post = log_prior(prior, names, 1)[0]
        self._window = FeatureWindow(model, size)

    @property
    def posterior(self) -> np.ndarray:
        """(E,) current posterior."""
        return np.exp(self._log_post)

    def raw_log_likelihood(self, positions: np.ndarray) -> np.ndarray:
        """Add one frame (J, 3) to the window; its (E,) untempered log-likelihood (zeros before the window has 3 features)."""
        x = self._window.push(positions)
        if x is None:
            return np.zeros(len(self.emotions))
        k = min(self.config.emission_frames, len(x) - 1)
        y = self._predict(x, k)  # (k, E, D): predictions of the window's last k frames
        return self.likelihood.log_density(y - x[-k:, None]).mean(0)

    def push(self, positions: np.ndarray) -> FilterStep:
        """Add one frame (J, 3) metres at the model's rate; return the posterior after it."""
        ll = self.raw_log_likelihood(positions) / self.temperature
        self._log_post = forward_step(self._log_post, ll, self.log_A if self._window.frame > 0 else None)
        post = np.exp(self._log_post)
        return FilterStep(frame=self._window.frame, posterior=post, emotion=self.emotions[int(np.argmax(post))],
                          log_likelihood=ll)

    def run(self, clip: Clip) -> list[FilterStep]:
        """Push every frame of a clip (resampled to the model's view and rate)."""
        return [self.push(p) for p in stream_frames(self.model, clip)]


def stitch(first: Clip, second: Clip) -> tuple[Clip, int]:
    """One stream: `second` continued where `first` ends, and the index of second's first frame.

    `second` (resampled to first's rate) is turned about the vertical and
    moved so its first frame's root position and heading equal first's last
    frame's; its height is kept. The stream's emotion label is first's.
    """
    if first.view != second.view:
        raise DataError(f"stitch: a {first.view!r} clip and a {second.view!r} clip")
    b = second.resample(first.fps) if abs(second.fps - first.fps) > 1e-9 else second
    r = view_index(first.view, ROOT_JOINT[first.view])
    yaw = float(heading_angles(first.positions[-1:])[0] - heading_angles(b.positions[:1])[0])
    R = rotation_z(yaw)
    moved = (b.positions - b.positions[0, r]) @ R.T
    moved[..., 2] += b.positions[0, r, 2]
    moved[..., :2] += first.positions[-1, r, :2]
    pos = np.concatenate([first.positions, moved])
    return first.replace(positions=pos, source=f"stitch({first.name}, {second.name})"), first.n_frames


def stream_log_likelihoods(model: TrainedRNNPB, clip: Clip, config: FilterConfig = FilterConfig()) -> np.ndarray:
    """(N, E) untempered per-frame log-likelihoods of a whole stream (what `BayesFilter` divides by T)."""
    f = BayesFilter(model, config)
    return np.stack([f.raw_log_likelihood(p) for p in stream_frames(model, clip)])


def fit_stream_temperature(log_liks: Sequence[np.ndarray], truths: Sequence[np.ndarray], log_A: np.ndarray, fps: float,
                           objective: str = "switch", grace_s: float = SWITCH_DEADLINE_S,
                           bounds: tuple[float, float] = (1.0, 1e6)) -> float:
    """The temperature of per-frame log-likelihoods that fits the filter to labelled streams.

    * "switch" (default): on a grid of T (ratio 1.12 a step), the
      `switch_error` of the filter's MAP; the widest run of neighbouring T
      with the lowest error, and its centre on the log scale. A low T makes
      the MAP follow a short stretch where another emotion's PB predicts
      the frames better, a high T makes it late for a real change; both
      lose frames, and the centre of the range where neither happens keeps
      the most margin to both on unseen takes.
    * "nll": the T minimising the mean per-frame NLL of the true emotions.
      It rewards following a change within a few frames, and so picks the
      low end: on Case 2 it gave T 27-40 where T up to 300-1500 still had no
      validation errors, and short stretches of unseen takes flipped the MAP.
      Also what "switch" falls back to when no stream is longer than its
      grace periods (every frame within `grace_s` of a start or a change).

    Args:
        log_liks: per stream, (N, E) untempered per-frame log-likelihoods.
        truths: per stream, (N,) true emotion indices.
        log_A: (E, E) log transition matrix of the filter.
        fps: frame rate.
        objective: "switch" or "nll" (`STREAM_OBJECTIVES`).
        grace_s: the "switch" objective's grace period after each change.
        bounds: the search range.
    """
    from emosim.model.posterior import minimise_log_scale

    if objective not in STREAM_OBJECTIVES:
        raise ConfigError(f"objective={objective!r}: expected one of {', '.join(STREAM_OBJECTIVES)}")
    groups: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # streams by length, run as one batch
    for ll, y in zip(log_liks, truths, strict=True):
        ll, y = np.asarray(ll, dtype=np.float64), np.asarray(y, dtype=int)
        if ll.ndim != 2 or len(y) != len(ll):
            raise DataError(f"fit_stream_temperature: {len(y)} labels for a stream of shape {ll.shape}; expected (N, E)")
        groups.setdefault(len(ll), []).append((ll, y))
    if not groups:
        raise DataError("fit_stream_temperature: no validation streams")
    batches = [(np.stack([ll for ll, _ in g]), np.stack([y for _, y in g])) for g in groups.values()]
    E = batches[0][0].shape[2]
    flat = np.full(E, -math.log(E))

    def posteriors(t: float):
        return [(hmm_forward_many(ll / t, log_A, flat), y) for ll, y in batches]

    def nll(log_t: float) -> float:
        costs = [-np.take_along_axis(p, y[..., None], 2)[..., 0].ravel() for p, y in posteriors(math.exp(log_t))]
        return float(np.mean(np.concatenate(costs)))

    if objective == "switch" and not any(_graced(y, int(round(grace_s * fps))).any() for _, ys in batches for y in ys):
        objective = "nll"  # streams too short to hold a frame outside the grace periods: nothing to count
    if objective == "nll":
        return minimise_log_scale(nll, bounds)
    grid = np.exp(np.arange(math.log(bounds[0]), math.log(bounds[1]) + 1e-9, math.log(1.12)))
    ys = [y for _, yy in batches for y in yy]
    err = np.array([switch_error([lab for p, _ in posteriors(t) for lab in p.argmax(2)], ys, fps, grace_s)
                    for t in grid])
    best = err <= err.min() + 1e-12
    runs, start = [], None  # (length, first, last) of each run of best temperatures
    for i, b in enumerate([*best, False]):
        if b and start is None:
            start = i
        elif not b and start is not None:
            runs.append((i - start, start, i - 1))
            start = None
    _, lo, hi = max(runs, key=lambda r: (r[0], -r[1]))  # widest; ties: the lowest
    return float(math.sqrt(grid[lo] * grid[hi]))


def fit_filter_temperature(model: TrainedRNNPB, streams: Sequence[tuple[Clip, Sequence[str]]],
                           config: FilterConfig = FilterConfig(), bounds: tuple[float, float] = (1.0, 1e6),
                           objective: str = "switch", grace_s: float = SWITCH_DEADLINE_S) -> float:
    """The filter temperature fitted on validation streams (`fit_stream_temperature` on their log-likelihoods).

    Args:
        model: the network.
        streams: (stream clip, per-frame true emotion) pairs, e.g. stitched validation takes.
        config: the other filter settings (its temperature is ignored).
        bounds: the search range.
        objective: "switch" or "nll" (`STREAM_OBJECTIVES`).
        grace_s: the "switch" objective's grace period after each change.
    """
    names = model.emotion_names
    f = BayesFilter(model, config)
    lls, ys = [], []
    for clip, truth in streams:
        lls.append(stream_log_likelihoods(model, clip, config))
        if len(truth) != len(lls[-1]):
            raise DataError(f"fit_filter_temperature: {len(truth)} labels for a stream of {len(lls[-1])} frames")
        ys.append(np.array([names.index(t) for t in truth]))
    return fit_stream_temperature(lls, ys, f.log_A, model.encoder.fps, objective, grace_s, bounds)


def calibrate_stream(model: TrainedRNNPB, clips: Sequence[Clip], config: FilterConfig = FilterConfig(),
                     objective: str = "switch") -> TrainedRNNPB:
    """A copy of the model whose stream temperature is fitted on stitched validation streams.

    The clips are grouped by take; within each take, one clip per emotion
    (the first) and every ordered pair of them stitched (`stitch`): each
    stream holds one change of emotion, and the temperature
    (`fit_filter_temperature`, `objective`) is fitted over all of them.
    No take with two emotions: unchanged.
    """
    lik = likelihood_of(model)
    streams = validation_streams(model, clips)
    if not streams:
        return model
    t = fit_filter_temperature(model, streams, config, objective=objective)
    return dataclasses.replace(model, likelihood=lik.replace(stream_temperature=t))


def validation_streams(model: TrainedRNNPB, clips: Sequence[Clip]) -> list[tuple[Clip, list[str]]]:
    """Stitched streams of labelled clips, each with its per-frame truth at the model's rate.

    The clips are grouped by take; within each take, one clip per emotion the
    model knows (the first) and every ordered pair of them stitched (`stitch`).
    """
    takes: dict[int, dict[str, Clip]] = {}
    for c in clips:
        if c.emotion in model.emotion_names:
            takes.setdefault(int(c.take), {}).setdefault(c.emotion, c)
    fps = model.encoder.fps
    streams = []
    for firsts in takes.values():
        for a, b in itertools.permutations(firsts, 2):
            stream, seam = stitch(firsts[a], firsts[b])
            n = len(stream_frames(model, stream))
            cut = int(round(seam * fps / stream.fps))
            streams.append((stream, [a] * cut + [b] * (n - cut)))
    return streams
