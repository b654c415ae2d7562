"""Eq. 1 over several trained networks: the emotion posterior of an ensemble.

One network's likelihood P(A|S) rests on one training run: its PB space, its
attractors and the residuals it leaves all depend on the weight-init seed,
and where one run reads a constant posture offset of a take as another
emotion, another run may not (the Bandai walks, leave one take out: MAP
accuracy 0.75-0.90 over seeds 0-4 for single networks). An ensemble of K
networks trained on the same clips with different seeds treats the run as
unknown and averages over it (a mixture over the members, as in deep
ensembles, Lakshminarayanan et al. 2017):

    P(A|S=s) = (1/K) sum_k P_k(A|S=s) / Z_k(A),   Z_k(A) = sum_s' P_k(A|S=s')

Each member's likelihood is its own calibrated one (its validation
temperature), normalised over the emotions first: the members' PB spaces
and noise models differ, so their raw likelihoods are not on one scale, and
normalising removes only a factor that does not depend on s. With a
uniform prior the ensemble posterior is then the mean of the members'
posteriors; with any prior, Bayes' rule multiplies that likelihood by it
and renormalises exactly (`EnsemblePosterior.with_prior`).

The mixture is calibrated as a whole too (`calibrate_ensemble`, on
validation clips, never the test takes): a temperature of its own divides the
mixture's log-likelihood. It does not move the MAP of a batch reading; it
sets how sharp the posterior is, and in the stream filter how fast the MAP
follows a change.

Streaming (`EnsembleFilter`): the same mixture per frame, each member's
frame likelihood tempered by its own stream temperature, over the
ensemble's stream temperature, in one HMM forward recursion. Measured on
the synthetic stand streams (seeds 0-4 as members, 20 stitched test pairs):
without its own stream temperature the mixture follows its sharpest member
(seed 0's, T 184; the others' 898-6522) and settles in time on 16 pairs, as
seed 0 alone does; with it (4.89, fitted on the validation streams) on 20.

`Ensemble` keeps the members and both temperatures; `Ensemble.save` writes
a small JSON file naming the member checkpoints (`emosim ensemble`), which
`emosim recognize --ensemble` reads.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from scipy.special import logsumexp

from emosim.data.clip import Clip
from emosim.errors import ConfigError, DataError, ModelError
from emosim.model.bayes_filter import (SWITCH_DEADLINE_S, BayesFilter, FilterConfig, FilterStep, fit_stream_temperature,
                                       forward_step, validation_streams)
from emosim.model.posterior import EmotionPosterior, bayes, emotion_posterior, fit_temperature, log_prior
from emosim.model.recognize import stream_frames
from emosim.model.trained import TrainedRNNPB

__all__ = ["Ensemble", "as_ensemble", "EnsemblePosterior", "EnsembleFilter", "ensemble_log_likelihood", "ensemble_posterior",
           "check_members", "calibrate_ensemble", "ENSEMBLE_FORMAT", "ENSEMBLE_TEMPERATURE_BOUNDS"]

#: The "format" field of an ensemble file (`Ensemble.save`).
ENSEMBLE_FORMAT = "emosim-ensemble"
#: Search range of the ensemble's own temperatures. As for a member (T >= 1), never sharper than
#: the mixture itself: on validation clips that every member reads right, the NLL falls without
#: end as T falls (the synthetic stands: T 0.01 at a lower bound of 0.01, every posterior 0 or 1).
ENSEMBLE_TEMPERATURE_BOUNDS = (1.0, 1e4)


def ensemble_log_likelihood(member_log_likelihoods: Sequence[np.ndarray]) -> np.ndarray:
    """(M, E) log of the mean over members of each member's likelihood normalised over the emotions.

    `member_log_likelihoods`: K arrays (M, E) (or (E,)), each member's tempered
    log P_k(A|S). One member gives its own log-posterior under a uniform prior.
    """
    if len(member_log_likelihoods) == 0:
        raise ConfigError("an ensemble needs at least one member")
    lls = np.stack([np.asarray(ll, dtype=np.float64) for ll in member_log_likelihoods])
    if not np.isfinite(lls).all():
        raise ConfigError("ensemble_log_likelihood: a member's log-likelihood is not finite")
    normalised = lls - logsumexp(lls, axis=-1, keepdims=True)
    return logsumexp(normalised, axis=0) - math.log(len(member_log_likelihoods))


def check_members(models: Sequence[TrainedRNNPB], names: Sequence[str] | None = None) -> tuple[str, ...]:
    """The emotions the members share, in order; ConfigError naming the member that differs.

    Members must know the same emotions in the same order, see the same view
    at the same rate and carry a likelihood model. `names`: what to call each
    member in an error (e.g. its checkpoint path).
    """
    if not models:
        raise ConfigError("an ensemble needs at least one member")
    names = list(names) if names is not None else [f"member {k}" for k in range(len(models))]
    first = models[0]
    for name, m in zip(names, models):
        if m.likelihood is None:
            raise ConfigError(f"{name}: this checkpoint has no likelihood model (retrain it); an ensemble member "
                              "needs one")
        if tuple(m.emotion_names) != tuple(first.emotion_names):
            raise ConfigError(f"{name}: emotions {', '.join(m.emotion_names)}; expected the first member's "
                              f"{', '.join(first.emotion_names)}")
        if m.encoder.view != first.encoder.view or abs(m.encoder.fps - first.encoder.fps) > 1e-9:
            raise ConfigError(f"{name}: view {m.encoder.view!r} at {m.encoder.fps:g} Hz; expected the first member's "
                              f"{first.encoder.view!r} at {first.encoder.fps:g} Hz")
    return tuple(first.emotion_names)


def _finite_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} = {value!r}: expected a positive number")
    return float(value)


@dataclasses.dataclass(eq=False)
class Ensemble:
    """Networks trained on the same emotions (e.g. other seeds), read together.

    Attributes:
        members: the networks, each with its calibrated likelihood model.
        names: what each member is called (its checkpoint path), for errors and files.
        temperature: the ensemble's own batch temperature (divides the mixture's log-likelihood).
        stream_temperature: the same for the stream filter (None: not fitted; 1 is used).
        n_validation: clips the temperatures were fitted on (0: none).
    """

    members: list[TrainedRNNPB]
    names: list[str] = dataclasses.field(default_factory=list)
    temperature: float = 1.0
    stream_temperature: float | None = None
    n_validation: int = 0

    def __post_init__(self) -> None:
        self.members = list(self.members)
        self.names = list(self.names) or [f"member {k}" for k in range(len(self.members))]
        if len(self.names) != len(self.members):
            raise ConfigError(f"Ensemble: {len(self.names)} names for {len(self.members)} members")
        check_members(self.members, self.names)
        self.temperature = _finite_positive("Ensemble.temperature", self.temperature)
        if self.stream_temperature is not None:
            self.stream_temperature = _finite_positive("Ensemble.stream_temperature", self.stream_temperature)

    @property
    def emotions(self) -> tuple[str, ...]:
        return tuple(self.members[0].emotion_names)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the ensemble file (JSON, atomically): member checkpoints relative to its folder where they can be."""
        from emosim.io import atomic_write_json

        path = Path(path)
        folder = path.resolve().parent
        names = []
        for n in self.names:
            p = Path(n).resolve()
            names.append(os.path.relpath(p, folder) if p.is_file() else n)
        atomic_write_json(path, {"format": ENSEMBLE_FORMAT, "version": 1, "members": names,
                                 "temperature": self.temperature, "stream_temperature": self.stream_temperature,
                                 "validation_clips": self.n_validation, "emotions": list(self.emotions)})
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Ensemble":
        """Read an ensemble file and its member checkpoints (each with weights_only=True)."""
        from emosim.model.checkpoint import load_checkpoint

        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: no such ensemble file")
        try:
            d = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelError(f"{path}: not an emosim ensemble file (not JSON: {exc})") from None
        if not isinstance(d, dict) or d.get("format") != ENSEMBLE_FORMAT:
            raise ModelError(f"{path}: not an emosim ensemble file (expected \"format\": \"{ENSEMBLE_FORMAT}\", "
                             f"a file written by 'emosim ensemble')")
        members = d.get("members")
        if not isinstance(members, list) or not members or not all(isinstance(m, str) for m in members):
            raise ModelError(f"{path}: \"members\" = {members!r}: expected a list of checkpoint paths")
        paths = [Path(m) if Path(m).is_absolute() else (path.resolve().parent / m).resolve() for m in members]
        try:
            return cls([load_checkpoint(p)[0] for p in paths], [str(p) for p in paths],
                       temperature=d.get("temperature", 1.0), stream_temperature=d.get("stream_temperature"),
                       n_validation=int(d.get("validation_clips") or 0))
        except (ConfigError, ModelError) as exc:
            raise ModelError(f"{path}: {exc}") from None


