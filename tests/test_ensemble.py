"""Eq. 1 over an ensemble of networks: the mixture of the members' normalised likelihoods, exact Bayes, streams."""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from emosim.constants import EMOTIONS
from emosim.errors import ConfigError
from emosim.model.bayes_filter import BayesFilter, FilterConfig, stream_log_likelihoods
from emosim.model.bayes_studies import bandai_ensemble
from emosim.model.config import fast
from emosim.model.ensemble import EnsembleFilter, check_members, ensemble_log_likelihood, ensemble_posterior
from emosim.model.posterior import bayes, emotion_posterior
from emosim.model.recognize import stream_frames
from emosim.model.train import train

from rnnpb_toy import toy_clip

EMO = ("joy", "sadness", "fear")


def _clips(take: int, seconds: float = 1.0, emotions=EMO):
    return [toy_clip(e, "stand", take=take, seconds=seconds, fps=30.0, view="upper") for e in emotions]


def _train(seed: int, emotions=EMO):
    p = fast().with_(hidden=12, epochs=40, alpha_start=10, alpha_ramp=20, dtype="float64", window=20,
                     interval_prior=0.0, seed=seed)
    model = train(_clips(0, emotions=emotions), p).model
    model.likelihood = model.likelihood.replace(temperature=3.0 + seed, stream_temperature=5.0 + seed)
    return model


@pytest.fixture(scope="module")
def members():
    return [_train(0), _train(1)]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(st.floats(-3000, 3000), min_size=4, max_size=4), min_size=1, max_size=4))
def test_the_ensemble_likelihood_is_the_mean_of_the_members_posteriors(lls):
    lls = [np.array(ll) for ll in lls]
    ens = ensemble_log_likelihood(lls)
    mean = np.mean([bayes(ll, np.zeros(4)) for ll in lls], axis=0)
    assert np.allclose(bayes(ens, np.zeros(4)), mean, atol=1e-12)
    assert np.exp(ens).sum() == pytest.approx(1.0)  # each member normalised: the mixture is too
    # a member's constant (its own scale) is removed, so shifting one member changes nothing
    shifted = ensemble_log_likelihood([lls[0] + 1234.5] + lls[1:])
    assert np.allclose(shifted, ens, atol=1e-9)


def test_one_member_is_that_networks_own_posterior(members):
    clips = _clips(3)
    one = ensemble_posterior(members[:1], clips)
    own = emotion_posterior(members[0], clips)
    assert np.allclose(one.posterior, own.posterior, atol=1e-12)
    assert one.emotions == own.emotions and one.labels == own.labels


def test_two_members_average_their_posteriors_and_a_prior_moves_it_as_bayes_says(members):
    clips = _clips(3)
    ens = ensemble_posterior(members, clips)
    own = [emotion_posterior(m, clips) for m in members]
    assert [p.temperature for p in own] == [3.0, 4.0]  # each member at its own temperature
    assert np.allclose(ens.posterior, (own[0].posterior + own[1].posterior) / 2, atol=1e-12)
    assert not np.allclose(own[0].posterior, own[1].posterior)  # two networks that read the clips differently
    assert ens.pb.shape == (3, 3, 2, 2) and len(ens.members) == 2
    moved = ensemble_posterior(members, clips, prior={"fear": 0.9})
    prior = np.array([0.05, 0.05, 0.9])
    hand = prior * ens.posterior / (prior * ens.posterior).sum(1, keepdims=True)
    assert np.allclose(moved.posterior, hand, atol=1e-12)
    assert np.allclose(ens.with_prior(np.log(prior)).posterior, hand, atol=1e-12)


def test_members_must_share_emotions_view_and_a_likelihood(members):
    other = _train(2, emotions=("joy", "sadness"))
    with pytest.raises(ConfigError, match=r"b\.pt: emotions joy, sadness; expected the first member's joy, sadness"):
        check_members([members[0], other], ["a.pt", "b.pt"])
    bare = copy.copy(members[1])
    bare.likelihood = None
    with pytest.raises(ConfigError, match="member 1: this checkpoint has no likelihood model"):
        check_members([members[0], bare])
    with pytest.raises(ConfigError, match="at least one member"):
        ensemble_log_likelihood([])


