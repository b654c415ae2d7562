"""Eq. 1 of the paper: the emotion posterior P(S|A,E) ∝ P(S) P(A|S) from the trained RNNPB.

The likelihood P(A|S=s) is how well the network predicts the observed
sequence A when it runs with emotion s's PB, under the Gaussian noise model
of `emosim.model.likelihood` (per-feature residual variances fitted on the
training sequences, a temperature fitted on validation takes). The forward
pass is recognition's: the last `window` frames, closed-loop mix `alpha`,
pieces of `horizon` frames (`RecognitionConfig`), so the likelihood and the
PB fit of `recognize` score a sequence the same way.

Where in PB space emotion s is evaluated (`LikelihoodModel.pb_mode`):

* "centroid": at the mean of s's trained PBs;
* "region": at the best of the points of s's region, the largest ball
  around its centroid inside its Voronoi cell (radius half the distance to
  the nearest other centroid): centroid, and rings at 1/3, 2/3 and 3/3 of
  the radius (`region_points`). A profile likelihood: an unseen take whose
  PB sits off the centroid is not penalised for it.

The prior P(S) is uniform, given (`emosim.model.context.as_distribution`:
"joy:0.4,..." or a mapping), or read from a context (a `ContextTable` or
any callable label -> distribution). The posterior is exactly
prior x likelihood renormalised (`bayes`), in log space.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import numpy as np
import torch

from emosim.data.clip import Clip
from emosim.errors import ConfigError, DataError, ModelError, ShapeError
from emosim.model.context import as_distribution
from emosim.model.likelihood import PB_MODES, LikelihoodModel
from emosim.model.rnnpb import rho_from_pb
from emosim.model.trained import TrainedRNNPB
from emosim.model.windows import chunk_windows, clip_windows, fit_noise

__all__ = ["EmotionPosterior", "bayes", "log_bayes", "emotion_posterior", "sequence_log_likelihood", "region_points",
           "feature_log_likelihood", "fit_noise", "fit_temperature", "minimise_log_scale", "calibrate", "log_prior",
           "likelihood_of", "TEMPERATURE_BOUNDS"]

#: Search range of the fitted temperature. Below 1 would sharpen the
#: independent-frames likelihood, which is already overconfident.
TEMPERATURE_BOUNDS: tuple[float, float] = (1.0, 1e8)

#: Sequences x frames per forward pass (bounds the scratch memory: ~1 kB per entry).
_BATCH_FRAMES = 65536


def likelihood_of(model: TrainedRNNPB) -> LikelihoodModel:
    """The model's fitted noise model; ModelError (how to fix it) when the checkpoint has none."""
    if model.likelihood is None:
        raise ModelError("this network has no likelihood model (checkpoints written before Eq. 1 existed); "
                         "retrain it with 'emosim train', which fits one")
    if model.likelihood.noise_var.size != model.encoder.dim:
        raise ModelError(f"likelihood model over {model.likelihood.noise_var.size} features; "
                         f"the network has {model.encoder.dim}")
    return model.likelihood


def log_bayes(log_likelihood: np.ndarray, log_prior_: np.ndarray) -> np.ndarray:
    """Log-posterior (M, E) = log prior + log likelihood - log evidence (-inf where the prior is 0).

    Args:
        log_likelihood: (M, E) log P(A|S), nats.
        log_prior_: (E,) or (M, E) log P(S).
    """
    ll = np.atleast_2d(np.asarray(log_likelihood, dtype=np.float64))
    lp = np.broadcast_to(np.asarray(log_prior_, dtype=np.float64), ll.shape)
    z = ll + lp
    top = np.max(z, axis=1, keepdims=True)
    if not np.all(np.isfinite(top)):
        raise ModelError("posterior: every emotion has zero prior or likelihood for some sequence")
    return z - (top + np.log(np.exp(z - top).sum(1, keepdims=True)))


def bayes(log_likelihood: np.ndarray, log_prior_: np.ndarray) -> np.ndarray:
    """Posterior (M, E) = prior x likelihood / evidence, from (M, E) log-likelihoods and (E,) or (M, E) log-priors.

    Computed in log space (`log_bayes`), so likelihoods of thousands of nats
    do not underflow; a zero prior gives a zero posterior.
    """
    return np.exp(log_bayes(log_likelihood, log_prior_))


def log_prior(prior: Mapping[str, float] | np.ndarray | str | None, emotions: Sequence[str], n: int) -> np.ndarray:
    """(n, E) log-prior: one distribution for all n sequences, or an (n, E) array of per-sequence priors."""
    E = len(emotions)
    if isinstance(prior, np.ndarray) and prior.ndim == 2:
        if prior.shape != (n, E):
            raise ShapeError("prior", f"({n}, {E})", prior.shape)
        p = np.stack([as_distribution(row, emotions) for row in prior])
    else:
        p = np.broadcast_to(as_distribution(prior, emotions), (n, E))
    with np.errstate(divide="ignore"):
        return np.log(p)