def as_ensemble(ensemble: "Ensemble | Sequence[TrainedRNNPB]", names: Sequence[str] | None = None) -> Ensemble:
    """An `Ensemble` as it is, or one made of a list of members (ensemble temperatures 1)."""
    return ensemble if isinstance(ensemble, Ensemble) else Ensemble(list(ensemble), list(names or []))


@dataclasses.dataclass(frozen=True, eq=False)
class EnsemblePosterior(EmotionPosterior):
    """Eq. 1 of an ensemble: `log_likelihood` is `ensemble_log_likelihood` of the members'.

    Attributes (beyond EmotionPosterior's):
        members: each member's own EmotionPosterior (at its temperature, uniform prior).

    `raw_log_likelihood` is the mixture's log-likelihood before the ensemble's
    own `temperature` (each member is tempered inside it), and `pb` is
    (M, E, K, P): each member's PB per emotion.
    """

    members: tuple[EmotionPosterior, ...] = ()


def ensemble_posterior(ensemble: Ensemble | Sequence[TrainedRNNPB], clips: Sequence[Clip],
                       prior: Mapping[str, float] | np.ndarray | str | None = None,
                       pb_mode: str | None = None, names: Sequence[str] | None = None) -> EnsemblePosterior:
    """Eq. 1 for each clip under an ensemble of trained networks (see the module docstring).

    Args:
        ensemble: an `Ensemble`, or its members (trained on the same emotions, e.g. different
            seeds; each with its calibrated likelihood model; ensemble temperature 1).
        clips: observed sequences.
        prior: as `emotion_posterior` (None: uniform).
        pb_mode: "centroid" or "region" for every member (default: each member's own).
        names: what to call each member in an error (with a list of members).
    """
    ens = as_ensemble(ensemble, names)
    members = tuple(emotion_posterior(m, clips, pb_mode=pb_mode) for m in ens.members)
    raw = ensemble_log_likelihood([p.log_likelihood for p in members])
    ll = raw / ens.temperature
    lp = log_prior(prior, ens.emotions, len(clips))
    modes = {p.pb_mode for p in members}
    return EnsemblePosterior(emotions=ens.emotions, log_likelihood=ll, raw_log_likelihood=raw, log_prior=lp,
                             posterior=bayes(ll, lp), pb=np.stack([p.pb for p in members], axis=2),
                             temperature=ens.temperature, pb_mode=modes.pop() if len(modes) == 1 else "mixed",
                             members=members)


