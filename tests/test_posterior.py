"""Eq. 1: the likelihood, its noise model and temperature, exact Bayes with any prior."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

from emosim.errors import ConfigError, ModelError
from emosim.model.checkpoint import load_checkpoint, save_checkpoint
from emosim.model.config import fast
from emosim.model.likelihood import VAR_FLOOR, LikelihoodModel
from emosim.model.posterior import (bayes, calibrate, emotion_posterior, feature_log_likelihood, fit_noise,
                                    fit_temperature, likelihood_of, log_bayes, region_points,
                                    sequence_log_likelihood)
from emosim.model.rnnpb import rho_from_pb
from emosim.model.train import train

from rnnpb_toy import toy_clip

EMO = ("joy", "sadness", "fear")


def _clips(take: int, seconds: float = 1.0):
    return [toy_clip(e, "stand", take=take, seconds=seconds, fps=30.0, view="upper") for e in EMO]


@pytest.fixture(scope="module")
def model():
    p = fast().with_(hidden=12, epochs=40, alpha_start=10, alpha_ramp=20, dtype="float64", window=20, interval_prior=0.0)
    return train(_clips(0), p).model


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-2000, 2000), min_size=4, max_size=4),
       st.lists(st.floats(1e-3, 1.0), min_size=4, max_size=4))
def test_bayes_is_prior_times_likelihood_renormalised(ll, prior):
    ll, prior = np.array(ll), np.array(prior) / np.sum(prior)
    post = bayes(ll[None], np.log(prior))[0]
    shifted = np.exp(ll - ll.max()) * prior  # the same product, scaled so it cannot overflow
    assert np.allclose(post, shifted / shifted.sum(), rtol=1e-9, atol=1e-300)
    assert post.sum() == pytest.approx(1.0)


def test_zero_prior_gives_zero_posterior_and_all_zero_is_an_error():
    with np.errstate(divide="ignore"):
        post = bayes(np.array([[5.0, 0.0, -1.0]]), np.log([0.0, 0.5, 0.5]))
    assert post[0, 0] == 0.0 and post[0, 1] > post[0, 2]
    with pytest.raises(ModelError, match="zero prior"), np.errstate(divide="ignore"):
        log_bayes(np.zeros((1, 2)), np.log([0.0, 0.0]))


def test_likelihood_is_the_gaussian_density_of_the_networks_residuals(model):
    """sequence_log_likelihood against a hand computation from RNNPB.forward on the same window."""
    clip = toy_clip("fear", "stand", take=4, seconds=1.0, fps=30.0, view="upper")
    pb = np.array([[0.3, 0.6], [0.8, 0.2]])
    got = sequence_log_likelihood(model, [clip], pb)
    x = torch.from_numpy(model.encoder.encode(clip))[-20:]  # the window: last 20 frames (no pieces)
    lik = model.likelihood
    cfg = model.preset.recognition
    for k, p in enumerate(pb):
        tr = model.net.forward(x[:, None].expand(-1, 1, -1).contiguous(), torch.from_numpy(rho_from_pb(p))[None],
                               cfg.alpha)
        r = (tr.Y[:, 0] - x[1:]).numpy()
        hand = -0.5 * np.sum(r ** 2 / lik.noise_var + np.log(2 * np.pi * lik.noise_var))
        assert got[0, k] == pytest.approx(hand, rel=1e-9)


def test_feature_log_likelihood_splits_the_sequence_likelihood_by_feature(model):
    """Per feature: the hand-computed Gaussian log-density and mean residual (noise std); summed, the whole."""
    clips = [toy_clip(e, "stand", take=4, seconds=1.0, fps=30.0, view="upper") for e in ("fear", "joy")]
    pb = np.array([[0.3, 0.6], [0.8, 0.2], [0.5, 0.5]])
    feat, offset, frames = feature_log_likelihood(model, clips, pb)
    D = model.encoder.dim
    assert feat.shape == offset.shape == (2, 3, D) and frames.tolist() == [19, 19]  # the 20-frame window's steps
    assert np.allclose(feat.sum(2), sequence_log_likelihood(model, clips, pb), rtol=1e-9)
    lik, cfg = model.likelihood, model.preset.recognition
    x = torch.from_numpy(model.encoder.encode(clips[1]))[-20:]
    tr = model.net.forward(x[:, None].contiguous(), torch.from_numpy(rho_from_pb(pb[1]))[None], cfg.alpha)
    z = (tr.Y[:, 0] - x[1:]).numpy() / np.sqrt(lik.noise_var)
    assert np.allclose(offset[1, 1], z.mean(0), atol=1e-9)
    assert np.allclose(feat[1, 1], -0.5 * np.sum(z ** 2 + np.log(2 * np.pi * lik.noise_var), 0), rtol=1e-9)
    assert len(set(np.round(feat[1, 1], 6))) > 1  # the features differ: not one total spread evenly


def test_predict_equals_the_forward_trace(model):
    g = torch.Generator().manual_seed(1)
    x = torch.randn(9, 3, model.encoder.dim, generator=g, dtype=torch.float64)
    rho = torch.randn(3, 2, generator=g, dtype=torch.float64)
    for alpha in (0.0, 0.8):
        assert np.allclose(model.net.predict(x, rho, alpha), model.net.forward(x, rho, alpha).Y.numpy(), atol=1e-12)


def test_noise_model_is_the_training_residual_variance(model):
    lik = fit_noise(model, _clips(0))
    assert lik.noise_var.shape == (model.encoder.dim,) and np.all(lik.noise_var >= VAR_FLOOR)
    assert lik.n_frames == 3 * 19 and lik.temperature == 1.0 and not lik.calibrated
    # train() fitted the same one; a network that predicts worse has larger residuals
    assert np.allclose(lik.noise_var, model.likelihood.noise_var)
    untrained = train(_clips(0), model.preset.with_(epochs=0)).model
    assert untrained.likelihood.noise_var.mean() > lik.noise_var.mean()


def test_posterior_under_a_wrong_prior_moves_exactly_as_bayes_says(model):
    clips = _clips(3)
    flat = emotion_posterior(model, clips)
    assert np.allclose(flat.posterior, bayes(flat.log_likelihood, np.zeros(3)))
    wrong = {"fear": 0.9}  # the others share 0.1
    moved = emotion_posterior(model, clips, prior=wrong)
    prior = np.array([0.05, 0.05, 0.9])
    hand = prior * flat.posterior / (prior * flat.posterior).sum(1, keepdims=True)
    assert np.allclose(moved.posterior, hand, atol=1e-12)
    assert np.all(moved.posterior[:, 2] >= flat.posterior[:, 2] - 1e-12)
    # log-odds move by the log prior ratio exactly, even where probabilities underflow
    shift = (moved.log_posterior[:, 2] - moved.log_posterior[:, 0]) - (flat.log_posterior[:, 2] - flat.log_posterior[:, 0])
    assert np.allclose(shift, np.log(0.9 / 0.05))
    per_clip = emotion_posterior(model, clips, prior=np.tile(prior, (3, 1)))
    assert np.allclose(per_clip.posterior, moved.posterior)


def test_region_points_lie_in_each_emotions_ball(model):
    names, pts = region_points(model)
    _, cents = model.centroids()
    assert pts.shape == (3, 37, 2) and np.allclose(pts[:, 0], np.clip(cents, 1e-4, 1 - 1e-4))
    d = np.linalg.norm(cents[:, None] - cents[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    for e in range(3):
        to_own = np.linalg.norm(pts[e] - cents[e], axis=1)
        assert to_own.max() <= 0.5 * d[e].min() + 1e-9  # inside the ball ...
        others = np.linalg.norm(pts[e][:, None] - np.delete(cents, e, 0)[None], axis=-1).min(1)
        assert np.all(to_own <= others + 1e-9)  # ... so nearer its own centroid than any other


def test_region_likelihood_is_at_least_the_centroids(model):
    clips = _clips(2)
    c = emotion_posterior(model, clips, pb_mode="centroid")
    r = emotion_posterior(model, clips, pb_mode="region")
    assert np.all(r.raw_log_likelihood >= c.raw_log_likelihood - 1e-9)
    assert np.allclose(c.pb, np.broadcast_to(model.centroids()[1], c.pb.shape))


def test_fit_temperature_recovers_the_temperature_labels_were_drawn_with():
    rng = np.random.default_rng(0)
    scores = rng.normal(0, 40.0, size=(4000, 5))
    p = bayes(scores / 8.0, np.zeros(5))
    y = np.array([rng.choice(5, p=row) for row in p])
    assert fit_temperature(scores, y) == pytest.approx(8.0, rel=0.1)
    # all right and certain: the lowest temperature allowed
    assert fit_temperature(np.eye(5) * 1e4, np.arange(5)) == pytest.approx(1.0)


def test_calibrate_fits_on_validation_and_survives_a_checkpoint(model, tmp_path):
    cal = calibrate(model, _clips(5), pb_mode="region")
    lik = cal.likelihood
    assert lik.calibrated and lik.n_validation == 3 and lik.temperature >= 1.0 and lik.pb_mode == "region"
    assert model.likelihood.n_validation == 0  # the original is unchanged
    save_checkpoint(tmp_path / "m.pt", cal)
    back, _ = load_checkpoint(tmp_path / "m.pt")
    assert np.array_equal(back.likelihood.noise_var, lik.noise_var)
    assert (back.likelihood.temperature, back.likelihood.pb_mode, back.likelihood.n_validation) == (
        lik.temperature, "region", 3)
    a = emotion_posterior(back, _clips(4)).posterior
    b = emotion_posterior(cal, _clips(4)).posterior
    assert np.array_equal(a, b)


def test_a_network_without_a_likelihood_model_says_how_to_fix_it(model):
    old = dataclasses.replace(model, likelihood=None)
    with pytest.raises(ModelError, match="retrain"):
        likelihood_of(old)


def test_likelihood_model_validates_its_values():
    with pytest.raises(ConfigError, match="temperature"):
        LikelihoodModel(noise_var=np.ones(3), temperature=0.5)
    with pytest.raises(ConfigError, match="pb_mode"):
        LikelihoodModel(noise_var=np.ones(3), pb_mode="best")
    with pytest.raises(ModelError, match="positive"):
        LikelihoodModel(noise_var=np.array([1.0, 0.0]))
