"""Learning mode: full-batch BPTT over all sequences of one behaviour.

Weights follow the paper's adaptive-rate rule (or Adam in the `fast` preset):

    sigma_ij = dC/dw_ij(e-1) * dC/dw_ij(e)
    eta_ij  <- min(eta_ij xi+, eta_max) if sigma > 0; max(eta_ij xi-, eta_min) if sigma < 0
    w_ij    <- w_ij - eta_ij dC/dw_ij

Each sequence's PB internal value follows the paper's PB rule

    rho_i <- rho_i + gamma_i sum_t delta_i(t),   gamma_i = M_gamma |mean_t delta_i(t)|

where delta_i(t) = -dC/drho_i through time step t (the error back-propagated
to the PB unit), so sum_t delta_i = -dC/drho_i.

Two optional PB regularisers (`TrainConfig.pb_repel`, `pb_noise`; the paper
preset uses neither): a spread prior added to the cost rho descends (not the
weights), and Gaussian noise on each sequence's PB in the forward pass.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import signal
import threading
import time
from typing import Callable, Sequence

import numpy as np
import torch

from emosim.data.clip import Clip
from emosim.data.skeleton import bone_lengths
from emosim.errors import DataError, ModelError
from emosim.model.config import Preset, TrainConfig
from emosim.model.encoding import Encoder, pose_feature_indices
from emosim.model.rnnpb import PARAM_NAMES, RNNPB, rho_from_pb
from emosim.model.trained import TrainedRNNPB, torch_dtype
from emosim.model.windows import fit_noise, prepare_batch

__all__ = ["TrainState", "TrainResult", "StopOnSignals", "train", "prepare_batch", "initial_rho", "feature_rho"]


@dataclasses.dataclass
class TrainState:
    """Optimiser state, so training can resume exactly.

    Attributes:
        epoch: epochs done.
        eta: per-weight rates (paper rule) by parameter name.
        prev_grad: previous epoch's gradients (paper rule).
        adam_m, adam_v: Adam moments of the weights (weight_rule "adam").
        pb_m, pb_v: Adam moments of rho (pb_rule "adam").
        history: cost after each epoch.
        rng: states (uint8 tensors) of the input-noise, PB-noise and
            interval-prior generators after the last epoch, by name, so a
            resumed run draws what the uninterrupted one would have.
    """

    epoch: int = 0
    eta: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)
    prev_grad: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)
    adam_m: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)
    adam_v: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)
    pb_m: torch.Tensor | None = None
    pb_v: torch.Tensor | None = None
    history: list[float] = dataclasses.field(default_factory=list)
    rng: dict[str, torch.Tensor] = dataclasses.field(default_factory=dict)

    def state_dict(self) -> dict:
        """Tensors and plain types only."""
        d = {"epoch": self.epoch, "history": torch.tensor(self.history, dtype=torch.float64),
             "rng": {k: v.clone() for k, v in self.rng.items()}}
        for name in ("eta", "prev_grad", "adam_m", "adam_v"):
            d[name] = {k: v.clone() for k, v in getattr(self, name).items()}
        for name in ("pb_m", "pb_v"):
            if getattr(self, name) is not None:
                d[name] = getattr(self, name).clone()
        return d

    @classmethod
    def from_state_dict(cls, d: dict) -> "TrainState":
        """Inverse of `state_dict`."""
        return cls(epoch=int(d["epoch"]), history=[float(v) for v in d["history"]],
                   eta=dict(d["eta"]), prev_grad=dict(d["prev_grad"]),
                   adam_m=dict(d["adam_m"]), adam_v=dict(d["adam_v"]),
                   pb_m=d.get("pb_m"), pb_v=d.get("pb_v"), rng=dict(d.get("rng", {})))


@dataclasses.dataclass
class TrainResult:
    """What `train` returns: the model, its optimiser state and timings.

    `stopped` is True when `stop()` ended the run before its last epoch (the
    likelihood model is then not refitted; a resumed run fits it).
    """

    model: TrainedRNNPB
    state: TrainState
    seconds: float
    final_loss: float
    stopped: bool = False


class StopOnSignals:
    """Within `with`: the first SIGINT or SIGTERM asks for a stop (call the object: True once asked).

    A second signal acts as it did before (Ctrl-C twice still interrupts at
    once); an ignored one stays ignored. Outside the main thread, where
    Python cannot catch signals, it never asks.

        with StopOnSignals() as stop:
            result = train(clips, preset, stop=stop)
    """

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)):
        self.signals = signals
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum: int, frame) -> None:
        self.signum = signum
        self._restore()

    def _restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def __enter__(self) -> "StopOnSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                previous = signal.getsignal(sig)
                if previous is not signal.SIG_IGN:  # an ignored signal (nohup, a background job) stays ignored
                    self._previous[sig] = previous
                    signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        self._restore()


def initial_rho(n: int, pb_size: int, radius: float, seed: int) -> torch.Tensor:
    """Initial rho (n, P) float64: spread on a circle (P = 2) or random directions, radius `radius`.

    Spreading the starts keeps the PBs from collapsing onto one value early,
    when every sequence's PB sees nearly the same back-propagated error.
    """
    g = torch.Generator().manual_seed(int(seed) + 7919)
    if pb_size == 2:
        # Evenly spaced, in a seeded random order: the training order (often
        # grouped by emotion) must not decide which PBs start as neighbours.
        phase = float(torch.rand(1, generator=g)) * 2 * math.pi
        slots = torch.randperm(n, generator=g).to(torch.float64)
        ang = phase + 2 * math.pi * slots / max(n, 1)
        return radius * torch.stack([torch.cos(ang), torch.sin(ang)], 1)
    v = torch.randn(n, pb_size, generator=g, dtype=torch.float64)
    return radius * v / v.norm(dim=1, keepdim=True).clamp_min(1e-9)


def feature_rho(feats: Sequence[np.ndarray], groups: torch.Tensor, pb_size: int, radius: float) -> torch.Tensor:
    """Initial rho (n_groups, P) float64 from the data: PCA of each group's mean normalised features.

    Groups whose motions are alike start close together, so the PB layout
    follows the motions' own similarity (features of one group lie between
    those of its neighbours) instead of an arbitrary order on a circle. The
    points are centred and scaled so the farthest lies at `radius`.
    """
    n = int(groups.max()) + 1
    mean = np.stack([np.concatenate([f for f, g in zip(feats, groups.tolist()) if g == k]).mean(0) for k in range(n)])
    mean -= mean.mean(0)
    _, _, vt = np.linalg.svd(mean, full_matrices=False)
    z = np.zeros((n, pb_size))
    k = min(pb_size, vt.shape[0])
    z[:, :k] = mean @ vt[:k].T
    z -= z.mean(0)
    scale = np.linalg.norm(z, axis=1).max()
    return torch.from_numpy(radius * z / max(scale, 1e-12))


def _adam_step(g: torch.Tensor, m: torch.Tensor, v: torch.Tensor, step: int, lr: float,
               b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8) -> torch.Tensor:
    """Adam: update the moments m, v in place with gradient g; return the step to subtract."""
    m.mul_(b1).add_(g, alpha=1 - b1)
    v.mul_(b2).addcmul_(g, g, value=1 - b2)
    return lr * (m / (1 - b1 ** step)) / ((v / (1 - b2 ** step)).sqrt() + eps)


def _grad_norm(grads: dict[str, torch.Tensor]) -> float:
    """Euclidean norm of all gradient tensors together."""
    return math.sqrt(sum(float((g * g).sum()) for g in grads.values()))


def _repel_grad(rho: torch.Tensor, weight: float) -> torch.Tensor:
    """d/drho of weight * sum_{i<j} 1 / (|pb_i - pb_j|^2 + 1e-4), pb = sigmoid(rho) (the spread prior)."""
    pb = torch.sigmoid(rho)
    diff = pb[:, None, :] - pb[None, :, :]  # (G, G, P)
    d2 = (diff * diff).sum(-1) + 1e-4
    d2.fill_diagonal_(float("inf"))
    g_pb = (-2.0 * weight * diff / (d2 * d2)[..., None]).sum(1)
    return g_pb * pb * (1.0 - pb)


def _emotion_stats(x: torch.Tensor, lengths: torch.Tensor, emotion_of: np.ndarray, n_emotions: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-emotion mean and std over time (E, D) of the normalised features of its sequences."""
    xs = x.double().numpy()
    mu, sd = [], []
    for e in range(n_emotions):
        frames = np.concatenate([xs[: int(lengths[b]), b] for b in range(x.shape[1]) if emotion_of[b] == e])
        mu.append(frames.mean(0))
        sd.append(frames.std(0))
    return np.stack(mu), np.stack(sd)


