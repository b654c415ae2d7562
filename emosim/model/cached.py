"""Networks trained once and kept on disk, under $EMOSIM_CACHE/models keyed by everything that changes them.

`train_cached` trains any clips with any preset, or loads the network a
previous call with the same data and config saved (the demo's networks and
the Express-v0 recogniser). `synthetic_model` is what a command uses when the user names no checkpoint
(`emosim mirror`): the `fast` preset on the synthetic performer s2's takes
0 and 1 of every emotion, its posterior's temperatures (batch and stream)
fitted on takes 4 and 5, saved under $EMOSIM_CACHE/models keyed by everything that changes it.
"""

from __future__ import annotations

import hashlib

import numpy as np

from emosim.constants import EMOTIONS
from emosim.data.clip import Clip
from emosim.model.config import Preset
from emosim.model.trained import TrainedRNNPB

__all__ = ["synthetic_model", "train_cached", "clips_digest", "SYNTHETIC_TRAIN_TAKES", "SYNTHETIC_VALIDATION_TAKES"]

#: Takes the cached synthetic networks learn from, and those their temperature is fitted on.
SYNTHETIC_TRAIN_TAKES: tuple[int, ...] = (0, 1)
SYNTHETIC_VALIDATION_TAKES: tuple[int, ...] = (4, 5)

_VERSION = 2  # bump when training or calibration changes what a cached file holds (2: the "switch" stream temperature)
_TRAIN_CACHED_VERSION = 1  # the same, for `train_cached`


def clips_digest(clips: list[Clip]) -> str:
    """16 hex digits of a hash of the clips' positions, rates and labels (the cache key's data part)."""
    h = hashlib.sha256()
    for c in clips:
        h.update(np.ascontiguousarray(c.positions, dtype=np.float64).tobytes())
        h.update(f"{c.fps}|{c.emotion}|{c.behaviour}|{c.subject}|{c.take}".encode())
    return h.hexdigest()[:16]


def train_cached(clips: list[Clip], preset: Preset, view: str | None = None, use_cache: bool = True,
                 name: str = "model") -> tuple[TrainedRNNPB, dict]:
    """Train an RNNPB, or load it from the cache when the same data and config were trained before.

    Args:
        clips: the training sequences.
        preset: the model and training config.
        view: "full", "upper" or None (the clips' own).
        use_cache: read the cache (the trained network is written either way).
        name: the checkpoint file's prefix.
    Returns:
        (model, info) where info has cached, checkpoint, train_seconds, final_loss.
    """
    from emosim.cache import cache_dir, cache_key
    from emosim.model.checkpoint import load_checkpoint, save_checkpoint
    from emosim.model.train import train

    key = cache_key("rnnpb", _TRAIN_CACHED_VERSION, clips_digest(clips), preset.training_dict(clips[0].behaviour if clips else None),
                    view)
    path = cache_dir("models") / f"{name}_{key}.pt"
    if use_cache and path.is_file():
        model, _ = load_checkpoint(path)
        return model, {"cached": True, "checkpoint": str(path), "train_seconds": 0.0, "final_loss": None}
    result = train(clips, preset, view=view, progress=True)
    save_checkpoint(path, result.model, result.state)
    return result.model, {"cached": False, "checkpoint": str(path), "train_seconds": result.seconds,
                          "final_loss": result.final_loss}


def synthetic_model(behaviour: str, view: str = "full", seed: int = 0, use_cache: bool = True,
                    progress: bool = False) -> TrainedRNNPB:
    """The calibrated `fast` network for one behaviour on the synthetic data, from the cache or trained now.

    Args:
        behaviour: "stand" or "walk".
        view: "full" (26 joints, 120 Hz clips) or "upper" (the noisy 30 Hz Kinect view).
        seed: training seed.
        use_cache: read and write $EMOSIM_CACHE/models.
        progress: training progress bar on stderr.
    """
    from emosim.cache import cache_dir, cache_key
    from emosim.data.synth import synth_clip, synth_kinect_clip
    from emosim.model.bayes_filter import calibrate_stream
    from emosim.model.checkpoint import load_checkpoint, save_checkpoint
    from emosim.model.config import get_preset
    from emosim.model.posterior import calibrate
    from emosim.model.train import train

    preset = get_preset("fast").with_(seed=seed)
    make = synth_kinect_clip if view == "upper" else synth_clip
    key = cache_key("synthetic-model", _VERSION, behaviour, view, preset.training_dict(behaviour), SYNTHETIC_TRAIN_TAKES,
                    SYNTHETIC_VALIDATION_TAKES)
    path = cache_dir("models") / f"synthetic_{behaviour}_{view}_{key}.pt"
    if use_cache and path.is_file():
        return load_checkpoint(path)[0]
    clips = [make(e, behaviour, take=k) for e in EMOTIONS for k in SYNTHETIC_TRAIN_TAKES]
    result = train(clips, preset, view=view, progress=progress)
    validation = [make(e, behaviour, take=k) for e in EMOTIONS for k in SYNTHETIC_VALIDATION_TAKES]
    model = calibrate_stream(calibrate(result.model, validation), validation)
    if use_cache:
        save_checkpoint(path, model, result.state, write_config=False)
    return model
