"""RNNPB configuration: typed, frozen dataclasses and the two named presets.

`paper()` is Table 1 of the paper verbatim, with errors SUMMED over time steps
and feature dimensions (C = 1/2 sum_t sum_d (y - x)^2). With a summed cost the
gradients are large enough that eta = 2e-6 moves the weights; with xi+ =
1.000001 the per-weight rates barely change in a thousand epochs either way,
so the paper's schedule is effectively a fixed small rate.

`fast()` keeps the same network (H = 100, PB = 2), summed errors and the
paper's weight-update form, with these documented deviations so Case 1 /
Case 2 train in seconds to a minute on 2 cores:

* the model runs at 30 Hz (clips are resampled; generation resamples back);
* Adam on the weights and on rho (`weight_rule="paper"` / `pb_rule="paper"`
  stay selectable; on the synthetic Kinect data the paper's PB rule let the
  emotion PBs collapse onto each other, min centroid distance ~0.0-0.03);
* the takes of one emotion share one PB (`pb_per="emotion"`), so the PB
  encodes what the takes have in common rather than take noise;
* the initial rho come from the data (`pb_init="features"`: the first two
  principal components of each emotion's mean normalised features, scaled
  to radius 4, i.e. PB near the edges of the unit square) instead of
  arbitrary slots on a circle, and rho moves with a smaller Adam step (0.01,
  not 0.05), so the self-organised layout keeps similar motions close and
  a PB between two trained ones sits between their motions. Measured over
  seeds 0-4 (synthetic data): Case 1 walk midpoints between their parents
  on >= 2 of 3 features 8, 7, 8, 8, 9 of 10 (circle init, step 0.05: 6, 9,
  6, 6, 5); Case 2 unseen-take (takes 2-7) accuracy 1.0, 0.93, 1.0, 0.97,
  0.93 (circle: 0.90, 0.90, 0.87, 1.0, 0.93). Noise on the PB during
  training (`pb_noise`, off here) smooths the PB -> motion map a little
  more (walk midpoints 9, 8, 9, 7, 9 of 10 with 0.05) but makes the net
  less sensitive to the PB and unseen-take recognition fell to 0.77;
* an interval prior (`interval_prior` 100, `interval_cap` 2,
  `interval_decay` 0.97; the paper has none): every epoch from
  `alpha_start` on, each pair of emotions is generated in closed loop at a
  random point 25-75% of the way between their PBs, and each emotion at its
  own PB, for 4 s; past the first second, each rollout's per-feature mean
  and std over time are pulled towards the same blend of the two emotions'
  training means and stds (an emotion's own, at its own PB). Its gradient
  reaches the weights, not the PBs, and is scaled down to at most twice the
  data gradient's norm (uncapped, the closed-loop BPTT now and then swamped
  the data term and the fit fell apart). The time mean of the root velocity
  is the walking speed, the mean pose carries the head pitch and the hands'
  std is their swing, so this asks that a PB between two emotions moves
  between them. The point is drawn anew each epoch, so the exact midpoint
  is one of a continuum of trained points, nothing special.
  The prior's BPTT is damped (`interval_decay`): each step back passes on
  0.97 of the gradient. With the exact gradient, its norm through the 4 s
  rollouts jumped between 5e4 and 9e6 from one epoch to the next and the
  prior's cost did not fall (stand net, seed 0: 5e3-6e4 over epochs
  50-800); damped by 0.9 it fell from 6e4 to 3e3, and the data loss ended
  lower too (2.1e3 against 3.7e3).
  Measured, synthetic data, one thread; midpoints between their parents on
  >= 2 of 3 features, of 10 per seed:
  - Stand midpoints, seeds 0-19: 152/200 (decay 0.97), 164/200 (0.95),
    138/200 (exact gradient); seeds 0-9 without the prior: 47/100. Decay
    0.9 and 0.93 on seeds 0-4: 37 and 41 of 50 (0.95: 43, 0.97: 41).
  - Walk midpoints, seeds 0-19: 200/200 (0.97), 198/200 (0.95), 200/200
    (exact); seeds 0-9 without the prior: 85/100. 0.97 is the setting that
    keeps every walk midpoint.
  - Each trained PB's generated walk, error of each feature against its
    training clips in units of that feature's spread across the five
    emotions (seeds 0-2): 0.02-0.07 (0.02-0.15 exact and without the prior).
  - Case 2 unseen-take accuracy (takes 2-7), seeds 0-9: 1.0 on all ten
    (exact: nine, 0.967 on one; without the prior: mean 0.963).
  - Bandai (real walks), seeds 0-2: leave-one-content-out recognition 0.70,
    0.65, 0.65 and generation midpoints 10, 10, 10 of 10 (exact: 0.60,
    0.65, 0.80 and 9, 9, 9; without the prior: 0.70, 0.65, 0.75 and 8, 7, 7).
  The stand midpoints that still fail are mostly those of the pairs whose
  true interval emotion fails the same check in the synthetic data itself
  (`case_studies.interval_truth_report`: fear+pride fails in expectation;
  sadness+fear, sadness+pride and joy+anger pass on only 5-7 of 10 takes).
  With cap 1 (exact gradient, an earlier version of the prior): walks
  100/100, but stands 53/100. The quiet
  stands (sadness, pride) still either stop or keep moving at 3-9x their
  training motion in the tenth second of a 10 s stand.
  Training takes about twice as long as without the prior: a Case 1 walk
  net 7-9 s instead of 4 s;
* tried for the Case 1 midpoints before the interval prior and dropped (walk
  and stand midpoints between their parents, seeds 0-3 or 0-4, no better
  than the preset without the prior):
  adding the features' standard deviations over time to the PCA layout,
  PCA of the emotion features (speed, arm swing, head and trunk pitch)
  instead, a ring or a flatter (1-D) layout, a frozen layout, PB radius 1
  or 2, a PB-linearity prior pulling one-step predictions at PBs between
  two trained ones towards the blend of theirs (weights 1-50: it constrains
  teacher-forced steps, not the closed loop), L2 on W_pb or a smaller W_pb
  init, weight decay 0.1-10, input noise 0.15 or 0.5, alpha_max 0.95 or 1,
  PB noise 0.03, PB size 4, one PB per sequence, three subjects, four
  training takes or 10 s clips instead of two 5 s takes, training on 2-3 s
  windows of 20 s takes, and noise fed into the closed loop when
  generating. What also helped walks was where generation starts (see
  `generate.start_features`);
* tried with the interval prior (exact gradient, before `interval_decay`)
  for the stand midpoints and dropped (seeds 0-4, stand midpoints between
  their parents on >= 2 of 3 features, of 50; the preset scored 38 then):
  1600 epochs (33), 1600 epochs with the closed-loop ramp over 800 (36),
  each feature's rms change per step as a third statistic of the prior
  (weight 1: 34, 4: 37), the circle PB init (30; walks 45 against 50), a
  cap of 4 with decay 0.95 (36), and a noise-driven closed loop, noise
  of std 0.1 or 0.3 added to every fed-back frame of the prior's rollouts
  and of generation (33, 36). The noise did stop the quiet stands freezing
  (a rollout at a fixed point has zero std, and the std term's gradient
  vanishes there, so the prior cannot restart it), but then they moved
  2-4x their training arm swing, and the midpoints still more than both
  parents;
* a spread prior on the emotion PBs (`pb_repel` 0.3: rho also descends
  0.3 sum_{i<j} 1 / |pb_i - pb_j|^2; the weights do not see it), so two
  emotions' PBs cannot drift onto each other: with it Case 2 accuracy over
  seeds 0-4 was 1.0, 1.0, 1.0, 0.93, 0.97 (min centroid distance 0.40-0.52
  vs 0.09-0.37 without) and walk midpoints 8, 8, 9, 7, 7 of 10;
* input noise (0.3 std, normalised units; targets clean) and a schedule from
  teacher forcing towards closed loop (alpha 0 -> 0.8 over epochs 50-450):
  10 s closed-loop walks then keep the speed, arm and leg swing of their
  training clips; trained up to alpha = 1 the walk net falls to a fixed
  point (no limb motion);
* recognition uses the same closed-loop mix as the end of training (alpha
  0.8) for its error over the window: with teacher forcing (alpha 0, the
  paper) the net reads the posture off its input, the PB carries little
  emotion information and unseen-take accuracy was ~0.45-0.65 on the
  synthetic Kinect data; with the matched mix 0.93-1.0 over seeds. Rate gamma =
  1e-3 for the summed cost, stop threshold 1e-4 (PB units) for 100
  iterations, warm start from the trained centroid with the lowest error.
"""

