"""The perception-action loop: posterior of an observed clip -> policy -> regulated response in physics -> video."""

from __future__ import annotations

import json

import numpy as np
import pytest

from emosim.cli.main import main
from emosim.errors import ConfigError
from emosim.mirror import DEFAULT_MODE, MIN_UPRIGHT_S, MirrorConfig, guess_behaviour, upright_frames
from emosim.model.checkpoint import save_checkpoint
from emosim.model.config import fast
from emosim.model.train import train

from rnnpb_toy import toy_clip

EMO = ("joy", "sadness", "fear")


def test_a_bad_physics_mode_fails_before_any_work(tmp_path, capsys):
    toy_clip("joy", "walk", seconds=1.0).save(tmp_path / "seen.npz")
    assert main(["mirror", str(tmp_path / "seen.npz"), "--out", str(tmp_path / "o"), "--mode", "fly"]) == 2
    assert "unknown mode 'fly'; expected one of kinematic, pd, assist, balance" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_state_becomes_the_answers_pb_three_ways():
    from emosim.mirror import _state_pb

    clips = [toy_clip(e, "walk", take=0, seconds=0.5, fps=30.0) for e in EMO]
    model = train(clips, fast().with_(hidden=6, epochs=1)).model
    names, cents = model.centroids()
    state = np.array([0.2, 0.5, 0.3])
    pb, target = _state_pb(model, state, MirrorConfig(state_pb="mean"))
    assert np.allclose(pb, state @ cents) and target == names[1]
    pb, target = _state_pb(model, state, MirrorConfig(state_pb="map"))
    assert np.allclose(pb, cents[1]) and target == names[1]
    draws = [_state_pb(model, state, MirrorConfig(state_pb="sample", seed=k))[1] for k in range(200)]
    assert abs(draws.count(names[1]) / 200 - 0.5) < 0.1 and set(draws) == set(names)
    pb, target = _state_pb(model, state, MirrorConfig(state_pb="sample", seed=3))
    assert np.allclose(pb, cents[names.index(target)])


def test_only_the_frames_before_a_fall_count_as_the_simulated_answer():
    from types import SimpleNamespace

    roll = lambda fell, t: SimpleNamespace(n_frames=120, fps=60.0, fell=fell, time_to_fall_s=t)  # noqa: E731
    assert upright_frames(roll(False, None)) == 120
    assert upright_frames(roll(True, 0.65)) == 39  # frame 39 is the first one fallen
    assert upright_frames(roll(True, 5.0)) == 120 and upright_frames(roll(True, 0.0)) == 0


def test_config_and_behaviour_guess():
    assert DEFAULT_MODE == MirrorConfig().mode == "balance"
    with pytest.raises(ConfigError, match="behaviour 'run'; expected one of stand, walk"):
        MirrorConfig(behaviour="run")
    with pytest.raises(ConfigError, match="response_behaviour 'jog'"):
        MirrorConfig(response_behaviour="jog")
    with pytest.raises(ConfigError, match="mode 'fly'; expected one of kinematic, pd, assist, balance"):
        MirrorConfig(mode="fly")
    assert MirrorConfig(behaviour=None, mode="pd").mode == "pd"
    with pytest.raises(ConfigError, match="seconds"):
        MirrorConfig(seconds=0)
    with pytest.raises(ConfigError, match="state_pb 'median'"):
        MirrorConfig(state_pb="median")
    walk = toy_clip("joy", "walk", seconds=1.0)
    assert guess_behaviour(walk) == "walk"
    assert guess_behaviour(walk.replace(behaviour=None)) == "walk"  # 1.4 m/s
    assert guess_behaviour(toy_clip("joy", "stand", seconds=1.0).replace(behaviour=None)) == "stand"


