"""`TrainedRNNPB`: a network with its encoder, PB table and resolved config.

This is what learning mode produces and what recognition and generation use.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from emosim.constants import LABELS
from emosim.model.config import Preset
from emosim.model.encoding import Encoder
from emosim.model.likelihood import LikelihoodModel
from emosim.model.rnnpb import RNNPB, pb_from_rho, rho_from_pb
from emosim.errors import ModelError

__all__ = ["TrainedRNNPB", "torch_dtype"]


def torch_dtype(name: str) -> torch.dtype:
    """torch dtype from "float32" / "float64"."""
    return {"float32": torch.float32, "float64": torch.float64}[name]


@dataclasses.dataclass
class TrainedRNNPB:
    """A trained RNNPB for one behaviour and view.

    Attributes:
        net: the weights.
        encoder: feature encoding + statistics (its fps is the model's rate).
        preset: the resolved configuration it was trained with.
        rho: (N, P) float64 internal PB values, one row per training sequence.
        emotions: N emotion labels of the training sequences.
        takes: N take ids.
        subjects: N subject ids.
        behaviour: "stand", "walk" or None.
        initial_features: (N, D) normalised first frame of each training
            sequence: generation starts from these.
        bone_lengths_m: (B,) mean bone lengths of the training clips (the
            view's `BONES` order), used to make generated skeletons rigid.
        likelihood: the noise model of Eq. 1's P(A|S) (`emosim.model.posterior`),
            fitted on the training residuals by `train`; None in checkpoints
            written before it existed.
    """

    net: RNNPB
    encoder: Encoder
    preset: Preset
    rho: torch.Tensor
    emotions: list[str]
    takes: list[int]
    subjects: list[str]
    behaviour: str | None = None
    initial_features: np.ndarray | None = None
    bone_lengths_m: np.ndarray | None = None
    likelihood: LikelihoodModel | None = None

    @property
    def pb(self) -> np.ndarray:
        """(N, P) trained PB activations sigmoid(rho)."""
        return pb_from_rho(self.rho.double()).numpy()

    @property
    def emotion_names(self) -> list[str]:
        """Distinct training emotions, in the paper's order (`emosim.constants.LABELS`)."""
        order = {e: i for i, e in enumerate(LABELS)}
        return sorted(dict.fromkeys(self.emotions), key=lambda e: order.get(e, len(order)))

    def centroids(self) -> tuple[list[str], np.ndarray]:
        """(emotions, (E, P) per-emotion mean of the trained PBs)."""
        names = self.emotion_names
        pb = self.pb
        return names, np.stack([pb[[e == n for e in self.emotions]].mean(0) for n in names])

    def centroid_rho(self) -> tuple[list[str], torch.Tensor]:
        """Per-emotion centroids expressed as rho (logit of the PB centroid)."""
        names, c = self.centroids()
        return names, torch.from_numpy(rho_from_pb(c))

    def classify(self, pb: np.ndarray, centroids: tuple[list[str], np.ndarray] | None = None
                 ) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Nearest per-emotion centroid of PBs (M, P).

        Returns:
            (labels, distances (M, E) to each centroid, confidence (M,)). The
            confidence is 1 - d_nearest / d_second: 0 when two centroids are
            equally near, 1 on a centroid. `centroids`: `self.centroids()`
            computed once by a caller that classifies often (streaming).
        """
        names, c = centroids if centroids is not None else self.centroids()
        pb = np.atleast_2d(np.asarray(pb, dtype=np.float64))
        d = np.linalg.norm(pb[:, None] - c[None], axis=-1)
        order = np.argsort(d, axis=1)
        nearest = d[np.arange(len(d)), order[:, 0]]
        second = d[np.arange(len(d)), order[:, 1]] if d.shape[1] > 1 else nearest + 1.0
        conf = 1.0 - nearest / np.maximum(second, 1e-12)
        return [names[i] for i in order[:, 0]], d, conf

    def min_pb_distance(self) -> float:
        """Smallest distance between two distinct trained PBs (PB collapse check; 0 = collapsed).

        Rows tied on purpose (`pb_per="emotion"`: the takes of one emotion
        share a PB) count once.
        """
        pb = np.unique(self.rho.double().numpy(), axis=0)
        pb = 1.0 / (1.0 + np.exp(-pb))
        if len(pb) < 2:
            return float("nan")
        d = np.linalg.norm(pb[:, None] - pb[None], axis=-1)
        return float(d[np.triu_indices(len(pb), 1)].min())

    def min_centroid_distance(self) -> float:
        """Smallest distance between two emotion centroids."""
        _, c = self.centroids()
        if len(c) < 2:
            return float("nan")
        d = np.linalg.norm(c[:, None] - c[None], axis=-1)
        return float(d[np.triu_indices(len(c), 1)].min())

    def index_of(self, emotion: str, take: int | None = None) -> int:
        """Row of the PB table for an emotion (and take)."""
        for i, (e, k) in enumerate(zip(self.emotions, self.takes)):
            if e == emotion and (take is None or k == take):
                return i
        raise ModelError(f"no trained PB for emotion {emotion!r} take {take}; trained: "
                         + ", ".join(f"{e}/{k}" for e, k in zip(self.emotions, self.takes)))