from __future__ import annotations

import dataclasses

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
            26-joint standing clips, velocity otherwise (walks travel; a
            Kinect torso's position drifts with the camera noise, and on the
            synthetic Kinect stands offsets cut Case 2 unseen-take accuracy
            to 0.80-0.93 over seeds 0-2).
        contacts: the four foot contact channels of the encoding
            (`emosim.model.encoding`): "on", "off", or "auto": on for the
            26-joint view (the upper view has no feet). The network learns the
            stance labels with the pose and generation locks the feet to them
            (`emosim.model.footlock`); the paper's network has no such channels.
    """

    hidden: int = 100
    pb_size: int = 2
    fps: float | None = None
    dtype: str = "float32"
    root: str = "auto"
    contacts: str = "auto"

    def __post_init__(self) -> None:
        if self.hidden < 1 or self.pb_size < 1:
            raise ConfigError(f"hidden={self.hidden}, pb_size={self.pb_size}: expected positive sizes")
        if self.dtype not in ("float32", "float64"):
            raise ConfigError(f"unknown dtype {self.dtype!r}; expected float32 or float64")
        if self.root not in ("velocity", "offset", "auto"):
            raise ConfigError(f"unknown root encoding {self.root!r}; expected velocity, offset or auto")
        if self.contacts not in ("on", "off", "auto"):
            raise ConfigError(f"unknown contacts setting {self.contacts!r}; expected on, off or auto")
        if self.fps is not None and self.fps <= 0:
            raise ConfigError(f"fps={self.fps}: expected a positive rate or None")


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
        grad_clip: max gradient norm (over all weights) per epoch; 0 = none.
        input_noise: std of Gaussian noise added to the network inputs (in
            normalised units) each epoch; targets stay clean. Regularises
            (unseen takes) and makes the closed loop robust to its own errors.
        weight_decay: L2 coefficient added to the weight gradients (not to rho).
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
        seed: seed of the weight init (and of the input noise).
    """

    epochs: int = 1000
    loss: str = "sum"
    weight_rule: str = "paper"
    eta: float = 2.0e-6
    eta_max: float = 1.0e-4
    eta_min: float = 1.0e-8
    xi_plus: float = 1.000001
    xi_minus: float = 0.999999
    adam_lr: float = 3e-3
    m_gamma: float = 0.001
    pb_rule: str = "paper"
    pb_per: str = "sequence"
    pb_lr: float = 3e-2
    pb_init_radius: float = 1.0
    alpha_max: float = 0.0
    alpha_start: int = 0
    alpha_ramp: int = 1
    grad_clip: float = 0.0
    input_noise: float = 0.0
    weight_decay: float = 0.0
    pb_noise: float = 0.0
    pb_repel: float = 0.0
    pb_init: str = "circle"
    interval_prior: float = 0.0
    interval_frames: int = 120
    interval_skip: int = 30
    interval_cap: float = 1.0
    interval_decay: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.loss not in ("sum", "mean"):
            raise ConfigError(f"unknown loss {self.loss!r}; expected sum or mean")
        if self.weight_rule not in ("paper", "adam"):
            raise ConfigError(f"unknown weight_rule {self.weight_rule!r}; expected paper or adam")
        if self.pb_per not in ("sequence", "emotion"):
            raise ConfigError(f"unknown pb_per {self.pb_per!r}; expected sequence or emotion")
        if self.pb_rule not in ("paper", "adam"):
            raise ConfigError(f"unknown pb_rule {self.pb_rule!r}; expected paper or adam")
        if self.pb_init not in ("circle", "features"):
            raise ConfigError(f"unknown pb_init {self.pb_init!r}; expected circle or features")
        if not (0.0 < self.interval_decay <= 1.0):
            raise ConfigError(f"interval_decay={self.interval_decay}: expected a value in (0, 1]")
        if self.interval_prior < 0 or self.interval_cap < 0:
            raise ConfigError(f"interval_prior={self.interval_prior}, interval_cap={self.interval_cap}: expected values >= 0")
        if not (0 <= self.interval_skip < self.interval_frames - 2):
            raise ConfigError(f"interval_skip={self.interval_skip}, interval_frames={self.interval_frames}: "
                              "expected 0 <= interval_skip < interval_frames - 2")
        if self.pb_noise < 0 or self.pb_repel < 0:
            raise ConfigError(f"pb_noise={self.pb_noise}, pb_repel={self.pb_repel}: expected values >= 0")
        if not (0.0 <= self.alpha_max <= 1.0):
            raise ConfigError(f"alpha_max={self.alpha_max}: expected a value in [0, 1]")
        if not (self.eta_min <= self.eta <= self.eta_max):
            raise ConfigError(f"eta={self.eta}: expected eta_min <= eta <= eta_max ({self.eta_min}, {self.eta_max})")
        if self.epochs < 0:
            raise ConfigError(f"epochs={self.epochs}: expected >= 0")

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
    init: str = "centroid"
    stream_iterations: int = 1
    alpha: float = 0.0
    horizon: int = 0
    stream_window: int = 60

    def __post_init__(self) -> None:
        if self.init not in ("centroid", "best"):
            raise ConfigError(f"unknown init {self.init!r}; expected centroid or best")
        if self.window < 2 or self.patience < 1 or self.max_iterations < 1:
            raise ConfigError(f"window={self.window}, patience={self.patience}, max_iterations={self.max_iterations}: expected window >= 2 and positive counts")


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

    @classmethod
    def from_dict(cls, d: dict) -> "Preset":
        """Inverse of `to_dict` (a preset saved before contact channels existed had none: contacts "off")."""
        return cls(name=d["name"], model=ModelConfig(**{"contacts": "off", **d["model"]}), train=TrainConfig(**d["train"]),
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
    """Converges in seconds to a minute on 2 cores for 10 sequences; see the module docstring."""
    return Preset(
        name="fast",
        model=ModelConfig(hidden=100, pb_size=2, fps=30.0),
        train=TrainConfig(epochs=800, loss="sum", weight_rule="adam", adam_lr=1e-3, pb_rule="adam", pb_lr=0.01,
                          pb_per="emotion", m_gamma=0.001, pb_init="features", pb_init_radius=4.0,
                          pb_repel=0.3, alpha_max=0.8, alpha_start=50,
                          alpha_ramp=400, input_noise=0.3, interval_prior=100.0, interval_cap=2.0,
                          interval_decay=0.97),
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
