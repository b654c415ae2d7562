"""Does a posterior mean what it says? Calibration scores of (M, E) posteriors against true labels.

* accuracy: MAP label right;
* ECE (expected calibration error): the MAP confidences binned into
  `bins` equal-width bins over [0, 1]; sum over bins of
  (bin count / M) |accuracy in bin - mean confidence in bin|;
* Brier score: mean over sequences of sum_s (p_s - [s = truth])^2 (0 best, 2 worst);
* NLL: mean of -log p_truth (nats; probabilities floored at 1e-12 so one
  certain mistake counts 27.6, not infinity).

`distance_softmax` is the baseline posterior a PB-nearest recogniser could
report: softmax(-d_s / tau) of the recognised PB's distances d_s to the
emotion centroids, tau fitted like the temperature (on validation takes).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.errors import DataError
from emosim.model.posterior import bayes, fit_temperature

__all__ = ["Calibration", "calibration", "reliability", "distance_softmax", "fit_distance_scale", "PROB_FLOOR"]

PROB_FLOOR = 1e-12


def _check(posterior: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.atleast_2d(np.asarray(posterior, dtype=np.float64))
    y = np.asarray(truth, dtype=int).reshape(-1)
    if p.shape[0] != y.shape[0] or p.shape[0] == 0:
        raise DataError(f"calibration: {p.shape[0]} posteriors for {y.shape[0]} labels")
    if y.min() < 0 or y.max() >= p.shape[1]:
        raise DataError(f"calibration: labels outside 0..{p.shape[1] - 1}")
    return p, y


def reliability(posterior: np.ndarray, truth: np.ndarray, bins: int = 10) -> list[dict]:
    """Per confidence bin: lower / upper edge, count, mean MAP confidence, accuracy (None in an empty bin)."""
    p, y = _check(posterior, truth)
    conf = p.max(1)
    right = p.argmax(1) == y
    edges = np.linspace(0.0, 1.0, bins + 1)
    # floor(conf * bins), not a search on `edges`: linspace's 0.6 is 0.6000000000000001, which would put a
    # confidence of exactly 0.6 in the bin below; confidence 1 goes in the last bin
    idx = np.clip(np.floor(conf * bins + 1e-9).astype(int), 0, bins - 1)
    out = []
    for b in range(bins):
        sel = idx == b
        n = int(sel.sum())
        out.append({"lower": float(edges[b]), "upper": float(edges[b + 1]), "count": n,
                    "confidence": float(conf[sel].mean()) if n else None,
                    "accuracy": float(right[sel].mean()) if n else None})
    return out


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Scores of one set of posteriors (see the module docstring); `bins` is `reliability`'s output."""

    n: int
    accuracy: float
    ece: float
    brier: float
    nll: float
    mean_confidence: float
    bins: tuple[dict, ...]

    def to_dict(self) -> dict:
        """Plain data (the bins as a list)."""
        d = dataclasses.asdict(self)
        d["bins"] = list(self.bins)
        return d


def calibration(posterior: np.ndarray, truth: np.ndarray, bins: int = 10) -> Calibration:
    """Accuracy, ECE over `bins` bins, Brier score and NLL of (M, E) posteriors for (M,) true columns."""
    p, y = _check(posterior, truth)
    rel = reliability(p, y, bins)
    n = len(y)
    ece = sum(b["count"] / n * abs(b["accuracy"] - b["confidence"]) for b in rel if b["count"])
    onehot = np.eye(p.shape[1])[y]
    return Calibration(n=n, accuracy=float(np.mean(p.argmax(1) == y)), ece=float(ece),
                       brier=float(np.mean(((p - onehot) ** 2).sum(1))),
                       nll=float(np.mean(-np.log(np.maximum(p[np.arange(n), y], PROB_FLOOR)))),
                       mean_confidence=float(p.max(1).mean()), bins=tuple(rel))


def distance_softmax(distances: np.ndarray, tau: float) -> np.ndarray:
    """(M, E) softmax(-d / tau) of PB distances (M, E) to the emotion centroids."""
    d = np.atleast_2d(np.asarray(distances, dtype=np.float64))
    return bayes(-d / float(tau), np.zeros(d.shape[1]))


def fit_distance_scale(distances: np.ndarray, truth: np.ndarray) -> float:
    """The tau of `distance_softmax` minimising the validation NLL (searched over 1e-4 .. 10 PB units)."""
    # softmax(-d / tau) = softmax(score / T) with score = -d / 1e-4 and T = tau / 1e-4
    t = fit_temperature(-np.asarray(distances, dtype=np.float64) / 1e-4, truth, bounds=(1.0, 1e5))
    return t * 1e-4
