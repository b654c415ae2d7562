"""Learning mode: the paper's weight and PB rules exactly, loss decrease, determinism, PB groups."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from emosim.errors import ConfigError, DataError, ModelError
from emosim.model.config import PRESETS, Preset, fast, get_preset, paper
from emosim.model.rnnpb import PARAM_NAMES, RNNPB
from emosim.model.train import initial_rho, prepare_batch, train

from rnnpb_toy import toy_clip, toy_set


def _tiny(preset, **kw):
    base = dict(hidden=8, epochs=2, fps=None, dtype="float64")
    base.update(kw)
    return preset.with_(**base)


def _clips():
    return [toy_clip(e, "walk", seconds=0.5, fps=30.0) for e in ("joy", "sadness", "fear")]


def test_paper_rules_are_applied_exactly():
    clips = _clips()
    p = _tiny(paper(), eta=1e-3, eta_max=1e-2, eta_min=1e-5, xi_plus=1.5, xi_minus=0.5, m_gamma=0.01)
    r1 = train(clips, p, epochs=1)
    # Recompute epoch 0 by hand from the same initial state.
    net0 = RNNPB(r1.model.encoder.dim, 8, 2, seed=p.train.seed, dtype=torch.float64)
    rho0 = initial_rho(3, 2, p.train.pb_init_radius, p.train.seed)
    x, mask, lengths = prepare_batch(r1.model.encoder, clips, torch.float64)
    _, g0, drho0, _ = net0.loss_and_grads(x, rho0, 0.0, loss="sum", mask=mask)
    for k in PARAM_NAMES:
        assert torch.allclose(r1.model.net.params[k], net0.params[k] - 1e-3 * g0[k])
    delta = -drho0
    steps = (lengths - 1).double().reshape(-1, 1)
    assert torch.allclose(r1.model.rho, rho0 + 0.01 * (delta / steps).abs() * delta)
    # Second epoch: eta grows by xi+ where the gradient kept its sign, shrinks by xi- where it flipped.
    net1 = RNNPB.from_state_dict(r1.model.net.state_dict(), torch.float64)
    _, g1, _, _ = net1.loss_and_grads(x, r1.model.rho.clone(), 0.0, loss="sum", mask=mask)
    r2 = train(clips, p, epochs=1, resume=(r1.model, r1.state))
    for k in PARAM_NAMES:
        s = g0[k] * g1[k]
        eta = r2.state.eta[k]
        assert torch.allclose(eta[s > 0], torch.full_like(eta[s > 0], 1.5e-3))
        assert torch.allclose(eta[s < 0], torch.full_like(eta[s < 0], 0.5e-3))


def test_eta_stays_within_bounds():
    p = _tiny(paper(), eta=1e-3, eta_max=2e-3, eta_min=8e-4, xi_plus=3.0, xi_minus=0.1, epochs=6)
    r = train(_clips(), p)
    for k in PARAM_NAMES:
        assert float(r.state.eta[k].max()) <= 2e-3 + 1e-15 and float(r.state.eta[k].min()) >= 8e-4 - 1e-15


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_named_round_trips_and_trains_deterministically(name):
    preset = get_preset(name)
    assert preset.name == name
    assert Preset.from_dict(json.loads(json.dumps(preset.to_dict()))) == preset  # what a run writes beside its outputs
    tiny = _tiny(preset, epochs=2)
    a, b = train(_clips(), tiny), train(_clips(), tiny)
    assert np.isfinite(a.final_loss) and a.state.epoch == 2
    assert torch.equal(a.model.rho, b.model.rho)
    assert all(torch.equal(a.model.net.params[k], b.model.net.params[k]) for k in PARAM_NAMES)


@pytest.mark.slow
def test_fast_preset_learns_and_is_deterministic():
    clips = _clips()
    p = _tiny(fast(), epochs=60, alpha_start=20, alpha_ramp=30)
    a, b = train(clips, p), train(clips, p)
    clean = train(clips, p.with_(alpha_max=0.0, input_noise=0.0, adam_lr=1e-2))  # same cost each epoch
    assert clean.state.history[-1] < 0.5 * clean.state.history[0]
    assert torch.equal(a.model.rho, b.model.rho)
    assert all(torch.equal(a.model.net.params[k], b.model.net.params[k]) for k in PARAM_NAMES)
    assert a.model.min_pb_distance() > 0


@pytest.mark.parametrize("extra", [dict(input_noise=0.0), dict(alpha_start=0, alpha_ramp=5)],
                         ids=["plain", "noise-closed-loop-interval-prior"])
def test_resume_equals_uninterrupted_run(extra):
    clips = _clips()
    p = _tiny(fast(), epochs=10, **extra)
    full = train(clips, p)
    half = train(clips, p, epochs=5)
    rest = train(clips, p, epochs=5, resume=(half.model, half.state))
    assert rest.state.epoch == 10
    assert torch.allclose(rest.model.rho, full.model.rho)
    assert torch.allclose(rest.model.net.params["W_hh"], full.model.net.params["W_hh"])


def test_pb_per_emotion_ties_takes():
    clips = toy_set("stand", takes=(0, 1), seconds=0.5, fps=30.0)
    r = train(clips, _tiny(fast(), epochs=5, pb_per="emotion"))
    rho = r.model.rho.numpy()
    for e in ("joy", "pride"):
        rows = [i for i, c in enumerate(clips) if c.emotion == e]
        assert np.allclose(rho[rows[0]], rho[rows[1]])
    assert r.model.min_centroid_distance() > 0


def test_bad_training_sets_are_refused():
    with pytest.raises(DataError, match="one network per behaviour"):
        train([toy_clip("joy", "walk", seconds=0.5), toy_clip("joy", "stand", seconds=0.5)], _tiny(fast()))
    with pytest.raises(DataError, match="emotion"):
        train([toy_clip("joy", "walk", seconds=0.5).replace(emotion=None)], _tiny(fast()))


def test_feature_rho_places_similar_motions_close():
    from emosim.model.train import feature_rho

    rng = np.random.default_rng(0)
    base = rng.normal(size=(3, 6))
    # groups 0 and 1 are near-identical motions, group 2 is far from both
    feats = [np.tile(base[0], (20, 1)), np.tile(base[0] + 0.01, (20, 1)), np.tile(base[0] + 5.0, (20, 1))]
    rho = feature_rho(feats, torch.tensor([0, 1, 2]), 2, 4.0).numpy()
    d = np.linalg.norm(rho[:, None] - rho[None], axis=-1)
    assert d[0, 1] < 0.1 * d[0, 2] and d[0, 1] < 0.1 * d[1, 2]
    assert np.isclose(np.linalg.norm(rho, axis=1).max(), 4.0)
    assert np.allclose(rho.mean(0), 0.0)


def test_pb_repel_gradient_matches_finite_differences():
    from emosim.model.train import _repel_grad

    rho = torch.tensor([[0.3, -0.2], [0.1, 0.4], [-1.0, 0.5]], dtype=torch.float64)

    def cost(r):
        pb = torch.sigmoid(r)
        d2 = ((pb[:, None] - pb[None]) ** 2).sum(-1) + 1e-4
        iu = torch.triu_indices(3, 3, 1)
        return 0.7 * (1.0 / d2[iu[0], iu[1]]).sum()

    num = torch.zeros_like(rho)
    for i in range(3):
        for j in range(2):
            e = torch.zeros_like(rho)
            e[i, j] = 1e-6
            num[i, j] = (cost(rho + e) - cost(rho - e)) / 2e-6
    assert torch.allclose(_repel_grad(rho, 0.7), num, rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_pb_spread_and_noise_options():
    clips = _clips()
    p = _tiny(fast(), epochs=20, alpha_start=0, alpha_ramp=5)
    plain = train(clips, p.with_(pb_repel=0.0, pb_noise=0.0)).model
    spread = train(clips, p.with_(pb_repel=1.0, pb_noise=0.0)).model
    assert spread.min_centroid_distance() > plain.min_centroid_distance()  # the prior pushes PBs apart
    a = train(clips, p.with_(pb_noise=0.05)).model
    b = train(clips, p.with_(pb_noise=0.05)).model
    assert torch.equal(a.rho, b.rho)  # seeded noise: same seed, same result
    assert not torch.equal(a.rho, train(clips, p.with_(pb_noise=0.0)).model.rho)
    with pytest.raises(ConfigError, match="pb_init"):
        p.with_(pb_init="grid")


def test_interval_prior_gradient_matches_finite_differences():
    """The prior's BPTT through closed-loop rollouts (pseudo-targets) is the gradient of its cost."""
    from emosim.model.train import interval_prior_grads

    net = RNNPB(6, 7, 2, seed=3, dtype=torch.float64)
    rng = np.random.default_rng(0)
    pb = np.array([[0.2, 0.3], [0.8, 0.6], [0.4, 0.9]])
    x0, mu, sd = rng.normal(size=(3, 6)), rng.normal(size=(3, 6)), rng.uniform(0.5, 1.0, size=(3, 6))
    tc = fast().train.__class__(interval_prior=2.0, interval_frames=12, interval_skip=3)

    def cost_and_grads():
        return interval_prior_grads(net, pb, x0, mu, sd, tc, torch.Generator().manual_seed(5))

    cost, grads = cost_and_grads()
    assert cost > 0 and set(grads) == set(PARAM_NAMES)
    for name in PARAM_NAMES:
        w = net.params[name]
        flat = w.view(-1)
        for k in np.random.default_rng(1).choice(flat.numel(), size=min(4, flat.numel()), replace=False):
            old = float(flat[k])
            flat[k] = old + 1e-6
            up = cost_and_grads()[0]
            flat[k] = old - 1e-6
            down = cost_and_grads()[0]
            flat[k] = old
            num = (up - down) / 2e-6
            assert abs(float(grads[name].reshape(-1)[k]) - num) <= 1e-5 * max(1.0, abs(num)), (name, k)
    one = interval_prior_grads(net, pb[:1], x0[:1], mu[:1], sd[:1], tc, torch.Generator().manual_seed(5))
    assert one == (0.0, {})  # one emotion: nothing lies between


