"""Hypothesis fuzzing of the loaders and the CLI's numbers (in-process, few examples, a few seconds).

The properties: a reference or checkpoint either loads into something usable
(finite, positive frame rate, finite arrays / weights) or raises the
project's own error (EmosimError, one line at the CLI); a number given to a
CLI option is either refused while parsing, in one line naming the option,
or accepted and the command goes on.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings, strategies as st

from emosim.errors import EmosimError

from test_hostile import assert_one_line_failure, run_cli

FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_ODD_FLOATS = st.sampled_from([0.0, -0.0, -1.0, 5e-324, 1e-300, 1e300, 1e308, math.inf, -math.inf, math.nan, 30.0])
_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.lists(st.integers(-3, 3), max_size=4), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def reference_arrays(short_reference_path):
    with np.load(short_reference_path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _mutate_array(arr: np.ndarray, how: str, value: float, index: int) -> np.ndarray | None:
    if how == "delete":
        return None
    if how == "scalar":
        return np.asarray(value)
    if arr.dtype.kind not in "iufb" or arr.size == 0:
        return np.asarray(value)
    if how == "poke":
        flat = arr.astype(np.float64).reshape(-1).copy()
        flat[index % flat.size] = value
        return flat.reshape(arr.shape)
    if how == "complex":
        return arr.astype(np.complex128)
    if how == "bool":
        return arr.astype(bool)
    if how == "text":
        return arr.astype(str)
    if how == "drop_axis":
        return arr.reshape(-1)
    return arr.reshape(-1)[:0]  # "empty"


@FUZZ
@given(key=st.sampled_from(["qpos", "qvel", "fps", "site_positions_m", "target_positions_m", "contacts",
                            "bone_scales", "format_version", "view", "keypoint_error_m"]),
       how=st.sampled_from(["delete", "scalar", "poke", "complex", "bool", "text", "drop_axis", "empty"]),
       value=_ODD_FLOATS, index=st.integers(0, 10**6))
def test_fuzzed_reference_loads_usable_or_raises_ours(workdir, reference_arrays, key, how, value, index):
    from retarget import Reference

    arrays = dict(reference_arrays)
    new = _mutate_array(arrays[key], how, value, index)
    if new is None:
        del arrays[key]
    else:
        arrays[key] = new
    path = Path(workdir) / "ref.npz"
    np.savez(path, **arrays)
    try:
        ref = Reference.load(path)
    except EmosimError as exc:
        assert str(path) in str(exc)
        return
    assert math.isfinite(ref.fps) and ref.fps > 0
    assert np.isfinite(ref.qpos).all() and ref.qpos.ndim == 2 and ref.n_frames >= 1


@pytest.fixture(scope="module")
def checkpoint_payload(workdir):
    from emosim.model.checkpoint import save_checkpoint
    from emosim.model.config import fast
    from emosim.model.train import train

    from rnnpb_toy import toy_clip

    clips = [toy_clip(e, "walk", seconds=0.5, fps=30.0) for e in ("joy", "sadness")]
    res = train(clips, fast().with_(hidden=4, epochs=1, fps=None))
    path = save_checkpoint(Path(workdir) / "base.pt", res.model, res.state, write_config=False)
    return torch.load(path, weights_only=True)


@FUZZ
@given(key=st.sampled_from(["version", "weights", "rho", "emotions", "takes", "subjects", "behaviour", "encoder",
                            "config", "likelihood", "initial_features", "bone_lengths_m", "train_state", "format"]),
       action=st.sampled_from(["delete", "replace", "poke_weight"]), value=_VALUES, poke=_ODD_FLOATS)
def test_fuzzed_checkpoint_loads_usable_or_raises_ours(workdir, checkpoint_payload, key, action, value, poke):
    from emosim.model.checkpoint import load_checkpoint

    payload = dict(checkpoint_payload)
    if action == "delete":
        payload.pop(key, None)
    elif action == "replace":
        payload[key] = value
    else:
        weights = dict(payload["weights"])
        name = sorted(weights)[len(key) % len(weights)]
        tensor = weights[name].clone()
        tensor.view(-1)[0] = torch.tensor(poke, dtype=torch.float64).to(tensor.dtype)  # 1e300 -> inf in float32
        weights[name] = tensor
        payload["weights"] = weights
    path = Path(workdir) / "fuzz.pt"
    torch.save(payload, path)
    try:
        model, _ = load_checkpoint(path)
    except EmosimError as exc:
        assert str(path) in str(exc)
        return
    assert all(bool(torch.isfinite(p).all()) for p in model.net.params.values())
    assert len(model.emotions) >= 1


_NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-(10**30), 10**30).map(str),
    st.text(alphabet="0123456789.eE+-naif ", max_size=12), st.text(max_size=8),
)


@FUZZ
@given(option=st.sampled_from(["--seconds", "--fps"]), text=_NUMBER_TEXT)
def test_fuzzed_generate_numbers(workdir, option, text):
    """`generate` with a missing model: a bad number is refused naming the option; a good one reaches the model."""
    missing = Path(workdir) / "missing.pt"
    result = run_cli(["generate", "--model", missing, "--out", Path(workdir) / "gen", f"{option}={text}"])
    line = assert_one_line_failure(result)
    assert option in line or "no such checkpoint" in line, line


@FUZZ
@given(option=st.sampled_from(["--epochs", "--seed", "--interval-prior"]), text=_NUMBER_TEXT)
def test_fuzzed_train_numbers(workdir, option, text):
    """`train` on a missing folder: a bad number is refused naming the option; a good one reaches the data."""
    result = run_cli(["train", "--data", Path(workdir) / "no_such_folder", "--behaviour", "walk",
                      "--out", Path(workdir) / "t.pt", f"{option}={text}"])
    line = assert_one_line_failure(result)
    assert option in line or "no_such_folder" in line, line
