"""Checkpoints: weights + PB table + encoder statistics + likelihood model + resolved config (+ optimiser state).

Only tensors and plain Python types are stored, so `torch.load(...,
weights_only=True)` reads them (no pickled objects, no code execution). The
write is atomic and its bytes depend only on the contents (identical runs
write identical files); a `config.json` with the resolved preset is written beside
the checkpoint.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from emosim.errors import EmosimError, ModelError
from emosim.io import atomic_path, atomic_write_json
from emosim.model.config import Preset
from emosim.model.encoding import Encoder
from emosim.model.likelihood import LikelihoodModel
from emosim.model.rnnpb import RNNPB
from emosim.model.train import TrainState
from emosim.model.trained import TrainedRNNPB, torch_dtype

__all__ = ["save_checkpoint", "load_checkpoint", "CHECKPOINT_VERSION"]

CHECKPOINT_VERSION = 1


def save_checkpoint(path: str | os.PathLike, model: TrainedRNNPB, state: TrainState | None = None,
                    write_config: bool = True) -> Path:
    """Write `model` (and optionally its optimiser state) to `path` atomically; returns the path."""
    path = Path(path)
    payload = {
        "format": "emosim-rnnpb",
        "version": CHECKPOINT_VERSION,
        "weights": {k: v.detach().clone() for k, v in model.net.params.items()},
        "rho": model.rho.detach().to(torch.float64).clone(),
        "emotions": list(model.emotions),
        "takes": [int(t) for t in model.takes],
        "subjects": [str(s) for s in model.subjects],
        "behaviour": model.behaviour or "",
        "encoder": model.encoder.state_dict(),
        "initial_features": (torch.from_numpy(model.initial_features.copy())
                             if model.initial_features is not None else None),
        "bone_lengths_m": (torch.from_numpy(np.array(model.bone_lengths_m, dtype=np.float64))
                           if model.bone_lengths_m is not None else None),
        "likelihood": model.likelihood.state_dict() if model.likelihood is not None else None,
        "config": model.preset.to_dict(),
        "train_state": state.state_dict() if state is not None else None,
    }
    with atomic_path(path, suffix=".pt") as tmp:
        # Through a file object, not the name: given a name, torch.save calls the archive's top folder after
        # it (here the random temporary name), so identical runs would write different bytes.
        with open(tmp, "wb") as fh:
            torch.save(payload, fh)
    if write_config:
        atomic_write_json(path.with_name(path.stem + ".config.json"), payload["config"])
    return path


def load_checkpoint(path: str | os.PathLike) -> tuple[TrainedRNNPB, TrainState | None]:
    """Read a checkpoint written by `save_checkpoint` (weights_only=True)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such checkpoint")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt file, not a torch file, pickled objects
        text = str(exc)
        if "Weights only load failed" in text:
            reason = ("it holds Python objects other than tensors and plain types, which weights_only=True refuses"
                      if "GLOBAL" in text else "not a torch checkpoint, or a damaged one")
        else:
            reason = f"{type(exc).__name__}: {text.strip().splitlines()[0][:160] if text.strip() else 'damaged'}"
        raise ModelError(f"{path}: cannot read checkpoint ({reason})") from None
    if not isinstance(d, dict) or d.get("format") != "emosim-rnnpb":
        raise ModelError(f"{path}: not an emosim RNNPB checkpoint (expected a file written by 'emosim train')")
    _check_payload(path, d)
    try:
        preset = Preset.from_dict(d["config"])
        net = RNNPB.from_state_dict(d["weights"], dtype=torch_dtype(preset.model.dtype))
        model = TrainedRNNPB(net=net, encoder=Encoder.from_state_dict(d["encoder"]), preset=preset,
                             rho=d["rho"].to(torch.float64), emotions=list(d["emotions"]),
                             takes=[int(t) for t in d["takes"]], subjects=list(d["subjects"]),
                             behaviour=d["behaviour"] or None,
                             initial_features=(d["initial_features"].numpy()
                                               if d.get("initial_features") is not None else None),
                             bone_lengths_m=(d["bone_lengths_m"].numpy()
                                             if d.get("bone_lengths_m") is not None else None),
                             likelihood=(LikelihoodModel.from_state_dict(d["likelihood"])
                                         if d.get("likelihood") is not None else None))
        state = TrainState.from_state_dict(d["train_state"]) if d.get("train_state") is not None else None
    except EmosimError as exc:
        raise ModelError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, RuntimeError) as exc:
        # a field of the wrong type or shape (a hand-edited or foreign file)
        raise ModelError(f"{path}: damaged checkpoint ({type(exc).__name__}: {str(exc)[:160]})") from None
    return model, state


#: Keys every checkpoint has, and the type of each.
_REQUIRED = {"version": int, "weights": dict, "rho": torch.Tensor, "emotions": list, "takes": list, "subjects": list,
             "behaviour": str, "encoder": dict, "config": dict}


def _finite_tensors(obj, where: str):
    """(where, tensor) for every floating tensor under `obj` (dicts, lists) that holds NaN or inf."""
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() or obj.is_complex():
            if obj.is_complex() or not bool(torch.isfinite(obj).all()):
                yield where, obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _finite_tensors(v, f"{where}.{k}" if where else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _finite_tensors(v, f"{where}[{i}]")


def _check_payload(path: Path, d: dict) -> None:
    """Required keys with the right types, a readable version, finite weights: else one ModelError."""
    missing = sorted(k for k in _REQUIRED if k not in d)
    if missing:
        raise ModelError(f"{path}: damaged checkpoint, missing {', '.join(missing)} (expected a file written by "
                         "'emosim train')")
    for key, kind in _REQUIRED.items():
        if not isinstance(d[key], kind) or (kind is int and isinstance(d[key], bool)):
            raise ModelError(f"{path}: damaged checkpoint, {key!r} is a {type(d[key]).__name__}; expected {kind.__name__}")
    if not 1 <= d["version"] <= CHECKPOINT_VERSION:
        raise ModelError(f"{path}: checkpoint version {d['version']}; this emosim reads versions 1 to {CHECKPOINT_VERSION}")
    if not all(isinstance(v, torch.Tensor) for v in d["weights"].values()):
        raise ModelError(f"{path}: damaged checkpoint, 'weights' holds something other than tensors")
    for key in ("weights", "rho", "encoder", "initial_features", "bone_lengths_m", "likelihood"):
        for where, tensor in _finite_tensors(d.get(key), key):
            raise ModelError(f"{path}: checkpoint tensor {where} {tuple(tensor.shape)} has NaN, inf or complex "
                             "values; retrain or restore the file")