def region_points(model: TrainedRNNPB, rings: Sequence[int] = (6, 12, 18), seed: int = 0
                  ) -> tuple[list[str], np.ndarray]:
    """(emotions, (E, K, P) PB points): each emotion's centroid first, then points of its region.

    The region is the largest ball around the centroid inside its Voronoi
    cell (radius: half the distance to the nearest other centroid). For two
    PB units the points are rings at 1/3, 2/3 and 3/3 of the radius with
    `rings` points each (K = 1 + sum(rings)); for other sizes, as many points
    drawn uniformly in the ball (seeded). Points are kept inside (0, 1).
    """
    names, cents = model.centroids()
    E, P = cents.shape
    if E < 2:
        return names, cents[:, None, :]
    d = np.linalg.norm(cents[:, None] - cents[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    radius = 0.5 * d.min(1)
    n = int(sum(rings))
    if P == 2:
        offs = [np.zeros((1, 2))]
        for k, count in enumerate(rings):
            ang = 2 * np.pi * (np.arange(count) + 0.5 * (k % 2)) / count
            offs.append((k + 1) / len(rings) * np.stack([np.cos(ang), np.sin(ang)], 1))
        unit = np.concatenate(offs)
    else:
        rng = np.random.default_rng(seed)
        v = rng.normal(size=(n, P))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        unit = np.concatenate([np.zeros((1, P)), v * rng.uniform(size=(n, 1)) ** (1.0 / P)])
    pts = cents[:, None, :] + radius[:, None, None] * unit[None]
    return names, np.clip(pts, 1e-4, 1 - 1e-4)


def _log_density_sums(model: TrainedRNNPB, lik: LikelihoodModel, x: torch.Tensor, mask: torch.Tensor,
                      rho: torch.Tensor) -> np.ndarray:
    """(B,) untempered log-likelihood of each window column x[:, b] run with rho[b] (pieces of `horizon`)."""
    cfg = model.preset.recognition
    xc, mc, n = chunk_windows(x, mask, cfg.horizon)
    r = rho.to(model.net.dtype).repeat_interleave(n, 0)
    y = model.net.predict(xc, r, cfg.alpha)
    ld = lik.log_density(y - xc[1:].double().numpy())  # (steps, B * n)
    return (ld * mc.double().numpy()).sum(0).reshape(-1, n).sum(1)


def _feature_sums(model: TrainedRNNPB, lik: LikelihoodModel, x: torch.Tensor, mask: torch.Tensor,
                  rho: torch.Tensor) -> np.ndarray:
    """(B, 3, D): per feature, the log-density, the residual in noise std and the frame count, summed over the window."""
    cfg = model.preset.recognition
    xc, mc, n = chunk_windows(x, mask, cfg.horizon)
    r = rho.to(model.net.dtype).repeat_interleave(n, 0)
    z = (model.net.predict(xc, r, cfg.alpha) - xc[1:].double().numpy()) / np.sqrt(lik.noise_var)  # (steps, B * n, D)
    m = mc.double().numpy()[..., None]
    ld = -0.5 * (z * z + np.log(2 * np.pi * lik.noise_var))
    sums = np.stack([(ld * m).sum(0), (z * m).sum(0), np.broadcast_to(m.sum(0), z.shape[1:])], 1)  # (B * n, 3, D)
    return sums.reshape(-1, n, *sums.shape[1:]).sum(1)


def _per_clip_and_pb(model: TrainedRNNPB, clips: Sequence[Clip], pbs: np.ndarray, lik: LikelihoodModel,
                     sums) -> np.ndarray:
    """(M, K, ...) of `sums(model, lik, x, mask, rho)` over every clip's recognition window and candidate PB."""
    pbs = np.atleast_2d(np.asarray(pbs, dtype=np.float64))
    if pbs.shape[1] != model.net.pb_size:
        raise ShapeError("candidate PBs", f"(K, {model.net.pb_size})", pbs.shape)
    xw, mw = clip_windows(model, clips)
    L, M, D = xw.shape
    K = len(pbs)
    rho = torch.from_numpy(rho_from_pb(pbs))
    per = max(1, _BATCH_FRAMES // max(L * K, 1))  # clips per pass
    parts = []
    for m0 in range(0, M, per):
        m1 = min(M, m0 + per)
        xx = xw[:, m0:m1].repeat_interleave(K, 1)  # column (m - m0) * K + k
        mm = mw[:, m0:m1].repeat_interleave(K, 1)
        got = sums(model, lik, xx, mm, rho.repeat(m1 - m0, 1))
        parts.append(got.reshape(m1 - m0, K, *got.shape[1:]))
    return np.concatenate(parts)


def sequence_log_likelihood(model: TrainedRNNPB, clips: Sequence[Clip], pbs: np.ndarray,
                            likelihood: LikelihoodModel | None = None) -> np.ndarray:
    """Untempered log-likelihood (M, K) of each clip under each candidate PB (K, P): sum_t sum_d log N (nats).

    Args:
        model: a trained network with a likelihood model.
        clips: M observed sequences (resampled to the model's rate and view).
        pbs: K PB points in (0, 1)^P.
        likelihood: the noise model (default the model's).
    """
    return _per_clip_and_pb(model, clips, pbs, likelihood or likelihood_of(model), _log_density_sums)


def feature_log_likelihood(model: TrainedRNNPB, clips: Sequence[Clip], pbs: np.ndarray,
                           likelihood: LikelihoodModel | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`sequence_log_likelihood` feature by feature, and the mean residual it comes from.

    Returns:
        (M, K, D) untempered log-likelihood of each feature (summed over the
        window's N frames; its sum over D is `sequence_log_likelihood`),
        (M, K, D) the mean residual over those frames in noise std (a constant
        offset of the prediction, e.g. a posture the PB holds and the take
        does not, costs N mean^2 / 2 of the feature's log-likelihood), and
        (M,) N, the frames counted.
    """
    s = _per_clip_and_pb(model, clips, pbs, likelihood or likelihood_of(model), _feature_sums)
    n = s[:, :, 2]
    return s[:, :, 0], s[:, :, 1] / np.maximum(n, 1.0), n[:, 0, 0]


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionPosterior:
    """Eq. 1 for M sequences over E emotions.

    Attributes:
        emotions: the E emotions (columns), in the model's order.
        log_likelihood: (M, E) tempered log P(A|S=s) (nats): what Bayes' rule multiplies.
        raw_log_likelihood: (M, E) untempered Gaussian log-likelihood (log_likelihood x temperature).
        log_prior: (M, E) log P(S).
        posterior: (M, E) P(S|A), rows summing to 1.
        pb: (M, E, P) the PB each emotion's likelihood was taken at (its centroid, or its region's best).
        temperature: T used.
        pb_mode: "centroid" or "region".
    """

    emotions: tuple[str, ...]
    log_likelihood: np.ndarray
    raw_log_likelihood: np.ndarray
    log_prior: np.ndarray
    posterior: np.ndarray
    pb: np.ndarray
    temperature: float
    pb_mode: str

    @property
    def log_posterior(self) -> np.ndarray:
        """(M, E) log P(S|A), exact where the posterior itself underflows to 0."""
        return log_bayes(self.log_likelihood, self.log_prior)

    @property
    def labels(self) -> list[str]:
        """The MAP emotion of each sequence."""
        return [self.emotions[i] for i in np.argmax(self.posterior, axis=1)]

    @property
    def confidence(self) -> np.ndarray:
        """(M,) posterior probability of the MAP emotion."""
        return self.posterior.max(1)

    def accuracy(self, truth: Sequence[str]) -> float:
        """Fraction of MAP labels equal to `truth`."""
        truth = list(truth)
        if len(truth) != len(self.posterior):
            raise DataError(f"accuracy: {len(truth)} true labels for {len(self.posterior)} sequences")
        return float(np.mean([a == b for a, b in zip(self.labels, truth)])) if truth else float("nan")

    def truth_index(self, truth: Sequence[str]) -> np.ndarray:
        """(M,) column of each true label; DataError for a label the model was not trained on."""
        bad = [t for t in truth if t not in self.emotions]
        if bad:
            raise DataError(f"true emotion {bad[0]!r} is not one the model knows ({', '.join(self.emotions)})")
        return np.array([self.emotions.index(t) for t in truth], dtype=int)

    def row(self, i: int) -> dict:
        """Sequence i as plain data: MAP label, posterior and log-likelihood by emotion."""
        return {"label_map": self.labels[i],
                "posterior": {e: float(p) for e, p in zip(self.emotions, self.posterior[i])},
                "log_likelihood": {e: float(v) for e, v in zip(self.emotions, self.log_likelihood[i])}}

    def with_prior(self, log_prior_: np.ndarray) -> "EmotionPosterior":
        """The same likelihoods under another (E,) or (M, E) log-prior."""
        lp = np.broadcast_to(np.asarray(log_prior_, dtype=np.float64), self.log_likelihood.shape).copy()
        return dataclasses.replace(self, log_prior=lp, posterior=bayes(self.log_likelihood, lp))


def emotion_posterior(model: TrainedRNNPB, clips: Sequence[Clip],
                      prior: Mapping[str, float] | np.ndarray | str | None = None,
                      pb_mode: str | None = None, likelihood: LikelihoodModel | None = None) -> EmotionPosterior:
    """Eq. 1 for each clip: P(S|A) ∝ P(S) P(A|S) over the model's emotions.

    Args:
        model: a trained network (with the likelihood model `train` fits).
        clips: observed sequences.
        prior: None (uniform), {emotion: p} / "joy:0.4,..." (unlisted share
            the rest), an (E,) array, or an (M, E) array of per-clip priors.
        pb_mode: "centroid" or "region" (default: the likelihood model's).
        likelihood: the noise model (default the model's).
    """
    lik = likelihood or likelihood_of(model)
    mode = pb_mode or lik.pb_mode
    if mode not in PB_MODES:
        raise ConfigError(f"unknown pb_mode {mode!r}; expected one of {', '.join(PB_MODES)}")
    if mode == "region":
        names, pts = region_points(model)
    else:
        names, cents = model.centroids()
        pts = cents[:, None]
    E, K, P = pts.shape
    raw_all = sequence_log_likelihood(model, clips, pts.reshape(E * K, P), lik).reshape(len(clips), E, K)
    best = raw_all.argmax(2)
    raw = np.take_along_axis(raw_all, best[:, :, None], 2)[:, :, 0]
    ll = raw / lik.temperature
    lp = log_prior(prior, names, len(clips))
    return EmotionPosterior(emotions=tuple(names), log_likelihood=ll, raw_log_likelihood=raw, log_prior=lp,
                            posterior=bayes(ll, lp), pb=pts[np.arange(E)[None, :], best], temperature=lik.temperature,
                            pb_mode=mode)


def fit_temperature(raw_log_likelihood: np.ndarray, truth: np.ndarray, log_prior_: np.ndarray | None = None,
                    bounds: tuple[float, float] = TEMPERATURE_BOUNDS) -> float:
    """The T in `bounds` minimising the mean negative log posterior of the true labels.

    Args:
        raw_log_likelihood: (M, E) untempered log-likelihoods (or any scores
            whose softmax is a posterior, e.g. minus PB distances).
        truth: (M,) true columns.
        log_prior_: (E,) or (M, E) log-prior (default uniform).
        bounds: (lowest, highest) T. When every validation sequence is
            already right with near-certainty the optimum is the lower bound.
    """
    ll = np.atleast_2d(np.asarray(raw_log_likelihood, dtype=np.float64))
    y = np.asarray(truth, dtype=int)
    if ll.shape[0] != y.shape[0] or ll.shape[0] == 0:
        raise DataError(f"fit_temperature: {ll.shape[0]} sequences for {y.shape[0]} labels")
    lp = np.zeros_like(ll) if log_prior_ is None else np.broadcast_to(log_prior_, ll.shape)

    def nll(log_t: float) -> float:
        p = bayes(ll / math.exp(log_t), lp)
        return float(-np.mean(np.log(np.maximum(p[np.arange(len(y)), y], 1e-300))))

    return minimise_log_scale(nll, bounds)


def minimise_log_scale(cost, bounds: tuple[float, float]) -> float:
    """The T in `bounds` minimising cost(log T): a coarse grid, then a bounded search around its best point.

    The grid finds the basin (the cost can have flat shelves where a bounded
    search stalls); on a shelf the lowest T wins (argmin takes the first).
    """
    from scipy.optimize import minimize_scalar

    lo, hi = math.log(bounds[0]), math.log(bounds[1])
    grid = np.linspace(lo, hi, 81)
    values = [cost(g) for g in grid]
    k = int(np.argmin(values))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-4})
    best = float(res.x) if res.fun < values[k] - 1e-12 else float(grid[k])
    return float(min(max(math.exp(best), bounds[0]), bounds[1]))


def calibrate(model: TrainedRNNPB, clips: Sequence[Clip], prior: Mapping[str, float] | np.ndarray | str | None = None,
              pb_mode: str | None = None) -> TrainedRNNPB:
    """A copy of the model whose likelihood temperature is fitted on labelled validation clips.

    The clips must not be the ones the figures are measured on (test takes).
    `pb_mode` also changes where emotions are evaluated (default: unchanged).
    """
    lik = likelihood_of(model)
    if pb_mode is not None:
        lik = lik.replace(pb_mode=pb_mode)
    post = emotion_posterior(model, clips, prior, likelihood=lik.replace(temperature=1.0))
    truth = post.truth_index([c.emotion for c in clips])
    t = fit_temperature(post.raw_log_likelihood, truth, post.log_prior)
    return dataclasses.replace(model, likelihood=lik.replace(temperature=t, n_validation=len(clips)))