class EnsembleFilter:
    """`BayesFilter` over an ensemble: per frame, the mixture of the members' normalised likelihoods.

    Args:
        ensemble: an `Ensemble`, or its members (as `ensemble_posterior`).
        config: filter settings, shared by the members (each tempers its frame likelihood by its own
            stream temperature, else its batch temperature); `config.temperature`, when set, is the
            ensemble's (else `Ensemble.stream_temperature`, else 1).
        prior: the initial P(S).
    """

    def __init__(self, ensemble: Ensemble | Sequence[TrainedRNNPB], config: FilterConfig = FilterConfig(),
                 prior: Mapping[str, float] | np.ndarray | str | None = None, names: Sequence[str] | None = None):
        ens = as_ensemble(ensemble, names)
        self.emotions = ens.emotions
        self.models, self.config = ens.members, config
        own = dataclasses.replace(config, temperature=None)
        self.members = [BayesFilter(m, own) for m in ens.members]
        self.temperature = config.temperature or ens.stream_temperature or 1.0
        self.log_A = self.members[0].log_A
        self._log_post = log_prior(prior, self.emotions, 1)[0]
        self._frames = 0  # frames pushed

    def mixture_log_likelihood(self, positions: np.ndarray) -> np.ndarray:
        """Add one frame (J, 3) to every member's window; the (E,) mixture log-likelihood before the
        ensemble's temperature."""
        return ensemble_log_likelihood([f.raw_log_likelihood(positions) / f.temperature for f in self.members])

    @property
    def posterior(self) -> np.ndarray:
        """(E,) current posterior."""
        return np.exp(self._log_post)

    def push(self, positions: np.ndarray) -> FilterStep:
        """Add one frame (J, 3) metres at the members' rate; return the posterior after it."""
        ll = self.mixture_log_likelihood(positions) / self.temperature
        self._log_post = forward_step(self._log_post, ll, self.log_A if self._frames > 0 else None)
        self._frames += 1
        post = np.exp(self._log_post)
        return FilterStep(frame=self._frames - 1, posterior=post,
                          emotion=self.emotions[int(np.argmax(post))], log_likelihood=ll)

    def run(self, clip: Clip) -> list[FilterStep]:
        """Push every frame of a clip (resampled to the members' view and rate)."""
        return [self.push(p) for p in stream_frames(self.models[0], clip)]