def test_hand_feature_indices_are_the_hands_pose():
    """pose_feature_indices names exactly the feature columns a joint's position moves, in either view."""
    from emosim.constants import NUM_JOINTS, UPPER_BODY_INDICES, view_index
    from emosim.model.encoding import pose_feature_indices, raw_features

    rng = np.random.default_rng(2)
    pos = rng.normal(scale=0.3, size=(4, NUM_JOINTS, 3)) + np.array([0.0, 0.0, 1.0])
    for view, full_pos in (("full", pos), ("upper", pos[:, list(UPPER_BODY_INDICES)])):
        base = raw_features(full_pos, 30.0)
        for names in (["RightHand"], ["LeftForearm", "RightHand"]):
            moved = full_pos.copy()
            for n in names:
                moved[:, view_index(view, n)] += (0.05, -0.02, 0.03)
            changed = np.flatnonzero(np.abs(raw_features(moved, 30.0) - base).max(0) > 1e-12)
            assert changed.tolist() == pose_feature_indices(view, names).tolist(), (view, names)
    assert pose_feature_indices("upper", ["RightHandTip", "T8"]).size == 0  # not in the view / the root
    assert pose_feature_indices("full", ["RightHandTip"]).size == 3


def test_interval_prior_hand_weight():
    """A standing network's prior weights its hands' std term, in the cost and (finite differences) its gradient."""
    from emosim.model.encoding import Encoder, feature_dim, pose_feature_indices
    from emosim.model.train import interval_prior_grads, interval_std_weight

    D = feature_dim("upper")
    net = RNNPB(D, 5, 2, seed=4, dtype=torch.float64)
    rng = np.random.default_rng(1)
    pb = np.array([[0.2, 0.3], [0.8, 0.6]])
    x0, mu, sd = rng.normal(size=(2, D)), rng.normal(size=(2, D)), rng.uniform(0.5, 1.0, size=(2, D))
    tc = fast().train.__class__(interval_prior=2.0, interval_frames=10, interval_skip=2, interval_stand_hand_weight=6.0)
    hands = pose_feature_indices("upper", ("RightForearm", "RightHand", "LeftForearm", "LeftHand"))
    weight = np.ones(D)
    weight[hands] = 6.0

    def run(w):
        return interval_prior_grads(net, pb, x0, mu, sd, tc, torch.Generator().manual_seed(5), std_weight=w)

    even = run(None)[0]
    assert run(np.ones(D))[0] == pytest.approx(even, rel=1e-12)
    assert run(weight)[0] > even  # the hands' std term counts six times
    cost, grads = run(weight)
    w_out = net.params["W_out"].view(-1)
    for k in (0, 7, 31):
        old = float(w_out[k])
        w_out[k] = old + 1e-6
        up = run(weight)[0]
        w_out[k] = old - 1e-6
        down = run(weight)[0]
        w_out[k] = old
        num = (up - down) / 2e-6
        assert abs(float(grads["W_out"].reshape(-1)[k]) - num) <= 1e-5 * max(1.0, abs(num)), k
    # train's weights: the hands of a standing network only
    enc = Encoder.fit([toy_clip("joy", view="upper")], "upper")
    assert interval_std_weight(enc, "stand", tc).tolist() == weight.tolist()
    assert (interval_std_weight(enc, "walk", tc) == 1.0).all()
    with pytest.raises(ConfigError, match="interval_stand_hand_weight"):
        fast().with_(interval_stand_hand_weight=0.0)
    assert paper().train.interval_stand_hand_weight == 1.0 and fast().train.interval_stand_hand_weight == 20.0


