"""Eq. 2: a state distribution over emotions -> one PB; response policies; states combined from sources."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from emosim.constants import EMOTIONS
from emosim.errors import ConfigError
from emosim.model.config import fast
from emosim.model.context import ContextTable, load_context_table
from emosim.model.generate import pb_targets
from emosim.model.mixture import combine, contrast_table, mixture_pb, respond
from emosim.model.train import train

from rnnpb_toy import toy_clip


@pytest.fixture(scope="module")
def model():
    clips = [toy_clip(e, "walk", take=0, seconds=0.5, fps=30.0) for e in EMOTIONS]
    return train(clips, fast().with_(hidden=8, epochs=2)).model


def test_weight_one_gives_the_trained_pb_and_half_half_the_midpoint(model):
    trained = dict(pb_targets(model, "trained"))
    for e in EMOTIONS:
        assert np.allclose(mixture_pb(model, {e: 1.0}), trained[e])
        assert np.allclose(mixture_pb(model, e), trained[e])
    mids = dict(pb_targets(model, "midpoints"))
    for a, b in itertools.combinations(EMOTIONS, 2):
        assert np.allclose(mixture_pb(model, f"{a}:0.5,{b}:0.5"), mids[f"{a}+{b}"])
    w = np.array([0.1, 0.2, 0.3, 0.25, 0.15])
    assert np.allclose(mixture_pb(model, w), w @ model.centroids()[1])


def test_mirror_keeps_the_perceived_state_and_contrast_answers_with_the_farthest_emotion(model):
    perceived = np.array([0.7, 0.1, 0.1, 0.05, 0.05])
    assert np.allclose(respond(model, perceived, "mirror"), perceived)
    names, cents = model.centroids()
    table = contrast_table(model)
    for i, n in enumerate(names):
        far = max(names, key=lambda m: np.linalg.norm(cents[names.index(m)] - cents[i]))
        assert table[n] == {far: 1.0}
    onehot = np.eye(5)[0]
    assert np.argmax(respond(model, onehot, "contrast")) == names.index(table[names[0]].popitem()[0])
    with pytest.raises(ConfigError, match="unknown policy 'copy'"):
        respond(model, perceived, "copy")


def test_a_table_policy_mixes_its_rows_by_the_perceived_posterior(model):
    table = load_context_table("emosim/model/contexts/respond.json")
    perceived = np.array([0.0, 0.5, 0.5, 0.0, 0.0])  # half sadness, half fear
    got = respond(model, perceived, table)
    want = 0.5 * np.array([table("sadness")[e] for e in EMOTIONS]) + 0.5 * np.array([table("fear")[e] for e in EMOTIONS])
    assert np.allclose(got, want)
    # a table without a row for a perceived emotion refuses instead of dropping it
    partial = ContextTable("p", EMOTIONS, {"sadness": {"joy": 1.0}})
    with pytest.raises(ConfigError, match="unknown context 'fear'"):
        respond(model, perceived, partial)
    assert np.allclose(respond(model, np.eye(5)[1], partial), np.eye(5)[0])  # rows of zero weight are not read


def test_combine_weights_the_sources_of_the_state():
    env = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    other = np.full(5, 0.2)
    assert np.allclose(combine([(0.75, env), (0.25, other)]), 0.75 * env + 0.25 * other)
    assert np.allclose(combine([(3.0, env), (1.0, other)]), 0.75 * env + 0.25 * other)  # weights normalised
    with pytest.raises(ConfigError, match="not all 0"):
        combine([(0.0, env)])
    with pytest.raises(ConfigError, match="different sizes"):
        combine([(1.0, env), (1.0, np.ones(3) / 3)])