#: Joints whose pose features a standing network's interval prior weights by `TrainConfig.interval_stand_hand_weight`.
HAND_JOINTS: tuple[str, ...] = ("RightForearm", "RightHand", "RightHandTip", "LeftForearm", "LeftHand", "LeftHandTip")


def interval_std_weight(encoder: Encoder, behaviour: str | None, tc: TrainConfig) -> np.ndarray:
    """Per-feature weights of the interval prior's std term: `tc.interval_stand_hand_weight` on a
    standing network's forearms, hands and hand tips (HAND_JOINTS), 1 elsewhere and for every other behaviour."""
    w = np.ones(encoder.dim)
    if behaviour == "stand":
        w[pose_feature_indices(encoder.view, HAND_JOINTS)] = tc.interval_stand_hand_weight
    return w


def interval_prior_grads(net: RNNPB, pb: np.ndarray, x0: np.ndarray, mu: np.ndarray, sd: np.ndarray,
                         tc: TrainConfig, gen: torch.Generator, std_weight: np.ndarray | None = None
                         ) -> tuple[float, dict[str, torch.Tensor]]:
    """The interval prior's cost and weight gradients: closed-loop statistics blend along PB space.

    For every pair of emotions (i, j), the PB at a random fraction
    s ~ U(0.25, 0.75) of the way from PB_i to PB_j, and every emotion's own
    PB (s = 0), is generated in closed loop (alpha 1, from the same blend of
    the two emotions' first frames, as `generate` starts it) for
    `tc.interval_frames` frames. Past the first `tc.interval_skip`, the
    rollout's per-feature mean and std over time are pulled towards the same
    blend of the two emotions' training means and stds:

        C = interval_prior / 2 * sum_rollouts sum_d (mean_d - mu*_d)^2 + w_d (std_d - sd*_d)^2

    with w_d = `std_weight[d]` (1 when it is None; `train` gives a standing
    network's forearms, hands and hand tips `tc.interval_stand_hand_weight`).

    In normalised features the time mean of the root velocity is the walking
    speed, the mean pose holds the head pitch, and the hands' std is their
    swing, so this asks that a PB between two emotions moves between them,
    and that each emotion's own closed loop keeps its training statistics.
    The gradient is damped BPTT when `tc.interval_decay` < 1 (each step back
    passes on that fraction; exact at 1).

    Args:
        net: the network (weights are read, not changed).
        pb: (E, P) emotion PBs (the gradient does not reach them).
        x0: (E, D) each emotion's first training frame.
        mu, sd: (E, D) each emotion's feature means and stds over time.
        tc: the training settings (interval_prior, interval_frames, interval_skip, interval_decay).
        gen: the generator of the fractions s.
        std_weight: (D,) weights of the std term per feature, or None for all 1.
    Returns:
        (cost, gradients by weight name); (0.0, {}) with fewer than two emotions.
    """
    E = pb.shape[0]
    pairs = list(itertools.combinations(range(E), 2))
    if not pairs:
        return 0.0, {}
    s = np.concatenate([0.25 + 0.5 * torch.rand(len(pairs), generator=gen, dtype=torch.float64).numpy(), np.zeros(E)])
    i = np.array([a for a, _ in pairs] + list(range(E)))
    j = np.array([b for _, b in pairs] + list(range(E)))
    w = s[:, None]
    rho = torch.from_numpy(rho_from_pb((1 - w) * pb[i] + w * pb[j])).to(net.dtype)
    xm = np.zeros((tc.interval_frames, len(i), x0.shape[1]))
    xm[0] = (1 - w) * x0[i] + w * x0[j]
    xm = torch.from_numpy(xm).to(net.dtype)
    mu_t, sd_t = (1 - w) * mu[i] + w * mu[j], (1 - w) * sd[i] + w * sd[j]
    skip = tc.interval_skip
    std_weight = np.ones(x0.shape[1]) if std_weight is None else np.asarray(std_weight, dtype=float)

    def moments_cost(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-rollout cost and dC/dY of the predictions Y (T - 1, rollouts, D)."""
        seg = Y[skip:]
        n = seg.shape[0]
        mean = seg.mean(0)
        std = np.sqrt(((seg - mean) ** 2).mean(0) + 1e-12)  # smooth at 0: d std / d seg = (seg - mean) / (n std)
        per = 0.5 * tc.interval_prior * ((mean - mu_t) ** 2 + std_weight * (std - sd_t) ** 2).sum(1)
        g = np.zeros_like(Y)
        g[skip:] = tc.interval_prior * ((mean - mu_t) / n + std_weight * (std - sd_t) * (seg - mean) / (n * std))
        return per, g

    cost, grads, _, _ = net.loss_and_grads(xm, rho, 1.0, output_grad=moments_cost, bptt_decay=tc.interval_decay)
    return cost, grads


def _check_clips(clips: Sequence[Clip]) -> list[str]:
    if not clips:
        raise DataError("train: no clips given")
    missing = [c.source or c.name for c in clips if c.emotion is None]
    if missing:
        raise DataError(f"train: clips without an emotion label: {missing[:3]}")
    behaviours = {c.behaviour for c in clips}
    if len(behaviours) > 1:
        raise DataError(f"train: one network per behaviour; got clips of {sorted(map(str, behaviours))}")
    return [c.emotion for c in clips]


def train(clips: Sequence[Clip], preset: Preset, *, view: str | None = None, epochs: int | None = None,
          resume: tuple[TrainedRNNPB, TrainState] | None = None, progress: bool = False,
          callback: Callable[[int, float], None] | None = None,
          checkpoint: Callable[[TrainedRNNPB, TrainState], None] | None = None,
          checkpoint_every: int = 0, checkpoint_seconds: float = 0.0,
          stop: Callable[[], bool] | None = None) -> TrainResult:
    """Train one RNNPB on all clips of one behaviour (one PB per clip).

    Args:
        clips: labelled clips of one behaviour; each owns one PB.
        preset: resolved configuration (model, train, recognition).
        view: "full" or "upper" (default: the clips' view).
        epochs: epochs to run now (default: preset.train.epochs minus those done).
        resume: (model, state) from a checkpoint to continue; `clips` must be
            the same sequences in the same order.
        progress: show a tqdm bar on stderr.
        callback: called as callback(epoch, cost) after every epoch.
        checkpoint: called as checkpoint(model, state) every `checkpoint_every`
            epochs and/or after `checkpoint_seconds` of training since the last
            call (0 = not by that rule), never after the last epoch (the caller
            saves the result). What it saves resumes exactly: `resume` from it
            ends where the uninterrupted run does.
        stop: polled after every epoch; True ends the run there (`stopped` in
            the result), e.g. a `StopOnSignals`.
    """
    emotions = _check_clips(clips)
    tc, mc = preset.train, preset.model
    dtype = torch_dtype(mc.dtype)
    # PB groups: one row per sequence, or one per emotion (rows of a group stay equal).
    if tc.pb_per == "emotion":
        names = list(dict.fromkeys(emotions))
        groups = torch.tensor([names.index(e) for e in emotions])
    else:
        groups = torch.arange(len(clips))
    n_groups = int(groups.max()) + 1
    if resume is not None and resume[1] is None:
        raise ModelError("resume: the checkpoint has no optimiser state (it was not written by training); "
                         "train a new model instead")
    if resume is None:
        view = view or clips[0].view
        src = [c.upper() if view == "upper" else c for c in clips]
        if mc.fps is not None:
            src = [c.resample(mc.fps) for c in src]
        root = mc.root
        if root == "auto":
            root = "offset" if view == "full" and clips[0].behaviour == "stand" else "velocity"
        encoder = Encoder.fit(src, view, root=root, contacts=mc.contacts == "on" or (mc.contacts == "auto" and view == "full"))
        net = RNNPB(encoder.dim, mc.hidden, mc.pb_size, seed=tc.seed, dtype=dtype)
        if tc.pb_init == "features":
            rho0 = feature_rho([encoder.encode(c) for c in src], groups, mc.pb_size, tc.pb_init_radius)
        else:
            rho0 = initial_rho(n_groups, mc.pb_size, tc.pb_init_radius, tc.seed)
        model = TrainedRNNPB(net=net, encoder=encoder, preset=preset, rho=rho0[groups],
                             emotions=list(emotions), takes=[c.take for c in clips],
                             subjects=[c.subject for c in clips], behaviour=clips[0].behaviour,
                             initial_features=np.stack([encoder.encode(c)[0] for c in src]),
                             bone_lengths_m=np.mean([bone_lengths(c.positions).mean(0) for c in src], axis=0))
        state = TrainState()
    else:
        model, state = resume
        if len(clips) != len(model.emotions) or list(emotions) != list(model.emotions):
            raise DataError("resume: the clips must be the checkpoint's training sequences, in order "
                            f"(checkpoint: {len(model.emotions)} clips {model.emotions[:5]}...)")
        model.net.to(dtype)
        encoder, net = model.encoder, model.net
    n_epochs = max(0, tc.epochs - state.epoch) if epochs is None else int(epochs)

    x, mask, lengths = prepare_batch(encoder, clips, dtype)
    first = torch.tensor([int((groups == g).nonzero()[0]) for g in range(n_groups)])
    rho_g = model.rho[first].clone()
    steps = torch.zeros(n_groups, 1, dtype=torch.float64).index_add_(
        0, groups, (lengths - 1).to(torch.float64).reshape(-1, 1))
    params = net.params
    if tc.weight_rule == "paper" and not state.eta:
        state.eta = {k: torch.full_like(v, tc.eta) for k, v in params.items()}
    if tc.weight_rule == "adam" and not state.adam_m:
        state.adam_m = {k: torch.zeros_like(v) for k, v in params.items()}
        state.adam_v = {k: torch.zeros_like(v) for k, v in params.items()}
    if tc.pb_rule == "adam" and state.pb_m is None:
        state.pb_m = torch.zeros_like(rho_g)
        state.pb_v = torch.zeros_like(rho_g)

    it = range(state.epoch, state.epoch + n_epochs)
    if progress:
        from emosim.progress import progress as bar

        it = bar(it, desc=f"train {model.behaviour or ''} {encoder.view}", total=n_epochs, unit="epoch")
    t0 = last_checkpoint = time.perf_counter()
    stopped = False
    last_epoch = state.epoch + n_epochs
    cost = float("nan")
    noise_gen = torch.Generator().manual_seed(int(tc.seed) + 104729 + state.epoch)
    pb_gen = torch.Generator().manual_seed(int(tc.seed) + 15485863 + state.epoch)
    interval_gen = torch.Generator().manual_seed(int(tc.seed) + 32452843 + state.epoch)
    gens = {"input_noise": noise_gen, "pb_noise": pb_gen, "interval": interval_gen}
    for name, gen in gens.items():  # a resumed run carries on each stream where it stopped
        if name in state.rng:
            gen.set_state(state.rng[name])
    if tc.interval_prior > 0:  # the prior works on emotions, whatever owns a PB
        emo_names = list(dict.fromkeys(emotions))
        emotion_of = np.array([emo_names.index(e) for e in emotions])
        emo_mu, emo_sd = _emotion_stats(x, lengths, emotion_of, len(emo_names))
        emo_x0 = np.stack([x[0, int(np.argmax(emotion_of == k))].double().numpy() for k in range(len(emo_names))])
        std_weight = interval_std_weight(encoder, model.behaviour, tc)
    for epoch in it:
        alpha = tc.alpha(epoch)
        rho_in = rho_g[groups]
        if tc.pb_noise > 0:  # per sequence, in PB units: the net sees a neighbourhood of each PB
            pb_in = torch.sigmoid(rho_in) + tc.pb_noise * torch.randn(rho_in.shape, generator=pb_gen, dtype=torch.float64)
            pb_in = pb_in.clamp(1e-4, 1 - 1e-4)
            rho_in = torch.log(pb_in / (1 - pb_in))
        if tc.input_noise > 0:
            # drawn in the model's dtype: a float64 draw cast down took a third of a float32 epoch
            xin = torch.randn(x.shape, generator=noise_gen, dtype=dtype).mul_(tc.input_noise).add_(x)
            cost, grads, drho, _ = net.loss_and_grads(xin, rho_in.to(dtype), alpha, loss=tc.loss,
                                                      mask=mask, target=x[1:])
        else:
            cost, grads, drho, _ = net.loss_and_grads(x, rho_in.to(dtype), alpha, loss=tc.loss, mask=mask)
        if tc.interval_prior > 0 and epoch >= tc.alpha_start:
            pb_rows = torch.sigmoid(rho_g[groups]).numpy()
            emo_pb = np.stack([pb_rows[emotion_of == k].mean(0) for k in range(len(emo_names))])
            _, g_int = interval_prior_grads(net, emo_pb, emo_x0, emo_mu, emo_sd, tc, interval_gen, std_weight=std_weight)
            if g_int and tc.interval_cap > 0:  # the prior may not outweigh the data
                n_data = _grad_norm(grads)
                n_int = _grad_norm(g_int)
                if n_int > tc.interval_cap * n_data:
                    g_int = {k: g * (tc.interval_cap * n_data / n_int) for k, g in g_int.items()}
            if g_int:
                grads = {k: g + g_int[k] for k, g in grads.items()}
        if not math.isfinite(cost):
            raise ModelError(f"training diverged at epoch {epoch} (cost {cost}); lower the learning rate")
        # ---- weights
        if tc.weight_rule == "paper":
            for k in PARAM_NAMES:
                g = grads[k]
                if k in state.prev_grad:
                    sigma = g * state.prev_grad[k]
                    eta = state.eta[k]
                    eta = torch.where(sigma > 0, (eta * tc.xi_plus).clamp_max(tc.eta_max),
                                      torch.where(sigma < 0, (eta * tc.xi_minus).clamp_min(tc.eta_min), eta))
                    state.eta[k] = eta
                params[k] -= state.eta[k] * g
                state.prev_grad[k] = g.clone()
        else:
            for k in PARAM_NAMES:
                params[k] -= _adam_step(grads[k], state.adam_m[k], state.adam_v[k], state.epoch + 1, tc.adam_lr)
        # ---- PB (self-organising; delta = -dC/drho summed over the sequence)
        g_rho = torch.zeros_like(rho_g).index_add_(0, groups, drho.to(torch.float64))
        if tc.pb_repel > 0 and n_groups > 1:
            g_rho += _repel_grad(rho_g, tc.pb_repel)
        if tc.pb_rule == "paper":
            delta_sum = -g_rho
            gamma = tc.m_gamma * (delta_sum / steps).abs()
            rho_g += gamma * delta_sum
        else:
            rho_g -= _adam_step(g_rho, state.pb_m, state.pb_v, state.epoch + 1, tc.pb_lr)
        model.rho = rho_g[groups].clone()
        state.epoch += 1
        state.history.append(cost)
        state.rng = {name: gen.get_state() for name, gen in gens.items()}
        if callback is not None:
            callback(epoch, cost)
        if stop is not None and stop() and state.epoch < last_epoch:
            stopped = True
            break
        if checkpoint is not None and state.epoch < last_epoch:
            now = time.perf_counter()
            if ((checkpoint_every > 0 and state.epoch % checkpoint_every == 0)
                    or (checkpoint_seconds > 0 and now - last_checkpoint >= checkpoint_seconds)):
                checkpoint(model, state)
                last_checkpoint = time.perf_counter()
    if stopped:
        return TrainResult(model=model, state=state, seconds=time.perf_counter() - t0, final_loss=cost, stopped=True)
    # Eq. 1's noise model, on the clean training sequences (a resumed run refits it; its temperature is kept)
    noise = fit_noise(model, clips)
    if model.likelihood is not None:
        noise = noise.replace(temperature=model.likelihood.temperature, pb_mode=model.likelihood.pb_mode,
                              n_validation=model.likelihood.n_validation)
    model.likelihood = noise
    return TrainResult(model=model, state=state, seconds=time.perf_counter() - t0, final_loss=cost)