def test_the_ensemble_filter_mixes_each_members_tempered_frame_likelihoods(members):
    clip = _clips(4, seconds=1.5)[1]
    config = FilterConfig(switch_rate_hz=1.0, window=10)
    single = EnsembleFilter(members[:1], config).run(clip)
    plain = BayesFilter(members[0], config).run(clip)
    assert np.allclose([s.posterior for s in single], [s.posterior for s in plain], atol=1e-10)
    steps = EnsembleFilter(members, config).run(clip)
    raw = [stream_log_likelihoods(m, clip, config) / t for m, t in zip(members, (5.0, 6.0))]  # stream temperatures
    for k in (0, 5, len(steps) - 1):
        assert np.allclose(steps[k].log_likelihood, ensemble_log_likelihood([r[k] for r in raw]), atol=1e-10)
    assert len(steps) == len(stream_frames(members[0], clip))
    assert not np.allclose([s.posterior for s in steps], [s.posterior for s in plain])


def _fold(tag, y, ll):
    return {"held_out": tag, "y": [y], "raw_log_likelihood": {"centroid": [ll], "region": [ll]}}


def test_the_bandai_ensemble_mixes_each_seeds_cross_fitted_folds():
    rng = np.random.default_rng(0)
    tags = [f"walk:{e}" for e in EMOTIONS] + [f"walk-back:{e}" for e in EMOTIONS]
    reports = []
    for seed in range(3):
        folds = []
        for t in tags:
            y = EMOTIONS.index(t.split(":")[1])
            ll = rng.normal(0, 30, 5)
            ll[y] += 25.0
            folds.append(_fold(t, y, ll.tolist()))
        rng.shuffle(folds)  # the seeds list their folds in another order: matched by tag
        reports.append({"seed": seed, "holdout": "take", "mirror": True, "complete": True, "folds": folds})
    ens = bandai_ensemble(reports)
    from emosim.model.bayes_studies import _cross_fitted_log_likelihood

    order = [f["held_out"] for f in reports[0]["folds"]]
    y = np.array([EMOTIONS.index(t.split(":")[1]) for t in order])
    tempered = []
    for r in reports:
        by_tag = {f["held_out"]: f for f in r["folds"]}
        seed_ll = dict(zip([f["held_out"] for f in r["folds"]],
                           np.concatenate(_cross_fitted_log_likelihood(r["folds"], "centroid"))))
        assert sorted(seed_ll) == sorted(by_tag)
        tempered.append(np.stack([seed_ll[t] for t in order]))
    mean = np.mean([bayes(t, np.zeros(5)) for t in tempered], axis=0)
    assert ens["centroid"]["accuracy"] == pytest.approx(np.mean(mean.argmax(1) == y))
    assert ens["centroid"]["members_accuracy"] == pytest.approx([np.mean(t.argmax(1) == y) for t in tempered])
    pairs = [np.mean(np.mean([bayes(tempered[a], np.zeros(5)), bayes(tempered[b], np.zeros(5))], 0).argmax(1) == y)
             for a, b in itertools.combinations(range(3), 2)]
    assert ens["centroid"]["subsets"]["2"]["accuracy"] == pytest.approx(pairs)
    assert len(ens["centroid"]["missed"]) == round((1 - ens["centroid"]["accuracy"]) * 10)
    json.dumps(ens)  # plain data
    # a fold of several takes (leave one content out): each row keeps its fold's tag and temperature
    two = [{"seed": r["seed"], "holdout": "content", "mirror": True, "complete": True,
            "folds": [{"held_out": "walk", "y": [f["y"][0] for f in r["folds"]],
                       "raw_log_likelihood": {m: [f["raw_log_likelihood"][m][0] for f in r["folds"]]
                                              for m in ("centroid", "region")}},
                      {"held_out": "walk-back", "y": [f["y"][0] for f in r["folds"]][::-1],
                       "raw_log_likelihood": {m: [f["raw_log_likelihood"][m][0] for f in r["folds"]][::-1]
                                              for m in ("centroid", "region")}}]} for r in reports]
    wide = bandai_ensemble(two)
    assert wide["n"] == 20 and len(wide["centroid"]["temperature"]) == 2
    assert all(m.split("->")[0] in ("walk", "walk-back") for m in wide["centroid"]["missed"])
    assert len(wide["centroid"]["missed"]) == round((1 - wide["centroid"]["accuracy"]) * 20)
    with pytest.raises(ConfigError, match="at least two seeds"):
        bandai_ensemble(reports[:1])
    bad = dict(reports[1], mirror=False)
    with pytest.raises(ConfigError, match="one protocol"):
        bandai_ensemble([reports[0], bad])
    short = dict(reports[2], folds=reports[2]["folds"][:-1])
    with pytest.raises(ConfigError, match="seed 2 holds other folds than seed 0"):
        bandai_ensemble([reports[0], short])


