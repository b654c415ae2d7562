"""Checkpoints: exact round trip, weights_only loading, resume, clear errors, atomic write."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.errors import ModelError
from emosim.model.checkpoint import load_checkpoint, save_checkpoint
from emosim.model.config import fast
from emosim.model.rnnpb import PARAM_NAMES
from emosim.model.train import train

from rnnpb_toy import toy_clip


@pytest.fixture(scope="module")
def trained():
    clips = [toy_clip(e, "walk", seconds=0.5, fps=30.0) for e in ("joy", "sadness", "fear")]
    p = fast().with_(hidden=6, epochs=4, fps=None)
    return clips, train(clips, p)


def test_round_trip_is_exact_and_plain(tmp_path, trained):
    clips, res = trained
    path = save_checkpoint(tmp_path / "m.pt", res.model, res.state)
    raw = torch.load(path, weights_only=True)  # only tensors and plain types inside
    assert raw["format"] == "emosim-rnnpb"
    model, state = load_checkpoint(path)
    for k in PARAM_NAMES:
        assert torch.equal(model.net.params[k], res.model.net.params[k])
    assert torch.equal(model.rho, res.model.rho)
    assert model.emotions == res.model.emotions and model.takes == res.model.takes
    assert np.array_equal(model.encoder.mean, res.model.encoder.mean) and model.encoder.view == "full"
    assert model.preset == res.model.preset
    assert state.epoch == res.state.epoch and state.history == res.state.history
    assert np.array_equal(model.initial_features, res.model.initial_features)
    assert np.array_equal(model.bone_lengths_m, res.model.bone_lengths_m)
    assert (tmp_path / "m.config.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.config.json", "m.pt"]  # no temp files left


def test_resume_from_checkpoint_continues(tmp_path, trained):
    clips, res = trained
    path = save_checkpoint(tmp_path / "m.pt", res.model, res.state)
    model, state = load_checkpoint(path)
    more = train(clips, model.preset, epochs=3, resume=(model, state))
    assert more.state.epoch == res.state.epoch + 3
    assert len(more.state.history) == res.state.epoch + 3
    # through the file, the random streams (input noise here) carry on: same as 7 epochs in one go
    straight = train(clips, res.model.preset.with_(epochs=res.state.epoch + 3))
    assert torch.allclose(more.model.net.params["W_hh"], straight.model.net.params["W_hh"])


def test_bad_files_raise_model_error(tmp_path):
    with pytest.raises(ModelError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelError, match="cannot read"):
        load_checkpoint(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": {}}, other)
    with pytest.raises(ModelError, match="not an emosim RNNPB checkpoint"):
        load_checkpoint(other)


def test_contact_channels_survive_the_checkpoint(tmp_path, trained):
    _, res = trained
    assert res.model.encoder.contacts  # "auto": on for the 26-joint view
    model, _ = load_checkpoint(save_checkpoint(tmp_path / "c.pt", res.model))
    assert model.encoder.contacts and np.array_equal(model.encoder.contact_floor_m, res.model.encoder.contact_floor_m)
    assert model.preset.model.contacts == "auto"
    old = fast().to_dict()
    del old["model"]["contacts"]  # a preset saved before the option: its network had no channels
    from emosim.model.config import Preset

    assert Preset.from_dict(old).model.contacts == "off"


def test_checkpoint_bytes_depend_on_the_contents_only(tmp_path, trained):
    clips, res = trained
    a = save_checkpoint(tmp_path / "a.pt", res.model, res.state).read_bytes()
    b = save_checkpoint(tmp_path / "sub" / "b.pt", res.model, res.state).read_bytes()
    assert a == b  # not the (random) temporary name inside the archive
    other = train(clips, res.model.preset)  # a second identical run
    assert save_checkpoint(tmp_path / "c.pt", other.model, other.state).read_bytes() == a
