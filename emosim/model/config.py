"""RNNPB configuration: typed, frozen dataclasses and the two named presets.

`paper()` is Table 1 of the paper verbatim, with errors summed over time steps
and feature dimensions (C = 1/2 sum_t sum_d (y - x)^2).

`fast()` keeps the same network (H = 100, PB = 2), summed errors and the
paper's weight-update form, and changes what makes Case 1 / Case 2 train in
seconds to a minute on 2 cores:

* the model runs at 30 Hz (clips are resampled; generation resamples back);
* Adam on the weights and on rho (step 1e-3 and 0.01);
* the takes of one emotion share one PB (`pb_per="emotion"`);
* the initial rho come from the data (`pb_init="features"`: the first two
  principal components of each emotion's mean normalised features, scaled
  to radius 4);
* a spread prior on the emotion PBs (`pb_repel` 0.3);
* input noise (0.3 std, normalised units) and a closed-loop schedule
  (alpha 0 -> 0.8 over epochs 50-450);
* the interval prior (`interval_prior` 100, `interval_cap` 2,
  `interval_decay` 0.97, `interval_stand_hand_weight` 20; see `TrainConfig`);
* recognition with the same closed-loop mix as the end of training (alpha
  0.8), rate gamma = 1e-3, stop threshold 1e-4 for 100 iterations, warm
  start from the trained PB with the lowest error.

Why each of these, what was measured and what was tried and dropped:
docs/experiments.md.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from emosim.config_check import check_choices, check_range
from emosim.errors import ConfigError

__all__ = ["ModelConfig", "TrainConfig", "RecognitionConfig", "Preset", "paper", "fast", "get_preset", "PRESETS"]


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Network shape.

    Attributes:
        hidden: hidden units n_h.
        pb_size: PB units n_PB. PB = sigmoid(rho): bounded in (0, 1), as in
            Tani's RNNPB; rho is the unbounded internal value that is learnt.
        fps: rate the model runs at (Hz); clips are resampled to it. None keeps
            the training clips' own rate.
        dtype: "float32" or "float64" for the numerics.
        root: encoding of the root's horizontal motion (`emosim.model.encoding`):
            "velocity", "offset" (from the first frame), or "auto": offset for
            26-joint standing clips, velocity otherwise (walks travel, and a
            Kinect torso's position drifts with the camera noise).
        contacts: the four foot contact channels of the encoding
            (`emosim.model.encoding`): "on", "off", or "auto": on for the
            26-joint view (the upper view has no feet). The network learns the
            stance labels with the pose and generation locks the feet to them
            (`emosim.model.footlock`); the paper's network has no such channels.
    """

    hidden: int = 100
    pb_size: int = 2
    fps: float | None = None
    dtype: Literal["float32", "float64"] = "float32"
    root: Literal["velocity", "offset", "auto"] = "auto"
    contacts: Literal["on", "off", "auto"] = "auto"

    def __post_init__(self) -> None:
        check_choices(self, {"root": "root encoding", "contacts": "contacts setting"})
        check_range("hidden", self.hidden, ge=1, integer=True)
        check_range("pb_size", self.pb_size, ge=1, integer=True)
        if self.fps is not None:
            check_range("fps", self.fps, gt=0)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Learning mode.

    Attributes:
        epochs: full-batch epochs (one forward + BPTT over all sequences each).
        loss: "sum" (the paper: summed over time and dims) or "mean".
        weight_rule: "paper" (per-weight adaptive eta, the paper's eqs.) or "adam".
        eta, eta_max, eta_min, xi_plus, xi_minus: the paper's rate rule.
        adam_lr: Adam step size when weight_rule == "adam".
        m_gamma: M_gamma, the PB rate's proportionality constant:
            rho_i += gamma_i * sum_t delta_i, gamma_i = M_gamma * |mean_t delta_i|.
        pb_rule: "paper" (the rule above) or "adam" (Adam on rho, step `pb_lr`).
        pb_lr: Adam step size of rho when pb_rule == "adam".
        pb_per: "sequence" (each training sequence owns a PB, the paper) or
            "emotion" (the takes of one emotion share one PB, so the PB can
            only encode what the takes have in common).
        pb_init_radius: size of the initial rho layout (see `pb_init`), so
            PBs do not start collapsed.
        alpha_max: final closed-loop mix; the input is (1 - alpha) x_t + alpha y_{t-1}.
        alpha_start, alpha_ramp: the mix is 0 until epoch `alpha_start`, then
            ramps linearly to `alpha_max` over `alpha_ramp` epochs.
        input_noise: std of Gaussian noise added to the network inputs (in
            normalised units) each epoch; targets stay clean. Regularises
            (unseen takes) and makes the closed loop robust to its own errors.
        pb_noise: std (PB units) of Gaussian noise added to each sequence's PB
            every epoch (the gradient still updates the clean rho): the network must
            then produce nearly the same motion for every PB near a trained
            one, which makes the PB -> dynamics map smooth, so PBs between
            trained ones give blends instead of jumps to another attractor.
        pb_repel: weight of a spread prior on the group PBs, C_repel =
            pb_repel * sum_{i<j} 1 / |pb_i - pb_j|^2, added to the cost rho
            minimises (not to the weights): keeps PBs from collapsing.
        pb_init: "circle" (rho spread evenly on a circle / sphere shell of
            radius `pb_init_radius`) or "features" (rho from the first P
            principal components of each group's mean normalised features,
            scaled to radius `pb_init_radius`: similar motions start close).
        interval_prior: weight of the interval prior (0 = off, the paper):
            closed-loop rollouts at PBs between two emotions' PBs are pulled
            towards the blend of the two emotions' feature means and stds, and
            each emotion's own rollout towards its own (see
            `emosim.model.train.interval_prior_grads`). From epoch
            `alpha_start` on; the weights see it, the PBs do not. Its cost
            is not part of the loss `train` reports.
        interval_frames: frames of each prior rollout (at the model rate).
        interval_skip: leading frames of a rollout left out of its statistics
            (the transient from the start pose).
        interval_cap: the prior's gradient norm is at most this times the data
            gradient's each epoch (0 = no cap): uncapped, closed-loop BPTT
            through the rollouts now and then swamped the data term.
        interval_decay: the prior's BPTT carries a fraction `interval_decay`
            of the gradient from each step to the one before (1 = exact
            gradient; `RNNPB.loss_and_grads(bptt_decay=)`): through long
            closed-loop rollouts the exact gradient's norm jumped by two
            orders of magnitude between epochs and the prior's cost did not
            fall; damped, it does.
        interval_stand_hand_weight: in a standing network's prior (behaviour
            "stand": Case 1 stands, the Case 2 upper bodies), the std term
            counts this many times over for the forearms, hands and hand tips
            (1 = like every feature; walks always 1). The check the prior
            serves reads arm swing off the hands, and a stand's hands move
            little in normalised units, so evenly weighted their excess swing
            at a midpoint hid in the sum. On walks the same weight cost Bandai
            recognition (docs/experiments.md).
        seed: seed of the weight init (and of the input noise).
    """

    epochs: int = 1000
    loss: Literal["sum", "mean"] = "sum"
    weight_rule: Literal["paper", "adam"] = "paper"
    eta: float = 2.0e-6
    eta_max: float = 1.0e-4
    eta_min: float = 1.0e-8
    xi_plus: float = 1.000001
    xi_minus: float = 0.999999
    adam_lr: float = 3e-3
    m_gamma: float = 0.001
    pb_rule: Literal["paper", "adam"] = "paper"
    pb_per: Literal["sequence", "emotion"] = "sequence"
    pb_lr: float = 3e-2
    pb_init_radius: float = 1.0
    alpha_max: float = 0.0
    alpha_start: int = 0
    alpha_ramp: int = 1
    input_noise: float = 0.0
    pb_noise: float = 0.0
    pb_repel: float = 0.0
    pb_init: Literal["circle", "features"] = "circle"
    interval_prior: float = 0.0
    interval_frames: int = 120
    interval_skip: int = 30
    interval_cap: float = 1.0
    interval_decay: float = 1.0
    interval_stand_hand_weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_choices(self)
        check_range("epochs", self.epochs, ge=0, integer=True)
        check_range("interval_decay", self.interval_decay, gt=0, le=1)
        for name in ("interval_prior", "interval_cap", "pb_noise", "pb_repel", "input_noise"):
            check_range(name, getattr(self, name), ge=0)
        check_range("interval_stand_hand_weight", self.interval_stand_hand_weight, gt=0)
        check_range("alpha_max", self.alpha_max, ge=0, le=1)
        if not (0 <= self.interval_skip < self.interval_frames - 2):
            raise ConfigError(f"interval_skip={self.interval_skip}, interval_frames={self.interval_frames}: "
                              "expected 0 <= interval_skip < interval_frames - 2")
        if not (self.eta_min <= self.eta <= self.eta_max):
            raise ConfigError(f"eta={self.eta}: expected eta_min <= eta <= eta_max ({self.eta_min}, {self.eta_max})")

    def alpha(self, epoch: int) -> float:
        """Closed-loop mix used at `epoch` (0-based)."""
        if self.alpha_max == 0.0 or epoch < self.alpha_start:
            return 0.0
        return self.alpha_max * min(1.0, (epoch - self.alpha_start + 1) / max(1, self.alpha_ramp))


@dataclasses.dataclass(frozen=True)
class RecognitionConfig:
    """Recognition mode: weights frozen, only rho fitted.

    Attributes:
        gamma: the rate of rho_i += gamma * sum_{t=T-a}^{T} delta_i (the paper's eta_r).
        window: a, the number of most recent frames whose error drives the PB.
        burn_in: frames run before the window (from a zero hidden state) whose
            error is not counted, so the window starts on a settled state.
        threshold: stop when the PB update (max-abs, PB units) stays below
            this for `patience` consecutive iterations...
        patience: ... this many (the paper: 0.1 for 100 iterations).
        max_iterations: hard cap on iterations.
        init: warm start: "centroid" (mean of trained PBs) or "best" (the
            trained PB whose prediction error on the window is lowest).
        stream_iterations: PB updates per frame in streaming mode.
        alpha: closed-loop mix of the recognition forward pass (0: the
            observation is the input, as in the paper).
        horizon: 0 = one pass over the whole window; k > 0 = the window is cut
            into pieces of k predicted frames, each restarted from the observed
            frame (zero hidden state), so with alpha = 1 the error is the
            k-step closed-loop prediction error (phase drift cannot pile up).
        stream_window: the sliding window (frames) of streaming recognition.
    """

    gamma: float = 8.0e-3
    window: int = 200
    burn_in: int = 0
    threshold: float = 0.1
    patience: int = 100
    max_iterations: int = 2000
    init: Literal["centroid", "best"] = "centroid"
    stream_iterations: int = 1
    alpha: float = 0.0
    horizon: int = 0
    stream_window: int = 60

    def __post_init__(self) -> None:
        check_choices(self)
        check_range("window", self.window, ge=2, integer=True)
        for name in ("patience", "max_iterations"):
            check_range(name, getattr(self, name), ge=1, integer=True)


#: TrainConfig options that no preset, test or example used, since removed; old checkpoints still carry them.
_REMOVED_TRAIN_OPTIONS: tuple[str, ...] = ("grad_clip", "weight_decay")


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named, complete configuration."""

    name: str
    model: ModelConfig
    train: TrainConfig
    recognition: RecognitionConfig

    def to_dict(self) -> dict:
        """Plain nested dict (for checkpoints and config.json)."""
        return dataclasses.asdict(self)

    def training_dict(self, behaviour: str | None) -> dict:
        """`to_dict()` less the settings that leave a `behaviour` network's training as it is without them.

        What trained networks are cached and kept folds matched by: a walking network, or a
        standing one at weight 1, trains the same whatever `interval_stand_hand_weight` says, so
        the setting is left out, and a network trained before the setting existed still matches.
        """
        d = self.to_dict()
        if behaviour != "stand" or self.train.interval_stand_hand_weight == 1.0:
            del d["train"]["interval_stand_hand_weight"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Preset":
        """Inverse of `to_dict`, reading older presets too.

        A preset saved before contact channels existed had none (contacts "off"); one saved
        while `TrainConfig` still had `grad_clip` and `weight_decay` (never set by a preset)
        loads if they are off (0).
        """
        train = dict(d["train"])
        for name in _REMOVED_TRAIN_OPTIONS:
            value = train.pop(name, 0.0)
            if value != 0:
                raise ConfigError(f"this preset sets {name}={value!r}, an option emosim no longer has; "
                                  "retrain with the current version")
        return cls(name=d["name"], model=ModelConfig(**{"contacts": "off", **d["model"]}), train=TrainConfig(**train),
                   recognition=RecognitionConfig(**d["recognition"]))

    def with_(self, **changes) -> "Preset":
        """A copy with fields of model/train/recognition changed, e.g. with_(epochs=10, hidden=8)."""
        parts = {"model": self.model, "train": self.train, "recognition": self.recognition}
        buckets: dict[str, dict] = {k: {} for k in parts}
        for key, value in changes.items():
            owner = [k for k, v in parts.items() if key in {f.name for f in dataclasses.fields(v)}]
            if not owner:
                raise ConfigError(f"unknown setting {key!r}; expected a field of ModelConfig, TrainConfig or RecognitionConfig")
            buckets[owner[0]][key] = value
        return dataclasses.replace(self, **{k: dataclasses.replace(parts[k], **v) for k, v in buckets.items()})


def paper() -> Preset:
    """Table 1 verbatim (errors summed over time and dims; PB = sigmoid(rho))."""
    return Preset(name="paper", model=ModelConfig(), train=TrainConfig(), recognition=RecognitionConfig())


def fast() -> Preset:
    """Converges in seconds to a minute on 2 cores for 10 sequences; see the module docstring and docs/experiments.md."""
    return Preset(
        name="fast",
        model=ModelConfig(hidden=100, pb_size=2, fps=30.0),
        train=TrainConfig(epochs=800, loss="sum", weight_rule="adam", adam_lr=1e-3, pb_rule="adam", pb_lr=0.01,
                          pb_per="emotion", m_gamma=0.001, pb_init="features", pb_init_radius=4.0,
                          pb_repel=0.3, alpha_max=0.8, alpha_start=50,
                          alpha_ramp=400, input_noise=0.3, interval_prior=100.0, interval_cap=2.0,
                          interval_decay=0.97, interval_stand_hand_weight=20.0),
        recognition=RecognitionConfig(gamma=1e-3, window=150, burn_in=0, threshold=1e-4, patience=100,
                                      max_iterations=600, init="best", alpha=0.8, stream_window=60,
                                      stream_iterations=1),
    )


PRESETS = {"paper": paper, "fast": fast}


def get_preset(name: str) -> Preset:
    """A preset by name ("paper" or "fast")."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}") from None
