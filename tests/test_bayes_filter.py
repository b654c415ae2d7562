"""Streaming Eq. 1: the HMM forward recursion over emotions, its per-frame likelihood and stitched streams."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.errors import ConfigError, ShapeError
from emosim.model.bayes_filter import (BayesFilter, FilterConfig, calibrate_stream, forward_step, hmm_forward, stitch,
                                       stream_log_likelihoods, transition_matrix)
from emosim.model.bayes_studies import switch_latency
from emosim.model.config import fast
from emosim.model.recognize import stream_frames
from emosim.model.rnnpb import WindowPredictor, rho_from_pb
from emosim.model.train import train
from emosim.data.skeleton import heading_angles

from rnnpb_toy import toy_clip

EMO = ("joy", "sadness", "fear")


@pytest.fixture(scope="module")
def model():
    clips = [toy_clip(e, "stand", take=0, seconds=1.5, fps=30.0, view="upper") for e in EMO]
    p = fast().with_(hidden=12, epochs=60, alpha_start=10, alpha_ramp=30, dtype="float64", interval_prior=0.0)
    return train(clips, p).model


def test_transitions_stay_or_switch_at_the_given_rate():
    A = transition_matrix(5, 0.5, 30.0)
    assert np.allclose(A.sum(1), 1.0)
    assert A[0, 0] == pytest.approx(np.exp(-0.5 / 30.0)) and np.allclose(A[0, 1:], (1 - A[0, 0]) / 4)
    assert np.array_equal(transition_matrix(3, 0.0, 30.0), np.eye(3))


def test_forward_recursion_against_the_textbook_product():
    rng = np.random.default_rng(0)
    ll = rng.normal(0, 3, size=(12, 4))
    A = transition_matrix(4, 2.0, 10.0)
    prior = np.array([0.1, 0.2, 0.3, 0.4])
    got = np.exp(hmm_forward(ll, np.log(A), np.log(prior)))
    alpha = prior
    for t in range(12):
        alpha = (alpha @ A if t else alpha) * np.exp(ll[t])  # P(S_0) is the prior itself
        alpha /= alpha.sum()
        assert np.allclose(got[t], alpha)
    with np.errstate(divide="ignore"):
        assert np.allclose(np.exp(forward_step(np.log(prior), np.zeros(4), np.log(np.eye(4)))), prior)


def test_window_predictor_is_the_networks_prediction(model):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(15, model.encoder.dim))
    _, cents = model.centroids()
    for alpha in (0.0, 0.8):
        ref = model.net.predict(torch.from_numpy(x)[:, None].expand(-1, 3, -1).contiguous(),
                                torch.from_numpy(rho_from_pb(cents)), alpha)
        assert np.allclose(WindowPredictor(model.net, cents, alpha)(x, 4), ref[-4:], atol=1e-10)
        assert np.allclose(WindowPredictor(model.net, cents, alpha)(x, 14), ref, atol=1e-10)
    with pytest.raises(ShapeError):
        WindowPredictor(model.net, cents)(x, 15)


def test_each_frames_likelihood_is_the_density_of_the_windows_newest_prediction(model):
    clip = toy_clip("sadness", "stand", take=2, seconds=1.0, fps=30.0, view="upper")
    cfg = FilterConfig(window=10, emission_frames=3, temperature=2.0)
    f = BayesFilter(model, cfg, prior={"fear": 0.5})
    steps = f.run(clip)
    assert len(steps) == clip.n_frames and [s.frame for s in steps] == list(range(clip.n_frames))
    # before the window holds 3 features, the posterior is the prior (moved by the transitions)
    assert np.allclose(steps[0].posterior, [0.25, 0.25, 0.5]) and np.all(steps[0].log_likelihood == 0)
    assert np.allclose(steps[1].posterior, np.array([0.25, 0.25, 0.5]) @ transition_matrix(3, 1.0, 30.0))
    feats = model.encoder.encode(clip)  # frame t's feature is ready when frame t + 1 arrives
    t = 20
    x = feats[t - 9:t + 1]  # the window after pushing frame t + 1: features t-9 .. t
    _, cents = model.centroids()
    y = model.net.predict(torch.from_numpy(x)[:, None].expand(-1, 3, -1).contiguous(),
                          torch.from_numpy(rho_from_pb(cents)), model.preset.recognition.alpha)
    want = model.likelihood.log_density(y[-3:] - x[-3:, None]).mean(0) / 2.0
    assert np.allclose(steps[t + 1].log_likelihood, want)
    # the posteriors are the forward recursion over those log-likelihoods
    ll = np.stack([s.log_likelihood for s in steps])
    hand = np.exp(hmm_forward(ll, f.log_A, np.log([0.25, 0.25, 0.5])))
    assert np.allclose(np.stack([s.posterior for s in steps]), hand)
    assert np.allclose(stream_log_likelihoods(model, clip, cfg) / 2.0, ll)


def test_stitched_streams_continue_where_the_first_clip_ends():
    a = toy_clip("joy", "walk", take=0, seconds=1.0, fps=30.0)
    b = toy_clip("sadness", "walk", take=1, seconds=1.0, fps=60.0)
    b = b.replace(positions=b.positions @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]).T + [3.0, 2.0, 0.0])
    s, seam = stitch(a, b)
    assert seam == a.n_frames and s.n_frames == a.n_frames + b.resample(30.0).n_frames and s.fps == 30.0
    assert np.allclose(s.positions[seam, 0, :2], a.positions[-1, 0, :2])  # the pelvis continues
    assert heading_angles(s.positions[seam:seam + 1])[0] == pytest.approx(heading_angles(a.positions[-1:])[0])
    assert s.positions[seam, 0, 2] == pytest.approx(b.positions[0, 0, 2])


def test_switch_latency_reads_when_a_label_takes_over_for_good():
    labels = ["a"] * 5 + ["a", "b", "a", "b", "b", "b"]
    assert switch_latency(labels, 5, "b", 10.0) == {"reached_s": 0.1, "settled_s": 0.3}
    assert switch_latency(labels, 5, "c", 10.0) == {"reached_s": None, "settled_s": None}
    assert switch_latency(["b"] * 4, 1, "b", 10.0) == {"reached_s": 0.0, "settled_s": 0.0}


def test_the_filter_follows_a_change_of_emotion_and_its_stream_temperature_is_fitted(model):
    val = [toy_clip(e, "stand", take=5, seconds=1.5, fps=30.0, view="upper") for e in EMO]
    cal = calibrate_stream(model, val, FilterConfig(window=10))
    t = cal.likelihood.stream_temperature
    assert t is not None and t >= 1.0 and model.likelihood.stream_temperature is None
    stream, seam = stitch(toy_clip("joy", "stand", take=3, seconds=1.5, fps=30.0, view="upper"),
                          toy_clip("fear", "stand", take=3, seconds=1.5, fps=30.0, view="upper"))
    f = BayesFilter(cal, FilterConfig(window=10))
    assert f.temperature == t
    steps = f.run(stream)
    assert steps[seam - 1].emotion == "joy" and steps[-1].emotion == "fear"
    assert len(steps) == len(stream_frames(cal, stream))


def test_bad_filter_settings_are_refused(model):
    with pytest.raises(ConfigError, match="switch_rate_hz"):
        FilterConfig(switch_rate_hz=-1)
    with pytest.raises(ConfigError, match="emission_frames"):
        FilterConfig(window=5, emission_frames=5)
    with pytest.raises(ConfigError, match="at most window - 1"):
        BayesFilter(model, FilterConfig(window=None, emission_frames=200))
