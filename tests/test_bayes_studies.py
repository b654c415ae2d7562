"""The Bayesian layer's studies end to end on tiny networks: every figure is computed from what it says."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.model.bayes_studies import bandai_study, synthetic_study
from emosim.model.calibration import calibration
from emosim.model.config import fast

TINY = fast().with_(hidden=8, epochs=3, interval_prior=0.0, max_iterations=5, window=30)


@pytest.mark.slow
def test_synthetic_study_scores_unseen_takes_with_validation_fitted_temperatures():
    rep, model = synthetic_study("upper", seed=0, preset=TINY, validation_takes=(2,), test_takes=(3,),
                                 duration_s=1.5, streams=True)
    test = rep["test"]
    y = np.array([model.emotion_names.index(t) for t in rep["truth"]])
    for key in ("centroid", "region", "baseline_distance_softmax"):
        post = np.asarray(test[key]["posterior"])
        assert post.shape == (5, 5) and np.allclose(post.sum(1), 1.0)
        again = calibration(post, y)
        assert test[key]["ece"] == pytest.approx(again.ece) and test[key]["nll"] == pytest.approx(again.nll)
    assert test["centroid"]["temperature"] >= 1.0 and rep["stream_temperature"] >= 1.0
    assert test["pb_nearest_accuracy"] == pytest.approx(np.mean([a == b for a, b in zip(rep["pb_nearest_labels"],
                                                                                       rep["truth"])]))
    assert rep["prior_check"]["max_abs_error"] < 1e-9 and rep["prior_check"]["max_log_odds_error"] < 1e-6
    s = rep["streams"]
    assert s["n_pairs"] == 20 and 0 <= s["map_within"] <= 20 and len(s["kept"]["posterior"]) == s["pairs"][0]["frames"]


@pytest.mark.slow
@pytest.mark.realdata
def test_bandai_study_never_fits_on_the_held_out_content(bandai_dir):
    rep = bandai_study(bandai_dir, preset=TINY, contents=("walk", "walk-left", "walk-right"), mirror=True)
    assert [f["held_out"] for f in rep["folds"]] == ["walk", "walk-left", "walk-right"] and rep["n"] == 15
    for f in rep["folds"]:
        assert all(f["held_out"] in path for path in f["files"])
        assert set(f["nested"]["validation_accuracy"]) == {"centroid", "region"}
    for how in ("nested", "cross_fitted"):
        assert rep[how]["kept"]["n"] == 15
        assert rep[how]["prior_check"]["n"] == 15 and rep[how]["prior_check"]["max_abs_error"] < 1e-9
    # cross-fitting fold 0 reads only folds 1 and 2: its temperature is theirs alone
    from emosim.model.posterior import fit_temperature

    others = rep["folds"][1:]
    t = fit_temperature(np.concatenate([f["raw_log_likelihood"]["centroid"] for f in others]),
                        np.concatenate([f["y"] for f in others]))
    assert rep["cross_fitted"]["temperature"][0]["centroid"] == pytest.approx(t)
