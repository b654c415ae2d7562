"""`LikelihoodModel`: the noise model behind Eq. 1's P(A|S), fitted with the network.

The paper's recognition reads an emotion off a fitted PB. Eq. 1,
P(S|A,E) ∝ P(S) P(A|S), needs a likelihood instead: how probable the
observed sequence A is when the network runs with emotion S's PB. The
network predicts each next frame; its residuals r_t = y_t - x_{t+1}
(normalised feature units) are modelled as independent Gaussians per
feature with the variance they have on the training sequences:

    log P(A | S=s) = (1 / T) sum_t sum_d log N(r_{t,d}(pb_s); 0, var_d)

T (the temperature, >= 1) is fitted on validation takes: consecutive
frames' residuals are far from independent, so the raw sum is
overconfident, and T is the factor that calibrates it. This module only
holds the fitted numbers; `emosim.model.posterior` computes with them.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Literal

import numpy as np

from emosim.config_check import check_choices
from emosim.errors import ConfigError, ModelError, ShapeError

__all__ = ["LikelihoodModel", "PB_MODES", "VAR_FLOOR"]

#: Where each emotion's likelihood is taken in PB space: at its centroid, or
#: at the best PB of its region (see `emosim.model.posterior.region_points`).
PbMode = Literal["centroid", "region"]
PB_MODES: tuple[str, ...] = typing.get_args(PbMode)

#: Smallest residual variance (normalised units, i.e. a residual std of 1% of
#: the feature's spread over the training frames): a feature the network
#: predicts almost exactly on its training data would otherwise outweigh all others.
VAR_FLOOR = 1e-4


@dataclasses.dataclass(frozen=True, eq=False)
class LikelihoodModel:
    """The fitted noise model of P(A|S) for one trained network.

    Attributes:
        noise_var: (D,) variance of the prediction residual of each
            normalised feature over the training sequences, each run with its
            own trained PB (floored at `VAR_FLOOR`).
        temperature: T >= 1 dividing the Gaussian log-likelihood; 1 until
            fitted on validation takes (`emosim.model.posterior.calibrate`).
        stream_temperature: T of the streaming filter's per-frame
            log-likelihoods (`emosim.model.bayes_filter.calibrate_stream`:
            fitted on stitched validation streams); None until fitted (the
            filter then uses `temperature`).
        pb_mode: "centroid" or "region" (see `PB_MODES`).
        n_frames: residual frames the variances were fitted on.
        n_validation: validation sequences the temperature was fitted on (0: not fitted).
    """

    noise_var: np.ndarray
    temperature: float = 1.0
    stream_temperature: float | None = None
    pb_mode: PbMode = "centroid"
    n_frames: int = 0
    n_validation: int = 0

    def __post_init__(self) -> None:
        var = np.asarray(self.noise_var, dtype=np.float64).copy()
        if var.ndim != 1 or var.size == 0:
            raise ShapeError("noise_var", "(D,)", var.shape)
        if not np.all(np.isfinite(var)) or np.any(var <= 0):
            raise ModelError(f"noise_var: expected finite positive variances, got min {var.min()!r}")
        var.setflags(write=False)
        object.__setattr__(self, "noise_var", var)
        t = float(self.temperature)
        if not np.isfinite(t) or t < 1.0:
            raise ConfigError(f"temperature={self.temperature}: expected a finite value >= 1")
        object.__setattr__(self, "temperature", t)
        if self.stream_temperature is not None:
            ts = float(self.stream_temperature)
            if not np.isfinite(ts) or ts < 1.0:
                raise ConfigError(f"stream_temperature={self.stream_temperature}: expected a finite value >= 1")
            object.__setattr__(self, "stream_temperature", ts)
        check_choices(self)

    @property
    def calibrated(self) -> bool:
        """Whether the temperature was fitted on validation sequences."""
        return self.n_validation > 0

    def log_density(self, residuals: np.ndarray) -> np.ndarray:
        """Gaussian log-density (nats) of residuals (..., D), summed over features: (...,). Untempered."""
        r = np.asarray(residuals, dtype=np.float64)
        if r.shape[-1] != self.noise_var.size:
            raise ShapeError("residuals", f"(..., {self.noise_var.size})", r.shape)
        return -0.5 * ((r * r) @ (1.0 / self.noise_var) + float(np.log(2 * np.pi * self.noise_var).sum()))

    def replace(self, **changes) -> "LikelihoodModel":
        """A copy with fields changed (temperature=..., pb_mode=...)."""
        return dataclasses.replace(self, **changes)

    def state_dict(self) -> dict:
        """Tensors and plain types, for torch.save(weights_only=True) checkpoints."""
        import torch

        return {"noise_var": torch.from_numpy(np.array(self.noise_var)), "temperature": self.temperature,
                "stream_temperature": self.stream_temperature, "pb_mode": self.pb_mode, "n_frames": int(self.n_frames), "n_validation": int(self.n_validation)}

    @classmethod
    def from_state_dict(cls, state: dict) -> "LikelihoodModel":
        """Inverse of `state_dict`."""
        return cls(noise_var=np.asarray(state["noise_var"].numpy()), temperature=float(state["temperature"]),
                   stream_temperature=state.get("stream_temperature"), pb_mode=str(state["pb_mode"]), n_frames=int(state["n_frames"]),
                   n_validation=int(state["n_validation"]))
