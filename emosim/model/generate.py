"""Generation mode: closed-loop prediction from initial frame(s) and a chosen PB.

The PB can be a trained one, the midpoint of two trained ones (the paper's
"novel" points), or any point of PB space. The network's predictions are fed
back as its next input, for any number of frames, and the features are
integrated back to a canonical clip by the encoder.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Literal, Sequence

import numpy as np
import torch

from emosim.constants import BONES, NUM_JOINTS, UPPER_BODY_BONES
from emosim.data.clip import Clip
from emosim.data.skeleton import bone_lengths
from emosim.errors import ConfigError, ShapeError
from emosim.limits import check_fps, check_limit
from emosim.model.rnnpb import rho_from_pb
from emosim.model.trained import TrainedRNNPB

__all__ = ["PBTarget", "generate", "generate_features", "pb_points", "pb_targets", "rho_from_pb", "enforce_bone_lengths", "start_features"]


def enforce_bone_lengths(positions: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """Rigid skeleton: every bone set to its length, keeping its direction, from the root outwards.

    Args:
        positions: (T, J, 3) metres (26-joint or 9-joint view).
        lengths_m: (B,) bone lengths in the view's `BONES` order.
    Returns:
        (T, J, 3) positions with the root unchanged and exact bone lengths.
    """
    pos = np.asarray(positions, dtype=np.float64)
    bones = BONES if pos.shape[1] == NUM_JOINTS else UPPER_BODY_BONES
    if len(lengths_m) != len(bones):
        raise ShapeError("bone lengths", f"({len(bones)},)", np.shape(lengths_m))
    out = pos.copy()
    done = {c for _, c in bones} ^ set(range(pos.shape[1]))  # the root
    pending = list(enumerate(bones))
    while pending:  # parents before children (the upper view is not index-ordered)
        rest = []
        for k, (p, c) in pending:
            if p not in done:
                rest.append((k, (p, c)))
                continue
            d = pos[:, c] - pos[:, p]
            n = np.linalg.norm(d, axis=-1, keepdims=True)
            out[:, c] = out[:, p] + lengths_m[k] * d / np.maximum(n, 1e-9)
            done.add(c)
        pending = rest
    return out


def start_features(model: TrainedRNNPB, pb: np.ndarray) -> np.ndarray:
    """(1, D) the default first frame for a PB: a training start pose, blended along PB space.

    Each emotion contributes the first frame of its first training sequence.
    The PB is projected onto the nearest segment between two emotion
    centroids, at fraction s along it, and the two start frames are blended
    with weights 1 - s and s: a trained PB starts from its own training start
    pose, the midpoint of two emotions from the blend of theirs. (Starting a
    midpoint from the pose of whichever trained PB is nearest put diagonal
    midpoints in a third emotion's basin: synthetic Case 1 walk midpoints
    between their parents on >= 2 of 3 features, seeds 0-4, 39/50 that way,
    46/50 with the blend.)
    """
    names, cents = model.centroids()
    first = np.stack([model.initial_features[model.emotions.index(n)] for n in names])
    if len(names) == 1:
        return first[:1]
    best = (np.inf, 0, 0, 0.0)
    for i, j in itertools.combinations(range(len(names)), 2):
        seg = cents[j] - cents[i]
        s = float(np.clip(np.dot(pb - cents[i], seg) / max(float(np.dot(seg, seg)), 1e-12), 0.0, 1.0))
        d = float(np.linalg.norm(pb - (cents[i] + s * seg)))
        if d < best[0] - 1e-12:
            best = (d, i, j, s)
    _, i, j, s = best
    return ((1.0 - s) * first[i] + s * first[j])[None]


def _initial(model: TrainedRNNPB, pb: np.ndarray, init: np.ndarray | Clip | None) -> np.ndarray:
    """(k, D) normalised initial frames."""
    if init is None:
        if model.initial_features is None:
            return np.zeros((1, model.encoder.dim))
        return start_features(model, pb)
    if isinstance(init, Clip):
        return model.encoder.encode(init)
    arr = np.atleast_2d(np.asarray(init, dtype=np.float64))
    if arr.shape[1] != model.encoder.dim:
        raise ShapeError("initial features", f"(k, {model.encoder.dim})", arr.shape)
    return arr


def generate_features(model: TrainedRNNPB, pb: np.ndarray, n_frames: int,
                      init: np.ndarray | Clip | None = None) -> np.ndarray:
    """Closed-loop normalised features (n_frames, D) for one PB (P,) (see `generate`)."""
    pb = np.asarray(pb, dtype=np.float64).reshape(-1)
    if pb.shape != (model.net.pb_size,):
        raise ShapeError("PB", f"({model.net.pb_size},)", pb.shape)
    x0 = _initial(model, pb, init)
    x = torch.as_tensor(x0, dtype=model.net.dtype).unsqueeze(1)
    rho = torch.as_tensor(rho_from_pb(pb)).reshape(1, -1)
    out = model.net.generate(x, rho, max(int(n_frames), x.shape[0]))
    return out[:, 0].double().numpy()[: int(n_frames)]


def generate(model: TrainedRNNPB, pb: np.ndarray, seconds: float, init: np.ndarray | Clip | None = None,
             out_fps: float | None = None, emotion: str | None = None, rigid: bool = True,
             foot_lock: bool = True, warmup_s: float = 0.0) -> Clip:
    """A clip of `seconds` generated in closed loop from a PB.

    Args:
        model: a trained network.
        pb: (P,) PB activation in (0, 1)^P.
        seconds: length of the clip (frames = seconds * model rate + 1).
        init: initial frames: None (`start_features`: a training start pose,
            blended between two emotions' for PBs between them), a Clip (all
            its frames are fed teacher-forced first) or normalised features (k, D).
        out_fps: resample the result to this rate (e.g. 120 Hz); default the model rate.
        emotion: label of the returned clip (default: nearest trained emotion).
        rigid: set every bone to the training clips' mean length (the network
            predicts joints independently, so its bones stretch by a few %).
        foot_lock: for a network with contact channels, lock the feet to them
            (`emosim.model.footlock`; the clip carries them as `contacts`).
            False is the path without contacts, kept for comparison: the clip
            is the network's joints alone and carries no contacts (the
            retargeter then detects stance on it).
        warmup_s: generate this much longer and drop it from the start (the transient from
            the borrowed start pose onto the PB's own attractor, which the midpoint check
            and the round trip already leave out); the rest is turned and moved back to the
            origin, facing +X (heights kept). 0: the clip starts at the start pose. Case 1
            seed 0 walk midpoints in physics (balance, 4 s at 60 Hz, lock on): the three
            that fall or lose tracking from t = 0 (joy+sadness at 0.25 s, joy+anger,
            sadness+anger) complete with 1 s dropped, root-relative 19.8-25.6 mm.
    Returns:
        A Clip in the model's view, starting at the origin facing +X.
    """
    if not np.isfinite(seconds) or seconds <= 0:
        raise ConfigError(f"seconds={seconds}: expected a positive length")
    if out_fps is not None and not (np.isfinite(out_fps) and out_fps > 0):
        raise ConfigError(f"out_fps={out_fps}: expected a positive frame rate")
    if not (np.isfinite(warmup_s) and warmup_s >= 0):
        raise ConfigError(f"warmup_s={warmup_s}: expected a length >= 0 (s)")
    if warmup_s > 0:
        whole = generate(model, pb, seconds + warmup_s, init, out_fps, emotion, rigid, foot_lock)
        rest = whole.frames(int(round(warmup_s * whole.fps)))
        turned = rest.canonicalise().positions  # about z and along xy: its heights are rest's, less a floor shift
        return rest.replace(positions=np.concatenate([turned[..., :2], rest.positions[..., 2:]], axis=-1))
    check_limit("max_seconds", float(seconds), "generate: seconds")
    rate = float(out_fps or model.encoder.fps)
    check_fps(rate, "generate: fps")
    check_limit("max_frames", int(seconds * max(rate, model.encoder.fps)) + 1,
                f"generate: frames ({seconds:g} s at {rate:g} fps)")
    n = int(round(seconds * model.encoder.fps)) + 1
    feats = generate_features(model, pb, n, init)
    if emotion is None:
        emotion = model.classify(np.asarray(pb, dtype=np.float64)[None])[0][0]
    clip = model.encoder.decode(feats, emotion=emotion, behaviour=model.behaviour, subject="rnnpb",
                                source="rnnpb")
    if not (foot_lock and model.encoder.contacts):
        clip = clip.replace(contacts=None)
        if rigid and model.bone_lengths_m is not None:
            clip = clip.replace(positions=enforce_bone_lengths(clip.positions, model.bone_lengths_m))
        return clip.resample(out_fps) if out_fps else clip
    from emosim.model.footlock import lock_clip

    # locked at the output rate, so the bones and the planted feet are exact in what is returned
    values = model.encoder.contact_values(feats)
    if out_fps:
        t_old = np.arange(clip.n_frames) / clip.fps
        clip = clip.resample(out_fps)
        t_new = np.arange(clip.n_frames) / clip.fps
        values = np.stack([np.interp(t_new, t_old, v) for v in values.T], axis=1)
    lengths = model.bone_lengths_m if model.bone_lengths_m is not None else bone_lengths(clip.positions).mean(0)
    if rigid:
        clip = clip.replace(positions=enforce_bone_lengths(clip.positions, lengths))
    return lock_clip(clip, values, lengths, model.encoder.contact_floor_m)


#: What a PB point is: a trained emotion's centroid, the midpoint of two, or a given mixture.
PBKind = Literal["trained", "midpoint", "mixture"]


@dataclasses.dataclass(frozen=True, eq=False)
class PBTarget:
    """A named PB point and what it is.

    Attributes:
        name: "joy", "joy+sadness" (midpoint) or "pb_0.30_0.70" (mixture).
        pb: (P,) the point.
        kind: "trained", "midpoint" or "mixture".
    """

    name: str
    pb: np.ndarray
    kind: PBKind


def pb_points(model: TrainedRNNPB, spec: str | Sequence[float]) -> list[PBTarget]:
    """Named PB points with their kind: "trained" (one per emotion centroid), "midpoints" (every pair),
    or "X,Y" (one mixture)."""
    names, cents = model.centroids()
    if isinstance(spec, str) and spec == "trained":
        return [PBTarget(n, c, "trained") for n, c in zip(names, cents)]
    if isinstance(spec, str) and spec == "midpoints":
        return [PBTarget(f"{names[i]}+{names[j]}", 0.5 * (cents[i] + cents[j]), "midpoint")
                for i, j in itertools.combinations(range(len(names)), 2)]
    try:
        vals = [float(v) for v in (spec.split(",") if isinstance(spec, str) else spec)]
    except ValueError:
        raise ConfigError(f"unknown PB spec {spec!r}; expected trained, midpoints or comma-separated numbers") from None
    if len(vals) != model.net.pb_size or not all(0.0 < v < 1.0 for v in vals):
        raise ConfigError(f"PB {vals}: expected {model.net.pb_size} values in (0, 1)")
    return [PBTarget("pb_" + "_".join(f"{v:.2f}" for v in vals), np.array(vals), "mixture")]


def pb_targets(model: TrainedRNNPB, spec: str | Sequence[float]) -> list[tuple[str, np.ndarray]]:
    """Named PB points: "trained" (one per emotion centroid), "midpoints" (every pair), or "X,Y".

    Returns:
        [(name, pb (P,)), ...], names like "joy" or "joy+sadness" or "pb_0.30_0.70"
        (`pb_points` gives them with their kind).
    """
    return [(t.name, t.pb) for t in pb_points(model, spec)]