def test_training_dict_keeps_networks_the_setting_does_not_change():
    """Caches and kept folds match by training_dict: the stand hand weight counts for standing networks only."""
    before = fast().to_dict()
    del before["train"]["interval_stand_hand_weight"]  # a preset saved before the setting existed
    old = Preset.from_dict(before)
    assert old.train.interval_stand_hand_weight == 1.0
    assert fast().training_dict("walk") == old.training_dict("walk") == before
    assert fast().training_dict("stand") != old.training_dict("stand") == before
    assert fast().training_dict("stand")["train"]["interval_stand_hand_weight"] == 20.0
    assert fast().with_(interval_stand_hand_weight=1.0).training_dict("stand") == before


@pytest.mark.slow
def test_interval_prior_option():
    clips = _clips()
    p = _tiny(fast(), epochs=15, alpha_start=0, alpha_ramp=5)
    off = train(clips, p.with_(interval_prior=0.0)).model
    on = train(clips, p.with_(interval_prior=100.0)).model
    again = train(clips, p.with_(interval_prior=100.0)).model
    assert torch.equal(on.net.params["W_hh"], again.net.params["W_hh"])  # seeded: same arrays
    assert not torch.equal(on.net.params["W_hh"], off.net.params["W_hh"])
    capped = train(clips, p.with_(interval_prior=100.0, interval_cap=1e-9)).model
    assert torch.allclose(capped.net.params["W_hh"], off.net.params["W_hh"], atol=1e-6)  # the cap bounds it
    assert paper().train.interval_prior == 0.0  # the paper has no such prior
    with pytest.raises(ConfigError, match="interval_skip"):
        p.with_(interval_frames=10, interval_skip=9)
    with pytest.raises(ConfigError, match="interval_prior"):
        p.with_(interval_prior=-1.0)
    damped = train(clips, p.with_(interval_prior=100.0, interval_decay=0.5)).model
    assert not torch.equal(damped.net.params["W_hh"], on.net.params["W_hh"])  # fast()'s own decay is not 0.5
    for bad in (0.0, 1.5):
        with pytest.raises(ConfigError, match="interval_decay"):
            p.with_(interval_decay=bad)


def test_periodic_checkpoints_and_stop():
    clips = _clips()
    p = _tiny(fast(), epochs=7)
    seen = []
    r = train(clips, p, checkpoint=lambda model, state: seen.append((state.epoch, model.rho.clone())),
              checkpoint_every=2)
    assert [e for e, _ in seen] == [2, 4, 6] and not r.stopped  # never after the last epoch: the caller saves that
    polls = []
    stopped = train(clips, p, stop=lambda: polls.append(1) or len(polls) >= 3)
    assert stopped.stopped and stopped.state.epoch == 3 and len(stopped.state.history) == 3
    rest = train(clips, p, resume=(stopped.model, stopped.state))  # the stopped run resumes to the same end
    assert not rest.stopped and rest.state.epoch == 7
    assert torch.equal(rest.model.rho, r.model.rho) and torch.equal(rest.model.net.params["W_hh"], r.model.net.params["W_hh"])


def test_resume_needs_the_optimiser_state():
    clips = _clips()
    r = train(clips, _tiny(fast(), epochs=1))
    with pytest.raises(ModelError, match="no optimiser state"):
        train(clips, _tiny(fast()), resume=(r.model, None))
