"""Eq. 2 of the paper: action regulated by an internal state that comes from outside.

    P(A|S) ∝ P(A) P(S|E) + P(A) P(S|·)

The internal state S is a distribution over emotions, built from the
environment E (a context table: "praised" -> mostly pride and joy; or the
posterior perceived in another person, Eq. 1) and from other factors (any
other distribution), mixed with weights (`combine`). The network then
generates from that state.

How a distribution w over emotions becomes one PB: the barycentre of the
emotions' trained PB centroids c_s in PB space,

    pb(w) = sum_s w_s c_s        (w_s >= 0, sum_s w_s = 1)

so weight 1 on one emotion gives its trained PB, 0.5 / 0.5 on two the
midpoint the paper generates its "interval" emotions from, and other
weights the points in between. The map is linear in PB space (the sigmoid
output the network sees), not in rho, so it meets the paper's midpoints
exactly. With 2 PB units and 5 emotions it is not one-to-one: different
mixtures can share a PB, as 5 weights (4 free) meet a 2-D code.

A response policy maps what is perceived in someone else to one's own state
(`respond`): "mirror" (the same distribution), "contrast" (each perceived
emotion answered with the emotion whose trained PB is farthest from its
own: the most different motion the network knows), or a context table whose
rows are the perceived emotions (e.g. `contexts/respond.json`: sadness ->
mostly joy); the state is the posterior-weighted mixture of the rows.
"""

from __future__ import annotations

from typing import Mapping, Sequence, Union

import numpy as np

from emosim.errors import ConfigError
from emosim.model.context import ContextSource, as_distribution, context_distribution
from emosim.model.trained import TrainedRNNPB

__all__ = ["mixture_pb", "combine", "respond", "contrast_table", "POLICIES", "Policy"]

#: Built-in response policies (a context table is the third kind).
POLICIES: tuple[str, ...] = ("mirror", "contrast")

#: "mirror", "contrast", or a context source whose labels are the perceived emotions.
Policy = Union[str, ContextSource]


def mixture_pb(model: TrainedRNNPB, weights: Mapping[str, float] | Sequence[float] | np.ndarray | str) -> np.ndarray:
    """(P,) PB of a distribution over the model's emotions: the weighted mean of their trained centroids.

    Args:
        model: a trained network.
        weights: {emotion: weight} (unlisted share the rest of 1), "joy:0.7,sadness:0.3",
            or (E,) probabilities in `model.emotion_names` order.
    """
    names, cents = model.centroids()
    w = as_distribution(weights, names, what="mixture weights")
    return w @ cents


def combine(parts: Sequence[tuple[float, np.ndarray]]) -> np.ndarray:
    """The state distribution of Eq. 2: sum_k a_k P_k(S) for (a_k, (E,) P_k) pairs, a_k >= 0, normalised.

    E.g. [(0.7, P(S|E)), (0.3, P(S|·))]: 70% from the environment, 30% from other factors.
    """
    if not parts:
        raise ConfigError("combine: no distributions given")
    a = np.array([float(k) for k, _ in parts])
    if not np.all(np.isfinite(a)) or np.any(a < 0) or a.sum() <= 0:
        raise ConfigError(f"combine: weights {a.tolist()}: expected non-negative values, not all 0")
    shapes = {np.shape(p) for _, p in parts}
    if len(shapes) != 1:
        raise ConfigError(f"combine: distributions of different sizes {sorted(shapes)}")
    out = sum(k * np.asarray(p, dtype=np.float64) for k, (_, p) in zip(a / a.sum(), parts))
    return out / out.sum()


def contrast_table(model: TrainedRNNPB) -> dict[str, dict[str, float]]:
    """{perceived: {response: 1}}: each emotion answered with the one whose trained PB centroid is farthest."""
    names, cents = model.centroids()
    d = np.linalg.norm(cents[:, None] - cents[None], axis=-1)
    return {n: {names[int(np.argmax(d[i]))]: 1.0} for i, n in enumerate(names)}


def respond(model: TrainedRNNPB, perceived: np.ndarray, policy: Policy = "mirror") -> np.ndarray:
    """(E,) one's own state from the (E,) posterior perceived in another person, by a policy.

    Args:
        model: the network whose emotions (`emotion_names` order) both distributions are over.
        perceived: (E,) P(S_other | A_other), e.g. `emotion_posterior(...).posterior[0]`.
        policy: "mirror", "contrast", or a table / callable from a perceived
            emotion to a distribution (the result is the perceived-weighted mixture of its rows).
    """
    names = model.emotion_names
    p = as_distribution(np.asarray(perceived, dtype=np.float64), names, what="perceived posterior")
    if isinstance(policy, str):
        if policy == "mirror":
            return p.copy()
        if policy != "contrast":
            raise ConfigError(f"unknown policy {policy!r}; expected one of {', '.join(POLICIES)} or a context table")
        table = contrast_table(model)
        source = table.__getitem__
    else:
        source = policy
    rows = np.stack([context_distribution(n, source, names) if p[i] > 0 else np.zeros(len(names))
                     for i, n in enumerate(names)])
    out = p @ rows
    return out / out.sum()