@pytest.mark.slow
def test_mirror_answers_an_observed_clip_with_the_state_its_policy_asks_for(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    clips = [toy_clip(e, "walk", take=k, seconds=1.5, fps=30.0) for e in EMO for k in (0, 1)]
    # No contact channels: on this 24-unit toy net the foot lock turns the joy answer into one it
    # recognises as fear (the round trip of the contact path is measured on Case 1's networks).
    model = train(clips, fast().with_(hidden=24, epochs=100, alpha_start=20, alpha_ramp=60, interval_prior=0.0,
                                      contacts="off")).model
    ckpt = save_checkpoint(tmp_path / "walk.pt", model)
    observed = toy_clip("sadness", "walk", take=4, seconds=1.5, fps=30.0)
    observed.save(tmp_path / "seen.npz")
    table = tmp_path / "cheer.json"
    table.write_text(json.dumps({"name": "cheer up", "contexts": {e: {"joy": 1.0} for e in EMO}}))
    out = tmp_path / "out"
    # the table answers every perceived emotion with joy: a target the observed sadness does not give away
    assert main(["mirror", str(tmp_path / "seen.npz"), "--out", str(out), "--model", str(ckpt), "--policy", str(table),
                 "--seconds", "1.0", "--size", "96x72", "--fast-retarget"]) == 0
    summary = json.loads(capsys.readouterr().out)
    post = summary["posterior"]
    assert set(post) == set(EMO) and sum(post.values()) == pytest.approx(1.0)
    assert summary["map"] == max(post, key=post.get)
    assert summary["target"] == "joy" and summary["state"]["joy"] == pytest.approx(1.0)
    names, cents = model.centroids()
    state = np.array([summary["state"][n] for n in names])
    assert np.allclose(summary["response"]["pb"], state @ cents)  # the PB is the state's mixture
    assert summary["response"]["recognised"] == "joy" and summary["response"]["matches_target"]
    phys = summary["physics"]
    assert phys["mode"] == "balance" and phys["frames_simulated"] >= 2
    if phys["fell"]:  # recognised on the upright frames only, and not at all when they are too few
        assert phys["simulated_upright_s"] == pytest.approx(phys["time_to_fall_s"], abs=1 / 60)
    assert (phys["simulated_recognised"] is None) == (phys["simulated_upright_s"] < MIN_UPRIGHT_S)
    assert json.loads((out / "mirror.json").read_text()) == summary
    for name in ("mirror.mp4", "response.npz", "response_ref.npz"):
        assert (out / name).stat().st_size > 0
    from emosim.render import video_info

    info = video_info(out / "mirror.mp4")
    assert (info["width"], info["height"]) == (192, 72)  # observed | response side by side
    assert summary["perceived_by"] == "one network"

    # perceived by an ensemble of this network and another seed's: its posterior is the members' mixture
    from emosim.model.ensemble import Ensemble, ensemble_posterior

    other = train(clips, model.preset.with_(seed=1)).model
    ens = Ensemble([model, other], [str(ckpt), str(save_checkpoint(tmp_path / "walk_s1.pt", other))])
    ens_file = ens.save(tmp_path / "walk_ens.json")
    out2 = tmp_path / "out2"
    assert main(["mirror", str(tmp_path / "seen.npz"), "--out", str(out2), "--ensemble", str(ens_file), "--policy",
                 str(table), "--seconds", "1.0", "--size", "96x72", "--fast-retarget"]) == 0
    second = json.loads(capsys.readouterr().out)
    want = ensemble_posterior(ens, [observed]).posterior[0]
    assert np.allclose([second["posterior"][n] for n in names], want, atol=1e-9)
    mixed = np.array([second["log_likelihood"][n] for n in names])  # the mixture's, not the first network's
    assert np.allclose(mixed, ensemble_posterior(ens, [observed]).log_likelihood[0])
    assert not np.allclose(mixed, [summary["log_likelihood"][n] for n in names])
    assert second["perceived_by"] == ens.names and second["response"]["pb"] == summary["response"]["pb"]
    assert main(["mirror", str(tmp_path / "seen.npz"), "--out", str(tmp_path / "o3"), "--ensemble", str(ens_file),
                 "--model", str(ckpt)]) == 2
    assert "not both" in capsys.readouterr().err