def calibrate_ensemble(ensemble: Ensemble | Sequence[TrainedRNNPB], clips: Sequence[Clip], streams: bool = True,
                       config: FilterConfig = FilterConfig(), objective: str = "switch",
                       names: Sequence[str] | None = None, batch: bool = True) -> Ensemble:
    """The ensemble with its own temperatures fitted on labelled validation clips (never the test takes).

    Batch: the temperature minimising the validation NLL of the mixture
    (`fit_temperature`). Streams (`streams`): the clips stitched as
    `calibrate_stream` stitches them (every ordered pair within each take),
    and the stream temperature fitted on the mixture's per-frame
    log-likelihoods by `objective` (`fit_stream_temperature`). The members'
    own temperatures stay as they are; `batch=False` / `streams=False` keep
    the ensemble's batch / stream temperature as it is.
    """
    ens = as_ensemble(ensemble, names)
    known = [c for c in clips if c.emotion in ens.emotions]
    if not known:
        raise DataError(f"calibrate_ensemble: none of the {len(clips)} clips is of an emotion the ensemble knows "
                        f"({', '.join(ens.emotions)})")
    t, ts = ens.temperature, ens.stream_temperature
    if batch:
        y = np.array([ens.emotions.index(c.emotion) for c in known])
        raw = ensemble_posterior(ens, known).raw_log_likelihood  # before the ensemble's own temperature
        t = fit_temperature(raw, y, bounds=ENSEMBLE_TEMPERATURE_BOUNDS)
    if streams:
        pairs = validation_streams(ens.members[0], known)
        if pairs:
            lls, ys = [], []
            for stream, truth in pairs:
                f = EnsembleFilter(ens, dataclasses.replace(config, temperature=None))
                lls.append(np.stack([f.mixture_log_likelihood(p) for p in stream_frames(ens.members[0], stream)]))
                ys.append(np.array([ens.emotions.index(e) for e in truth]))
            ts = fit_stream_temperature(lls, ys, f.log_A, ens.members[0].encoder.fps, objective, SWITCH_DEADLINE_S,
                                        ENSEMBLE_TEMPERATURE_BOUNDS)
    return dataclasses.replace(ens, temperature=t, stream_temperature=ts,
                               n_validation=len(known) if batch else ens.n_validation)
