"""Recognition mode: stop rule, error decrease, batch = single, streaming, nearest centroid, Table 2."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from emosim.constants import EMOTIONS
from emosim.model.config import RecognitionConfig, fast
from emosim.model.recognize import StreamingRecognizer, distance_table, recognize
from emosim.model.rnnpb import SinglePBGradient
from emosim.model.train import prepare_batch, train
from emosim.model.windows import last_window

from rnnpb_toy import toy_clip


@pytest.fixture(scope="module")
def model():
    clips = [toy_clip(e, "stand", take=0, seconds=1.0, fps=30.0, view="upper") for e in ("joy", "sadness", "fear")]
    p = fast().with_(hidden=12, epochs=40, alpha_start=10, alpha_ramp=20, dtype="float64")
    return train(clips, p).model


def _cfg(**kw):
    base = dict(gamma=1e-3, window=20, threshold=1e-4, patience=5, max_iterations=60, alpha=1.0)
    base.update(kw)
    return RecognitionConfig(**base)


def test_zero_rate_stops_after_patience_iterations(model):
    clips = [toy_clip("joy", "stand", take=3, seconds=1.0, fps=30.0, view="upper")]
    rec = recognize(model, clips, _cfg(gamma=0.0, patience=7))
    assert rec.iterations.tolist() == [7] and rec.converged.all()
    assert np.allclose(rec.pb[0], model.pb.mean(0))


def test_recognition_lowers_the_window_error(model):
    clips = [toy_clip(e, "stand", take=2, seconds=1.0, fps=30.0, view="upper") for e in ("joy", "fear")]
    cfg = _cfg(max_iterations=80, patience=1000)
    rec = recognize(model, clips, cfg)
    x, _, lengths = prepare_batch(model.encoder, clips, torch.float64)
    xw, mw = last_window(x, None, lengths, cfg.window, cfg.burn_in)
    start = torch.from_numpy(np.log(model.pb.mean(0) / (1 - model.pb.mean(0)))).repeat(2, 1)
    before = model.net.loss_and_grads(xw, start, 1.0, loss="sum", mask=mw, weights=False)[3]
    after = model.net.loss_and_grads(xw, torch.from_numpy(rec.rho), 1.0, loss="sum", mask=mw, weights=False)[3]
    assert (after < before).all()


def test_batch_equals_one_at_a_time(model):
    clips = [toy_clip(e, "stand", take=1, seconds=1.0, fps=30.0, view="upper") for e in ("joy", "sadness")]
    both = recognize(model, clips, _cfg())
    for i, c in enumerate(clips):
        one = recognize(model, [c], _cfg())
        assert np.allclose(one.pb[0], both.pb[i], atol=1e-9)
        assert one.iterations[0] == both.iterations[i]


def test_best_init_starts_from_a_trained_centroid(model):
    clips = [toy_clip("sadness", "stand", take=1, seconds=1.0, fps=30.0, view="upper")]
    rec = recognize(model, clips, _cfg(gamma=0.0, init="best"))
    _, cents = model.centroids()
    assert np.min(np.linalg.norm(cents - rec.pb[0], axis=1)) < 1e-6


def test_streaming_kernel_matches_batch_kernel(model):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(12, 1, model.encoder.dim, generator=g, dtype=torch.float64)
    rho = torch.randn(1, 2, generator=g, dtype=torch.float64)
    for alpha in (0.0, 0.7, 1.0):
        c, _, d, _ = model.net.loss_and_grads(x, rho, alpha, loss="sum", weights=False)
        c2, d2 = SinglePBGradient(model.net, alpha, "sum")(x[:, 0].numpy(), rho[0].numpy())
        assert c2 == pytest.approx(c, rel=1e-10) and np.allclose(d2, d[0].numpy(), rtol=1e-9, atol=1e-12)


def test_streaming_emits_one_step_per_frame(model):
    clip = toy_clip("fear", "stand", take=2, seconds=1.0, fps=30.0, view="upper")
    sr = StreamingRecognizer(model, dataclasses.replace(model.preset.recognition, stream_window=15))
    steps = sr.run(clip)
    assert len(steps) == clip.n_frames == len(sr.trajectory)
    assert [s.frame for s in steps] == list(range(clip.n_frames))
    assert all(s.emotion in model.emotion_names and 0.0 <= s.confidence <= 1.0 for s in steps)
    assert not np.allclose(steps[0].pb, steps[-1].pb)  # the PB moved


@pytest.mark.parametrize("behaviour, view, root", [("stand", "full", "offset"), ("walk", "full", "velocity"),
                                                   ("stand", "upper", "velocity")])
def test_auto_root_encoding_and_streamed_features_match_the_encoder(behaviour, view, root):
    clips = [toy_clip(e, behaviour, take=0, seconds=1.0, fps=30.0, view=view) for e in ("joy", "sadness")]
    m = train(clips, fast().with_(hidden=6, epochs=1)).model
    assert m.encoder.root == root  # "auto": offsets for 26-joint stands only
    clip = toy_clip("fear", behaviour, take=3, seconds=1.0, fps=30.0, view=view)
    sr = StreamingRecognizer(m, dataclasses.replace(m.preset.recognition, stream_window=100))
    sr.run(clip)
    streamed = np.stack(sr._window.features)  # every frame but the last (its feature needs the next frame)
    batch = m.encoder.encode(clip)[:-1]
    pose = m.encoder.pose_dim
    assert np.allclose(streamed[:, :pose], batch[:, :pose], atol=1e-9)
    assert m.encoder.contacts == (view == "full")  # contact channels: the 26-joint view only
    if m.encoder.contacts:  # a stream labels against the training floor and cannot drop short runs
        assert np.mean(streamed[:, pose:] == batch[:, pose:]) > 0.9


def test_classify_and_distance_table(model):
    names, cents = model.centroids()
    labels, dist, conf = model.classify(cents)
    assert labels == names and np.allclose(conf, 1.0)
    clips = [toy_clip(e, "stand", take=4, seconds=1.0, fps=30.0, view="upper") for e in ("joy", "sadness", "fear")]
    rec = recognize(model, clips, _cfg(max_iterations=10))
    tn, table = distance_table(model, rec, [c.emotion for c in clips])
    assert tn == names and table.shape == (3, 3)
    assert np.allclose(table, rec.distances.T)  # one clip per emotion: columns are its distances


@pytest.mark.slow
def test_case2_recognises_unseen_synthetic_takes():
    """End to end on the project's synthetic Kinect data: train takes 0-1, recognise takes 2-7."""
    from emosim.data.synth import synth_kinect_clip

    torch.set_num_threads(1)
    tr = [synth_kinect_clip(e, "stand", take=k) for e in EMOTIONS for k in (0, 1)]
    te = [synth_kinect_clip(e, "stand", take=k) for e in EMOTIONS for k in range(2, 8)]
    model = train(tr, fast(), view="upper").model
    rec = recognize(model, te)
    truth = [c.emotion for c in te]
    assert model.min_centroid_distance() > 0.05  # no PB collapse
    # chance is 0.2; goal >= 0.95, i.e. at most one of the 30 wrong. Measured over seeds 0-9: 1.0 on
    # nine, 0.967 on seed 9; this is seed 0 (without the fast preset's interval prior: mean 0.963)
    assert rec.accuracy(truth) >= 0.95