def test_calibrating_the_ensemble_fits_its_own_temperatures_on_the_validation_clips(members):
    from emosim.model.bayes_filter import fit_stream_temperature, validation_streams
    from emosim.model.ensemble import ENSEMBLE_TEMPERATURE_BOUNDS, Ensemble, calibrate_ensemble
    from emosim.model.posterior import fit_temperature

    val = _clips(5) + _clips(6)
    ens = calibrate_ensemble(Ensemble(members), val)
    assert ens.n_validation == 6 and ens.members == members
    raw = ensemble_posterior(members, val).raw_log_likelihood
    y = np.array([EMO.index(c.emotion) for c in val])
    assert ens.temperature == pytest.approx(fit_temperature(raw, y, bounds=ENSEMBLE_TEMPERATURE_BOUNDS))
    pairs = validation_streams(members[0], val)
    assert len(pairs) == 12  # every ordered pair within each of the two takes
    lls = [np.stack([f.mixture_log_likelihood(p) for p in stream_frames(members[0], s)])
           for s, f in ((s, EnsembleFilter(members)) for s, _ in pairs)]
    ys = [np.array([EMO.index(e) for e in truth]) for _, truth in pairs]
    expect = fit_stream_temperature(lls, ys, EnsembleFilter(members).log_A, 30.0, bounds=ENSEMBLE_TEMPERATURE_BOUNDS)
    assert ens.stream_temperature == pytest.approx(expect)
    # the posterior and the filter use them: the mixture over the ensemble's temperature
    post = ensemble_posterior(ens, _clips(3))
    assert np.allclose(post.log_likelihood, post.raw_log_likelihood / ens.temperature)
    assert post.labels == ensemble_posterior(members, _clips(3)).labels  # a temperature does not move the MAP
    assert EnsembleFilter(ens).temperature == ens.stream_temperature
    assert EnsembleFilter(ens, FilterConfig(temperature=2.0)).temperature == 2.0


def test_an_ensemble_file_round_trips_and_bad_files_are_named(members, tmp_path):
    from emosim.errors import ModelError
    from emosim.model.checkpoint import save_checkpoint
    from emosim.model.ensemble import Ensemble

    paths = [save_checkpoint(tmp_path / f"m{k}.pt", m) for k, m in enumerate(members)]
    ens = Ensemble(members, [str(p) for p in paths], temperature=0.7, stream_temperature=4.0, n_validation=6)
    path = ens.save(tmp_path / "ens" / "e.json")
    back = Ensemble.load(path)
    assert back.temperature == 0.7 and back.stream_temperature == 4.0 and back.n_validation == 6
    assert back.names == [str((tmp_path / f"m{k}.pt").resolve()) for k in range(2)]
    clips = _clips(3)
    assert np.allclose(ensemble_posterior(back, clips).posterior, ensemble_posterior(ens, clips).posterior)
    bad = tmp_path / "bad.json"
    for text, match in (("{", "not JSON"), ('{"format": "x"}', "expected \"format\""),
                        ('{"format": "emosim-ensemble", "members": "m0.pt"}', "expected a list of checkpoint paths"),
                        ('{"format": "emosim-ensemble", "members": ["m0.pt", "nope.pt"]}',
                         "nope.pt: no such checkpoint"),
                        ('{"format": "emosim-ensemble", "members": ["m0.pt"], "temperature": -1}',
                         "bad.json: Ensemble.temperature = -1")):
        bad.write_text(text)
        with pytest.raises(ModelError, match=match):
            Ensemble.load(bad)
    with pytest.raises(ModelError, match="no such ensemble file"):
        Ensemble.load(tmp_path / "missing.json")
