"""The Bayesian layer's studies end to end on tiny networks: every figure is computed from what it says."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.constants import EMOTIONS
from emosim.errors import ConfigError
from emosim.data.synth import synth_kinect_clip
from emosim.model.bayes_filter import calibrate_stream
from emosim.model.bayes_studies import _posteriors, bandai_study, synthetic_ensemble, synthetic_study
from emosim.model.calibration import calibration
from emosim.model.config import fast
from emosim.model.posterior import fit_temperature

TINY = fast().with_(hidden=8, epochs=3, interval_prior=0.0, max_iterations=5, window=30)


@pytest.mark.slow
def test_synthetic_study_scores_unseen_takes_with_validation_fitted_temperatures():
    rep, model = synthetic_study("upper", seed=0, preset=TINY, validation_takes=(2, 4), test_takes=(3,),
                                 duration_s=1.5, streams=True, stream_validation_takes=(4,))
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
    # the whole-take temperature reads every validation take, the stream temperature only its own
    assert rep["validation_takes"] == [2, 4] and rep["stream_validation_takes"] == [4]
    va = [synth_kinect_clip(e, "stand", subject="s2", take=k, duration_s=1.5) for e in EMOTIONS for k in (2, 4)]
    yv = np.array([model.emotion_names.index(c.emotion) for c in va])
    raw = _posteriors(model, va)["centroid"].raw_log_likelihood
    assert test["centroid"]["temperature"] == pytest.approx(fit_temperature(raw, yv))
    again = calibrate_stream(model, [c for c in va if c.take == 4])
    assert rep["stream_temperature"] == pytest.approx(again.likelihood.stream_temperature)


def test_synthetic_study_refuses_a_take_in_two_roles():
    from emosim.errors import ConfigError

    with pytest.raises(ConfigError, match=r"take\(s\) \[3\] in both the validation and the test takes"):
        synthetic_study("upper", validation_takes=(2, 3), test_takes=(3, 4))
    with pytest.raises(ConfigError, match="stream_validation_takes \\[4\\]"):
        synthetic_study("upper", validation_takes=(2, 3), test_takes=(4,), stream_validation_takes=(4,))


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


@pytest.mark.slow
@pytest.mark.realdata
def test_bandai_leave_one_take_out_scores_each_take_by_a_network_without_it(bandai_dir, tmp_path):
    from emosim.errors import ConfigError

    kw = dict(preset=TINY, contents=("walk-left", "walk-right"), holdout="take", nested=False, fold_dir=tmp_path)
    part = bandai_study(bandai_dir, max_new_folds=3, **kw)  # a protocol run in pieces: 3 folds now
    assert part["complete"] is False and part["folds_done"] == 3 and part["folds_total"] == 10
    rep = bandai_study(bandai_dir, **kw)  # the 3 kept folds read back, the other 7 trained
    assert rep["complete"] and rep["n"] == 10 and len(list(tmp_path.glob("fold_take_*.json"))) == 10
    assert [f["held_out"] for f in rep["folds"][:3]] == [f["held_out"] for f in part["folds"]]
    for f in rep["folds"]:
        content, emotion = f["held_out"].split(":")
        assert len(f["files"]) == 1 and f"dataset-1_{content}_" in f["files"][0] and f["truth"] == [emotion]
        assert len(f["raw_log_likelihood_student"]) == 1
        feat = np.asarray(f["features"]["log_likelihood"])  # (1, E, D): the centroid likelihood feature by feature
        assert feat.shape == (1, len(EMOTIONS), len(f["features"]["noise_var"]))
        assert np.allclose(feat.sum(2), f["raw_log_likelihood"]["centroid"], rtol=1e-9)
        assert np.shape(f["features"]["mean_residual_z"]) == feat.shape and f["features"]["frames"][0] >= 2
    assert rep["student_t"]["n"] == 10 and rep["cross_fitted"]["kept"]["n"] == 10
    with pytest.raises(ConfigError, match="nested"):
        bandai_study(bandai_dir, **{**kw, "nested": True})


def test_student_t_density_is_the_textbook_one_and_heavier_tailed_than_the_gaussian():
    from scipy import stats

    from emosim.model.bayes_studies import _StudentT
    from emosim.model.likelihood import LikelihoodModel

    lik = LikelihoodModel(noise_var=np.array([0.25, 4.0]))
    t = _StudentT(lik, dof=5.0)
    r = np.array([[0.3, -1.0], [5.0, 12.0]])
    want = stats.t.logpdf(r, df=5.0, scale=np.sqrt(lik.noise_var)).sum(1)
    assert np.allclose(t.log_density(r), want)
    assert lik.log_density(r)[1] < t.log_density(r)[1]  # a far outlier costs the Gaussian more


def test_the_posterior_studies_run_from_the_one_cli(tmp_path, capsys):
    """`emosim experiment posterior`: a Bandai study without --data and a bad seed list are one-line errors."""
    from emosim.cli.main import main

    assert main(["experiment", "posterior", "bandai", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--data" in err[0]
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "posterior", "synthetic", "--out", str(tmp_path / "s"), "--seeds", "0,x"])
    assert exc.value.code == 2 and "'0,x'" in capsys.readouterr().err
    assert main(["experiment", "posterior", "synthetic", "--out", str(tmp_path / "s"), "--seeds", "1,1",
                 "--ensemble"]) == 2
    assert "two or more different seeds" in capsys.readouterr().err
    assert not (tmp_path / "b").exists() and not (tmp_path / "s").exists()


@pytest.mark.slow
def test_the_synthetic_study_read_by_the_ensemble_of_its_seeds():
    from emosim.model.ensemble import Ensemble, calibrate_ensemble, ensemble_posterior

    kw = dict(preset=TINY, validation_takes=(2, 4), test_takes=(3,), duration_s=1.5, stream_validation_takes=(4,))
    reports, models = zip(*[synthetic_study("upper", seed=s, **kw) for s in (0, 1)])
    ens = synthetic_ensemble(reports, models)
    clip = lambda k: [synth_kinect_clip(e, "stand", subject="s2", take=k, duration_s=1.5) for e in EMOTIONS]  # noqa: E731
    va = [c for k in (2, 4) for c in clip(k)]
    want = calibrate_ensemble(Ensemble(list(models)), va, streams=False)
    assert ens["temperature"] == pytest.approx(want.temperature)
    post = ensemble_posterior(want, clip(3), pb_mode="centroid")
    truth = np.array([EMOTIONS.index(t) for t in reports[0]["truth"]])
    assert ens["map"]["accuracy"] == pytest.approx(np.mean(post.posterior.argmax(1) == truth))
    assert ens["map"]["nll"] == pytest.approx(calibration(post.posterior, truth).nll)
    # each member read alone gives its own study's MAP
    assert ens["members_map_accuracy"] == pytest.approx([r["test"]["centroid"]["accuracy"] for r in reports])
    s = ens["streams"]
    assert s["n_pairs"] == 20 and s["temperature"] == pytest.approx(ens["stream_temperature"])
    assert s["member_temperatures"] == pytest.approx([m.likelihood.stream_temperature for m in models])
    assert ens["streams_untempered"]["temperature"] == 1.0
    with pytest.raises(ConfigError, match="not of one case"):
        synthetic_ensemble([reports[0], {**reports[1], "test_takes": [4]}], models)
