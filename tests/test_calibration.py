"""Calibration scores on posteriors whose answers are known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.errors import DataError
from emosim.model.calibration import calibration, distance_softmax, fit_distance_scale, reliability


def test_scores_of_a_hand_example():
    post = np.array([[0.9, 0.1], [0.6, 0.4], [0.3, 0.7], [0.55, 0.45]])
    y = np.array([0, 1, 1, 0])  # right, wrong, right, right
    c = calibration(post, y, bins=10)
    assert c.accuracy == pytest.approx(0.75)
    # bins: 0.9 (right) -> |1 - 0.9|; 0.6 (wrong) -> |0 - 0.6|; 0.7 (right) -> |1 - 0.7|; 0.55 (right) -> |1 - 0.55|
    assert c.ece == pytest.approx((0.1 + 0.6 + 0.3 + 0.45) / 4)
    assert c.brier == pytest.approx(np.mean([2 * 0.1 ** 2, 2 * 0.6 ** 2, 2 * 0.3 ** 2, 2 * 0.45 ** 2]))
    assert c.nll == pytest.approx(-np.mean(np.log([0.9, 0.4, 0.7, 0.55])))
    assert sum(b["count"] for b in c.bins) == 4 and len(c.bins) == 10


def test_two_predictions_in_one_bin_average_there():
    post = np.array([[0.62, 0.38], [0.68, 0.32]])
    rel = reliability(post, np.array([0, 1]), bins=10)
    full = [b for b in rel if b["count"]]
    assert len(full) == 1 and full[0]["confidence"] == pytest.approx(0.65) and full[0]["accuracy"] == 0.5
    assert calibration(post, np.array([0, 1])).ece == pytest.approx(0.15)
    # a certain answer lands in the last bin, not past it
    assert reliability(np.array([[1.0, 0.0]]), np.array([0]))[-1]["count"] == 1


def test_a_certain_mistake_costs_a_finite_nll():
    c = calibration(np.array([[1.0, 0.0]]), np.array([1]))
    assert np.isfinite(c.nll) and c.nll == pytest.approx(-np.log(1e-12)) and c.brier == pytest.approx(2.0)


def test_mismatched_inputs_are_refused():
    with pytest.raises(DataError, match="2 posteriors for 3 labels"):
        calibration(np.full((2, 2), 0.5), np.array([0, 1, 1]))
    with pytest.raises(DataError, match="outside"):
        calibration(np.full((1, 2), 0.5), np.array([2]))


def test_distance_softmax_prefers_the_nearest_and_its_scale_is_fitted():
    d = np.array([[0.1, 0.3, 0.5], [0.4, 0.05, 0.2]])
    p = distance_softmax(d, 0.1)
    assert p.argmax(1).tolist() == [0, 1] and np.allclose(p.sum(1), 1.0)
    assert p[0, 0] == pytest.approx(1 / (1 + np.exp(-2) + np.exp(-4)))
    rng = np.random.default_rng(0)
    dist = rng.uniform(0, 1, size=(3000, 3))
    y = np.array([rng.choice(3, p=row) for row in distance_softmax(dist, 0.2)])
    assert fit_distance_scale(dist, y) == pytest.approx(0.2, rel=0.15)
