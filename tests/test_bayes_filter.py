"""Streaming Eq. 1: the HMM forward recursion over emotions, its per-frame likelihood and stitched streams."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
import torch

from emosim.errors import ConfigError, DataError, ShapeError
from emosim.model.bayes_filter import (SWITCH_DEADLINE_S, BayesFilter, FilterConfig, calibrate_stream,
                                       fit_stream_temperature, forward_step, hmm_forward, hmm_forward_many, stitch,
                                       stream_log_likelihoods, switch_error, transition_matrix)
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


def test_calibrate_stream_stitches_every_ordered_pair_within_each_take(model, monkeypatch):
    import emosim.model.bayes_filter as bf

    seen = {}

    def fit(m, streams, config, objective):
        seen.update(streams=streams, objective=objective)
        return 7.0

    monkeypatch.setattr(bf, "fit_filter_temperature", fit)
    clips = [toy_clip(e, "stand", take=k, seconds=1.0, fps=30.0, view="upper") for e in EMO for k in (5, 6)]
    assert calibrate_stream(model, clips).likelihood.stream_temperature == 7.0 and seen["objective"] == "switch"
    pairs = set()
    for stream, truth in seen["streams"]:
        (ea, ta), (eb, tb) = re.findall(r"_([a-z]+)_stand_(\d+)", stream.source)
        assert ta == tb and truth[0] == ea and truth[-1] == eb and len(truth) == len(stream_frames(model, stream))
        pairs.add((ea, eb, ta))
    assert len(seen["streams"]) == len(pairs) == 12  # 6 ordered pairs x 2 takes


def test_forward_over_many_streams_is_the_forward_of_each():
    rng = np.random.default_rng(1)
    ll = rng.normal(0, 4, size=(3, 20, 4))
    log_A = np.log(transition_matrix(4, 2.0, 30.0))
    prior = np.log(np.array([0.1, 0.2, 0.3, 0.4]))
    many = hmm_forward_many(ll, log_A, prior)
    for s in range(3):
        assert np.allclose(many[s], hmm_forward(ll[s], log_A, prior))


def test_switch_error_counts_the_frames_outside_each_changes_grace_period():
    truth = np.array([0] * 10 + [1] * 10)  # 10 fps, grace 0.3 s: frames 0-2 and 10-12 are not counted
    late = np.array([2] * 3 + [0] * 7 + [0] * 5 + [1] * 5)  # wrong at the start (graced) and on frames 10-14
    assert switch_error([late], [truth], 10.0, grace_s=0.3) == pytest.approx(2 / 14)  # frames 13 and 14
    flip = truth.copy()
    flip[17] = 2  # a one-frame flip-back long after the change
    assert switch_error([truth, flip], [truth, truth], 10.0, grace_s=0.3) == pytest.approx(1 / 28)
    with pytest.raises(DataError, match="grace"):
        switch_error([truth[:2]], [truth[:2]], 10.0, grace_s=0.3)


def _planted_streams(rng, stretch_at: int, n: int = 300, gap: float = 20.0):
    """Every ordered pair of 3 emotions: A for n/2 frames, then B, and 9 frames at stretch_at where C predicts best."""
    lls, ys = [], []
    for a, b in itertools.permutations(range(3), 2):
        c = 3 - a - b
        y = np.array([a] * (n // 2) + [b] * (n - n // 2))
        ll = rng.normal(-gap, 5.0, (n, 3))
        ll[np.arange(n), y] = rng.normal(0.0, 5.0, n)
        ll[stretch_at:stretch_at + 9, c] = rng.normal(0.0, 5.0, 9)
        ll[stretch_at:stretch_at + 9, b] = -gap
        lls.append(ll)
        ys.append(y)
    return lls, ys


def test_the_switch_objective_keeps_the_map_through_a_short_stretch_the_nll_fit_follows():
    # Validation and test streams hold 0.3 s where a third emotion predicts the frames better (what unseen
    # synthetic takes do): the NLL-fitted temperature follows it, the "switch"-fitted one holds B through it
    # and still takes up each real change well within the deadline.
    fps = 30.0
    rng = np.random.default_rng(0)
    val, test = _planted_streams(rng, 220), _planted_streams(rng, 230)
    log_A = np.log(transition_matrix(3, 1.0, fps))
    flat = np.full(3, -np.log(3))
    labels = {}
    for objective in ("nll", "switch"):
        t = fit_stream_temperature(*val, log_A, fps, objective=objective)
        labels[objective] = hmm_forward_many(np.stack(test[0]) / t, log_A, flat).argmax(2)
    y = np.stack(test[1])
    stretch = slice(230, 239)
    assert np.all(labels["switch"][:, stretch] == y[:, stretch])
    assert np.mean(labels["nll"][:, stretch] != y[:, stretch]) > 0.3
    assert switch_error(list(labels["switch"]), list(y), fps) == 0.0 < switch_error(list(labels["nll"]), list(y), fps)
    settled = [np.flatnonzero(lab[150:] != t[150:]).max(initial=-1) + 1 for lab, t in zip(labels["switch"], y)]
    assert max(settled) < SWITCH_DEADLINE_S * fps
    with pytest.raises(ConfigError, match="objective"):
        fit_stream_temperature(*val, log_A, fps, objective="accuracy")


def test_bad_filter_settings_are_refused(model):
    with pytest.raises(ConfigError, match="switch_rate_hz"):
        FilterConfig(switch_rate_hz=-1)
    with pytest.raises(ConfigError, match="emission_frames"):
        FilterConfig(window=5, emission_frames=5)
    with pytest.raises(ConfigError, match="at most window - 1"):
        BayesFilter(model, FilterConfig(window=None, emission_frames=200))
