"""The figures of the Bayesian layer (Eq. 1 and 2), measured on data the project makes and on Bandai.

* `synthetic_study`: Case 1 (26-joint walk, stand) or Case 2 (9-joint
  upper body) on the synthetic performer: train on takes 0-1, fit the
  temperature (and the PB-distance softmax baseline's scale) on the
  validation takes 2-3 and 10-19 (`VALIDATION_TAKES`), score unseen takes
  4-9: PB-nearest accuracy beside the posterior's MAP accuracy, ECE, Brier
  and NLL, for both `pb_mode`s. The stream temperature reads the
  stitched streams of validation takes 2 and 3 only (20 streams a take).
* `bandai_study`: leave one content out (or, `holdout="take"`, one take
  out) over the Bandai walks (each content's walk of an emotion is that
  emotion's one take there); the
  temperature, the baseline's scale and the `pb_mode` of each outer fold
  come from an inner leave-one-content-out over its training contents
  (nested), or from the other outer folds' held-out predictions
  (cross-fitted); neither scores a test take to fit them.
* `stream_report` (part of `synthetic_study`): every ordered pair of
  emotions stitched into one stream (`stitch`: one unseen take of A, then
  one of B), run through the Bayes filter (its temperature fitted on
  stitched validation takes: "switch" objective, and beside it the former
  per-frame NLL fit, `streams_nll`) and the PB-lag `StreamingRecognizer`;
  how long each takes to switch.
* `prior_check`: the posterior under a prior concentrated on a wrong
  emotion against prior x likelihood renormalised by hand.

`emosim experiment posterior synthetic|bandai --out DIR` writes the JSON
reports and the figures.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from emosim.constants import EMOTIONS
from emosim.data.clip import Clip
from emosim.errors import ConfigError, DataError
from emosim.io import atomic_write_json
from emosim.model.bayes_filter import SWITCH_DEADLINE_S, BayesFilter, FilterConfig, calibrate_stream, stitch
from emosim.model.calibration import calibration, distance_softmax, fit_distance_scale
from emosim.model.config import Preset, get_preset
from emosim.model.likelihood import PB_MODES
from emosim.model.posterior import EmotionPosterior, bayes, emotion_posterior, feature_log_likelihood, fit_temperature
from emosim.model.recognize import StreamingRecognizer, recognize
from emosim.model.train import train
from emosim.model.trained import TrainedRNNPB

__all__ = ["switch_latency", "stream_report", "synthetic_study", "synthetic_ensemble", "bandai_study",
           "bandai_ensemble", "prior_check", "score_posteriors",
           "SWITCH_WITHIN_S", "HOLDOUTS", "VALIDATION_TAKES"]

#: The switching figure's deadline (seconds after the true change).
SWITCH_WITHIN_S = SWITCH_DEADLINE_S

#: The synthetic study's validation takes (the whole-take temperature and the
#: baseline's scale are fitted on them; never the test takes 4-9). Takes 2-3
#: alone gave 10 clips: one misread clip among them set the temperature (stand,
#: seed 0: T 8072 with validation accuracy 0.9, and every unseen take's
#: posterior flattened to ECE 0.061); takes 10-19 are drawn like any other.
VALIDATION_TAKES = (2, 3) + tuple(range(10, 20))


def switch_latency(labels: Sequence[str], seam: int, target: str, fps: float) -> dict:
    """When a per-frame label sequence takes up `target` after frame `seam`.

    Returns:
        {"reached_s": first time at or after the seam with the target label,
         "settled_s": time from which it holds the target to the end},
        seconds after the seam; None where that never happens.
    """
    lab = list(labels)[seam:]
    hit = [i for i, l in enumerate(lab) if l == target]
    settled = None
    for i in range(len(lab) - 1, -1, -1):
        if lab[i] != target:
            settled = i + 1 if i + 1 < len(lab) else None
            break
    else:
        settled = 0 if lab else None
    return {"reached_s": hit[0] / fps if hit else None, "settled_s": settled / fps if settled is not None else None}


def stream_report(model: TrainedRNNPB | Sequence[TrainedRNNPB], clips: dict[str, Clip],
                  config: FilterConfig = FilterConfig(), warmup_s: float = 1.0,
                  keep: tuple[str, str] | None = ("joy", "sadness"), pb_lag: bool = True) -> dict:
    """Every ordered pair (A, B) of `clips` (one per emotion) stitched, through both streaming readings.

    `model`: one network, or an ensemble (`Ensemble`, or a list of networks:
    `EnsembleFilter`; the PB-lag reading is one network's, so it is left out;
    "temperature" is the ensemble's, "member_temperatures" the members').

    Per pair: switch latencies of the filter's MAP and of the PB-nearest
    label (`switch_latency`; "within": settled on B, for good, within
    `SWITCH_WITHIN_S`; "reached_within": B's first frame as MAP within it),
    the fraction of frames each gets right on A after `warmup_s` and on B
    after `SWITCH_WITHIN_S`, and the filter's mean per-frame NLL of the true label. The pair `keep` also keeps its
    per-frame trajectories (for the figure). `pb_lag=False`: the filter only
    (the PB-lag fields are None).
    """
    from emosim.model.ensemble import EnsembleFilter, as_ensemble

    ens = None if isinstance(model, TrainedRNNPB) else as_ensemble(model)
    if ens is not None:
        model, pb_lag = ens.members[0], False
    run_filter = (lambda s: EnsembleFilter(ens, config).run(s)) if ens else (  # noqa: E731
        lambda s: BayesFilter(model, config).run(s))
    out, fps = [], model.encoder.fps
    kept = None
    for a, b in itertools.permutations([e for e in model.emotion_names if e in clips], 2):
        stream, seam = stitch(clips[a], clips[b])
        stream = stream.resample(fps) if abs(stream.fps - fps) > 1e-9 else stream
        seam = int(round(seam * fps / clips[a].fps))
        filt = run_filter(stream)
        lag = StreamingRecognizer(model).run(stream) if pb_lag else None
        truth = [a] * seam + [b] * (len(filt) - seam)
        post = np.stack([s.posterior for s in filt])
        y = np.array([model.emotion_names.index(t) for t in truth])
        w0, w1 = int(warmup_s * fps), seam + int(SWITCH_WITHIN_S * fps)
        row = {"first": a, "second": b, "frames": len(filt), "seam_frame": seam,
               "map": switch_latency([s.emotion for s in filt], seam, b, fps),
               "pb_nearest": switch_latency([s.emotion for s in lag], seam, b, fps) if lag else None,
               "map_right_on_first": float(np.mean([s.emotion == a for s in filt[w0:seam]])),
               "map_right_on_second": float(np.mean([s.emotion == b for s in filt[w1:]])),
               "pb_right_on_first": float(np.mean([s.emotion == a for s in lag[w0:seam]])) if lag else None,
               "pb_right_on_second": float(np.mean([s.emotion == b for s in lag[w1:]])) if lag else None,
               "filter_nll_per_frame": float(-np.mean(np.log(np.maximum(post[np.arange(len(y)), y], 1e-12))))}
        for k in ("map", "pb_nearest") if lag else ("map",):
            s, r = row[k]["settled_s"], row[k]["reached_s"]
            row[k]["within"] = bool(s is not None and s <= SWITCH_WITHIN_S)  # switched and stayed
            row[k]["reached_within"] = bool(r is not None and r <= SWITCH_WITHIN_S)  # switched, maybe not for good
        out.append(row)
        if keep == (a, b) and lag:
            kept = {"first": a, "second": b, "fps": fps, "seam_frame": seam, "posterior": post.tolist(),
                    "pb_confidence": [s.confidence for s in lag], "pb_labels": [s.emotion for s in lag]}
    settled = lambda k: [r[k]["settled_s"] for r in out if r[k]["settled_s"] is not None]  # noqa: E731
    count = lambda k, f: int(sum(r[k][f] for r in out)) if pb_lag or k == "map" else None  # noqa: E731
    median = lambda k: float(np.median(settled(k))) if (pb_lag or k == "map") and settled(k) else None  # noqa: E731
    return {"config": {"switch_rate_hz": config.switch_rate_hz, "window": config.window,
                       "emission_frames": config.emission_frames, "temperature": config.temperature},
            "temperature": (EnsembleFilter(ens, config).temperature if ens
                            else BayesFilter(model, config).temperature),
            "member_temperatures": ([BayesFilter(m, config).temperature for m in ens.members] if ens
                                    else None),
            "pairs": out, "n_pairs": len(out),
            "map_within": count("map", "within"), "pb_nearest_within": count("pb_nearest", "within"),
            "map_reached_within": count("map", "reached_within"),
            "pb_nearest_reached_within": count("pb_nearest", "reached_within"),
            "map_right_on_second": float(np.mean([r["map_right_on_second"] for r in out])),
            "pb_right_on_second": float(np.mean([r["pb_right_on_second"] for r in out])) if pb_lag else None,
            "map_settled_median_s": median("map"), "pb_nearest_settled_median_s": median("pb_nearest"),
            "kept": kept}


def score_posteriors(posterior: np.ndarray, truth_index: np.ndarray) -> dict:
    """calibration() as plain data without the bins' detail."""
    return calibration(posterior, truth_index).to_dict()


def _posteriors(model: TrainedRNNPB, clips: Sequence[Clip]) -> dict[str, EmotionPosterior]:
    """Untempered posteriors of the clips in each pb_mode."""
    lik = model.likelihood.replace(temperature=1.0)
    return {m: emotion_posterior(model, clips, pb_mode=m, likelihood=lik) for m in PB_MODES}


def _scores(raw: dict[str, EmotionPosterior], distances: np.ndarray, y: np.ndarray, temps: dict[str, float],
            tau: float, pb_labels: Sequence[str], names: Sequence[str]) -> dict:
    """Test scores: PB-nearest accuracy, the baseline and each pb_mode at its fitted temperature (with posteriors)."""
    base = distance_softmax(distances, tau)
    rows = {"pb_nearest_accuracy": float(np.mean([names.index(l) == t for l, t in zip(pb_labels, y)])),
            "baseline_distance_softmax": {"tau": tau, **score_posteriors(base, y), "posterior": base.tolist()}}
    for m, post in raw.items():
        p = bayes(post.raw_log_likelihood / temps[m], np.zeros(len(names)))
        rows[m] = {"temperature": temps[m], "temperature_at_bound": bool(temps[m] <= 1.0 + 1e-9),
                   **score_posteriors(p, y), "labels": [names[i] for i in np.argmax(p, 1)], "posterior": p.tolist()}
    return rows


def synthetic_study(case: str, seed: int = 0, preset: Preset | None = None, train_takes: Sequence[int] = (0, 1),
                    validation_takes: Sequence[int] = VALIDATION_TAKES, test_takes: Sequence[int] = tuple(range(4, 10)),
                    subject: str = "s2", duration_s: float = 5.0, streams: bool = True,
                    progress: bool = False, models: str | os.PathLike | None = None,
                    stream_validation_takes: Sequence[int] | None = None) -> tuple[dict, TrainedRNNPB]:
    """Eq. 1 on unseen synthetic takes; case "walk" / "stand" (Case 1, 26 joints) or "upper" (Case 2, Kinect).

    `duration_s`: length of every take (a stream is two of them). `models`: a
    folder caching the trained network (`<case>_s<seed>.pt`): read when it is
    there and was trained on the same preset, takes and subject, else trained
    and written, so that runs comparing readings share one network.
    `stream_validation_takes`: the validation takes whose stitched pairs fit
    the stream temperature (default: the first two validation takes; the
    per-frame NLL fit beside it reads the first). Train, validation and test
    takes must not share a take. Returns (report, model).
    """
    if case not in ("walk", "stand", "upper"):
        raise DataError(f"unknown case {case!r}; expected walk, stand or upper")
    sets = {"train": set(train_takes), "validation": set(validation_takes), "test": set(test_takes)}
    for (na, a), (nb, b) in itertools.combinations(sets.items(), 2):
        if a & b:
            raise ConfigError(f"synthetic_study: take(s) {sorted(a & b)} in both the {na} and the {nb} takes")
    stream_takes = tuple(validation_takes[:2] if stream_validation_takes is None else stream_validation_takes)
    if not set(stream_takes) <= sets["validation"]:
        raise ConfigError(f"synthetic_study: stream_validation_takes {list(stream_takes)}: expected validation "
                          f"takes (one of {sorted(sets['validation'])})")
    view = "upper" if case == "upper" else "full"
    clips = lambda takes: _synthetic_clips(case, takes, subject, duration_s)  # noqa: E731
    tr, va, te = clips(train_takes), clips(validation_takes), clips(test_takes)
    preset = (preset or get_preset("fast")).with_(seed=seed)
    model, train_seconds = _trained(tr, preset, view, progress, Path(models) / f"{case}_s{seed}.pt" if models else None)
    names = model.emotion_names
    yv = np.array([names.index(c.emotion) for c in va])
    yt = np.array([names.index(c.emotion) for c in te])
    raw_v = _posteriors(model, va)
    temps = {m: fit_temperature(p.raw_log_likelihood, yv) for m, p in raw_v.items()}
    rec_v, rec_t = recognize(model, va), recognize(model, te)
    tau = fit_distance_scale(rec_v.distances, yv)
    raw_t = _posteriors(model, te)
    report = {"case": case, "seed": seed, "preset": preset.name, "subject": subject, "duration_s": duration_s,
              "train_takes": list(train_takes),
              "validation_takes": list(validation_takes), "stream_validation_takes": list(stream_takes),
              "test_takes": list(test_takes),
              "train_seconds": train_seconds, "validation_accuracy": {m: p.accuracy([c.emotion for c in va])
                                                                   for m, p in raw_v.items()},
              "test": _scores(raw_t, rec_t.distances, yt, temps, tau, rec_t.labels, names),
              "truth": [c.emotion for c in te], "pb_nearest_labels": rec_t.labels, "pb_recognised": rec_t.pb.tolist()}
    report["prior_check"] = _prior_check_at(raw_t["centroid"], temps["centroid"], report["truth"])
    model.likelihood = model.likelihood.replace(temperature=temps["centroid"], n_validation=len(va))
    if streams:
        by_emotion = {c.emotion: c for c in te if c.take == test_takes[0]}
        # the former fit (per-frame NLL on the first validation take's streams), beside the default on the same network
        nll = calibrate_stream(model, [c for c in va if c.take == stream_takes[0]], objective="nll")
        report["streams_nll"] = stream_report(nll, by_emotion, pb_lag=False)
        # stitched validation takes; the report's streams are test takes
        model = calibrate_stream(model, [c for c in va if c.take in stream_takes])
        report["stream_temperature"] = model.likelihood.stream_temperature
        report["streams"] = stream_report(model, by_emotion)
    return report, model


def _synthetic_clips(case: str, takes: Sequence[int], subject: str, duration_s: float) -> list[Clip]:
    """The synthetic study's clips of `takes`, every emotion (take-major within each emotion)."""
    from emosim.data.synth import synth_clip, synth_kinect_clip

    make, behaviour = (synth_kinect_clip, "stand") if case == "upper" else (synth_clip, case)
    return [make(e, behaviour, subject=subject, take=k, duration_s=duration_s) for e in EMOTIONS for k in takes]


def synthetic_ensemble(reports: Sequence[dict], models: Sequence[TrainedRNNPB], streams: bool = True) -> dict:
    """The synthetic study read by the ensemble of its seeds' networks (emosim.model.ensemble).

    `reports`, `models`: what `synthetic_study` returned for each seed of one
    case (the networks calibrated: batch and stream temperatures). The
    ensemble's own temperatures are fitted as the members' were
    (`calibrate_ensemble`): the batch one on the validation takes, the stream
    one on the stitched pairs of the stream validation takes. Scores the same
    unseen takes: the ensemble's MAP beside the members' PB-nearest accuracy
    (their mean, and the majority vote of their labels, ties to the lowest
    emotion), and, with `streams`, the stitched test streams through
    `EnsembleFilter`, with and without the ensemble's stream temperature.
    """
    from emosim.model.ensemble import Ensemble, calibrate_ensemble, ensemble_posterior

    if len(reports) != len(models) or not reports:
        raise ConfigError(f"synthetic_ensemble: {len(reports)} reports for {len(models)} networks")
    first = reports[0]
    what = lambda r: (r["case"], r["test_takes"], r["truth"], r.get("subject"), r.get("duration_s"))  # noqa: E731
    if any(what(r) != what(first) for r in reports[1:]):
        raise ConfigError("synthetic_ensemble: the reports are not of one case, subject, length and set of test takes")
    make = lambda takes: _synthetic_clips(first["case"], takes, first.get("subject", "s2"),  # noqa: E731
                                          first.get("duration_s", 5.0))
    te, va = make(first["test_takes"]), make(first["validation_takes"])
    ens = calibrate_ensemble(Ensemble(list(models)), va, streams=False)
    if streams:
        ens = calibrate_ensemble(ens, [c for c in va if c.take in first["stream_validation_takes"]], batch=False)
    names = models[0].emotion_names
    y = np.array([names.index(c.emotion) for c in te])
    post = ensemble_posterior(ens, te, pb_mode="centroid")
    votes = np.array([[names.index(l) for l in r["pb_nearest_labels"]] for r in reports])  # (K, M)
    vote = [int(np.bincount(col, minlength=len(names)).argmax()) for col in votes.T]
    out = {"case": first["case"], "seeds": [r["seed"] for r in reports], "test_takes": first["test_takes"],
           "temperature": ens.temperature, "stream_temperature": ens.stream_temperature,
           "map": {**score_posteriors(post.posterior, y), "labels": post.labels},
           "map_untempered": score_posteriors(bayes(post.raw_log_likelihood, np.zeros(len(names))), y),
           "members_map_accuracy": [float(np.mean(p.posterior.argmax(1) == y)) for p in post.members],
           "pb_nearest_accuracy_mean": float(np.mean([r["test"]["pb_nearest_accuracy"] for r in reports])),
           "pb_nearest_vote_accuracy": float(np.mean(np.array(vote) == y))}
    if streams:
        by_emotion = {c.emotion: c for c in te if c.take == first["test_takes"][0]}
        for key, e in (("streams", ens), ("streams_untempered", dataclasses.replace(ens, stream_temperature=None))):
            rep = stream_report(e, by_emotion)
            out[key] = {k: rep[k] for k in ("n_pairs", "map_within", "map_reached_within", "map_settled_median_s",
                                            "map_right_on_second", "temperature", "member_temperatures")}
            out[key]["missed"] = [f"{r['first']}->{r['second']}" for r in rep["pairs"] if not r["map"]["within"]]
    return out


def bandai_ensemble(reports: Sequence[dict]) -> dict:
    """The Bandai study read by the ensemble of its seeds' fold networks.

    `reports`: complete `bandai_study` reports of one protocol (holdout,
    mirror) with different seeds. For every held-out take, each seed's fold
    network gives its likelihoods at that seed's cross-fitted temperature
    (`_cross_fit`: fitted on the other folds of the same seed), and the
    ensemble mixes them (`ensemble_log_likelihood`), over its own temperature,
    cross-fitted the same way ("untempered": without it); nothing is trained. Also
    every sub-ensemble of each size, so that one draw of seeds is not the
    whole story.
    """
    from emosim.model.ensemble import ENSEMBLE_TEMPERATURE_BOUNDS, ensemble_log_likelihood

    if len(reports) < 2:
        raise ConfigError(f"bandai_ensemble: {len(reports)} report(s); an ensemble needs at least two seeds")
    key = lambda r: (r["holdout"], r["mirror"])  # noqa: E731
    if len({key(r) for r in reports}) != 1 or not all(r.get("complete") for r in reports):
        raise ConfigError("bandai_ensemble: the reports must be complete and of one protocol (holdout, mirror)")
    tags = [f["held_out"] for f in reports[0]["folds"]]
    by_seed = []
    for r in reports:
        folds = {f["held_out"]: f for f in r["folds"]}
        if sorted(folds) != sorted(tags):
            raise ConfigError(f"bandai_ensemble: seed {r['seed']} holds other folds than seed {reports[0]['seed']}")
        by_seed.append([folds[t] for t in tags])
    y = np.concatenate([f["y"] for f in by_seed[0]])
    rows = np.repeat(np.arange(len(tags)), [len(f["y"]) for f in by_seed[0]])  # each row's fold
    out = {"seeds": [r["seed"] for r in reports], "holdout": reports[0]["holdout"], "mirror": reports[0]["mirror"],
           "n": int(len(y))}
    flat = np.zeros(len(EMOTIONS))
    for mode in PB_MODES:
        tempered = [np.concatenate(_cross_fitted_log_likelihood(folds, mode)) for folds in by_seed]  # K x (n, E)
        mixture = ensemble_log_likelihood(tempered)
        # the ensemble's own temperature, cross-fitted as the members' are: fold h's from the other folds' rows
        temps = [fit_temperature(mixture[rows != h], y[rows != h], bounds=ENSEMBLE_TEMPERATURE_BOUNDS)
                 for h in range(len(tags))]
        post = bayes(mixture / np.array(temps)[rows][:, None], flat)
        untempered = bayes(mixture, flat)
        members = [float(np.mean(t.argmax(1) == y)) for t in tempered]
        subsets = {}
        for size in range(2, len(tempered)):
            accs = [float(np.mean(bayes(ensemble_log_likelihood([tempered[k] for k in sub]), flat).argmax(1) == y))
                    for sub in itertools.combinations(range(len(tempered)), size)]
            subsets[str(size)] = {"accuracy": accs, "mean": float(np.mean(accs)), "min": float(np.min(accs))}
        labels = [EMOTIONS[i] for i in post.argmax(1)]
        out[mode] = {**score_posteriors(post, y), "labels": labels, "members_accuracy": members,
                     "temperature": temps, "untempered": score_posteriors(untempered, y),
                     "subsets": subsets, "missed": [f"{tags[h]}->{l}" for h, l, k in zip(rows, labels, y)
                                                    if l != EMOTIONS[k]]}
    return out


def _trained(clips: Sequence[Clip], preset: Preset, view: str, progress: bool,
             cache: Path | None) -> tuple[TrainedRNNPB, float | None]:
    """train(), or the cached network at `cache` when it was trained on the same preset and clips; (model, seconds or None)."""
    from emosim.model.checkpoint import load_checkpoint, save_checkpoint

    key = [[c.emotion, int(c.take), str(c.subject)] for c in clips]
    if cache is not None and cache.is_file():
        model, _ = load_checkpoint(cache)
        same = (model.preset.training_dict(model.behaviour) == preset.training_dict(model.behaviour)
                and [[e, int(t), str(s)] for e, t, s in zip(model.emotions, model.takes, model.subjects)] == key)
        if same:
            return model, None
    res = train(clips, preset, view=view, progress=progress)
    if cache is not None:
        save_checkpoint(cache, res.model)
    return res.model, res.seconds


class _StudentT:
    """Per-feature Student-t residual density (scale: the Gaussian model's std, `dof` degrees of freedom).

    Duck-types `LikelihoodModel.log_density` for `emotion_posterior`: the
    heavy-tailed alternative the Bandai study measures beside the Gaussian.
    """

    def __init__(self, lik, dof: float = 5.0):
        from scipy.special import gammaln

        self.noise_var, self.temperature, self.pb_mode, self.dof = lik.noise_var, 1.0, lik.pb_mode, float(dof)
        nu = self.dof
        per_feature = gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi)
        self._const = float(per_feature * lik.noise_var.size - 0.5 * np.log(lik.noise_var).sum())

    def log_density(self, residuals: np.ndarray) -> np.ndarray:
        z2 = np.asarray(residuals, dtype=np.float64) ** 2 / self.noise_var
        return self._const - 0.5 * (self.dof + 1) * np.log1p(z2 / self.dof).sum(-1)


#: How `bandai_study` holds takes out: a whole content (walking direction) or one take.
HOLDOUTS = ("content", "take")


def bandai_study(data_dir: str | os.PathLike, seed: int = 0, preset: Preset | None = None,
                 contents: Sequence[str] | None = None, mirror: bool = False, nested: bool = True,
                 progress: bool = False, holdout: str = "content", fold_dir: str | os.PathLike | None = None,
                 max_new_folds: int | None = None, student_dof: float | None = 5.0) -> dict:
    """Eq. 1 on the Bandai walks, each take scored by a network that never saw it; temperatures fitted two ways.

    A take is one file, dataset-1_{content}_{style}_{id}.bvh; the walks hold
    one take (id 001) per content (walk, walk-back, walk-left, walk-right)
    and style, so 20 of the five emotions' styles.

    * `holdout="content"`: leave one content out (4 folds of 5 takes):
      each held-out take's walking direction is unseen.
    * `holdout="take"`: leave one take out (20 folds of 1 take): the other
      19 takes, the held-out take's other emotions in the same direction
      among them, train each fold's network.

    Temperatures:

    * nested (`nested=True`, content only; the report's "nested"): each outer fold's
      temperature, baseline scale and pb_mode come from an inner
      leave-one-content-out over its own training contents. Strict, but the
      inner networks learn from one content fewer than the outer one, so
      their temperature does not fit it.
    * cross-fitted (always; "cross_fitted"): fold h's temperature, scale and
      pb_mode come from the held-out predictions of the other folds'
      networks, which learn from as many takes as fold h's. No test take
      of fold h is scored to fit them, but those networks did learn from it.

    `mirror`: every network also learns the left-right mirror image of each
    of its training walks (`Clip.mirrored`, same emotion and PB): with one
    take per content, a held-out walk-left then has a mirrored walk-right
    beside it in training. `fold_dir`: each fold's result is kept there as
    JSON and read back by a later call with the same settings;
    `max_new_folds`: train at most that many folds in this call (the report
    then covers the folds done so far, `complete` False), so a long
    protocol can run in pieces. `student_dof`: also score each held-out
    take under a per-feature Student-t residual density (`_StudentT`) at the
    centroids ("student_t" in the report; None: not). Each fold also keeps,
    at the centroids, every feature's part of the log-likelihood and its mean
    residual in noise std (`feature_log_likelihood`; the fold's "features"),
    so that a miss can be read without training the fold again.
    """
    from emosim.data.bandai import load_bandai
    from emosim.model.case_studies import BANDAI_WALKS

    if holdout not in HOLDOUTS:
        raise ConfigError(f"holdout={holdout!r}: expected one of {', '.join(HOLDOUTS)}")
    if holdout == "take" and nested:
        raise ConfigError("holdout='take' with nested=True: the inner folds would train 19 networks per fold; "
                          "use nested=False (cross-fitted temperatures)")
    contents = list(contents or BANDAI_WALKS)
    folder = Path(data_dir)
    clips: dict[tuple[str, str], Clip] = {}
    for content in contents:
        for path in sorted(folder.glob(f"dataset-1_{content}_*.bvh")):
            clip = load_bandai(path)
            if clip.emotion in EMOTIONS:
                clips[(content, clip.emotion)] = clip.replace(source=str(path))
    if not clips:
        raise DataError(f"{folder}: no Bandai walk files dataset-1_{{{','.join(contents)}}}_*.bvh")
    preset = (preset or get_preset("fast")).with_(seed=seed)

    def fit(held: set) -> TrainedRNNPB:
        tr = [c for key, c in clips.items() if key[0] not in held and key not in held]
        return train(tr + ([c.mirrored() for c in tr] if mirror else []), preset, progress=progress).model

    plan = ([(held, {held}) for held in contents] if holdout == "content"
            else [(f"{k}:{e}", {(k, e)}) for k, e in clips])
    settings = {"seed": seed, "mirror": mirror, "holdout": holdout, "preset": preset.training_dict(next(iter(clips.values())).behaviour),
                "student_dof": student_dof, "nested": nested}
    folds, new = [], 0
    for tag, held in plan:
        cache = Path(fold_dir) / f"fold_{holdout}_{tag.replace(':', '_')}_s{seed}{'_mirror' if mirror else ''}.json" \
            if fold_dir else None
        if cache is not None and cache.is_file():
            import json

            kept = json.loads(cache.read_text())
            if kept.get("settings") == json.loads(json.dumps(settings)):
                folds.append(kept["fold"])
                continue
        if max_new_folds is not None and new >= max_new_folds:
            continue
        te = [c for key, c in clips.items() if key[0] in held or key in held]
        t0 = time.perf_counter()
        model = fit(held)
        seconds = time.perf_counter() - t0
        new += 1
        names = model.emotion_names
        rec = recognize(model, te)
        raw_t = _posteriors(model, te)
        fold = {"held_out": tag, "files": [c.source for c in te], "truth": [c.emotion for c in te],
                "pb_nearest_labels": rec.labels, "y": [names.index(c.emotion) for c in te],
                "raw_log_likelihood": {m: p.raw_log_likelihood.tolist() for m, p in raw_t.items()},
                "distances": rec.distances.tolist(), "train_seconds": seconds}
        # what each feature adds to the centroid likelihoods, and the mean residual behind it, for reading a miss
        feat, offset, frames = feature_log_likelihood(model, te, model.centroids()[1])
        fold["features"] = {"log_likelihood": feat.tolist(), "mean_residual_z": offset.tolist(),
                            "frames": frames.tolist(), "noise_var": model.likelihood.noise_var.tolist()}
        if student_dof is not None:
            st = emotion_posterior(model, te, pb_mode="centroid", likelihood=_StudentT(model.likelihood, student_dof))
            fold["raw_log_likelihood_student"] = st.raw_log_likelihood.tolist()
        if nested:
            fold["nested"] = _inner_fit(fit, clips, contents, held.copy().pop())
            t = fold["nested"]
            fold["nested"]["test"] = _scores(raw_t, rec.distances, np.array(fold["y"]), t["temperature"], t["tau"],
                                             rec.labels, names)
        if cache is not None:
            atomic_write_json(cache, {"settings": settings, "fold": fold})
        folds.append(fold)
    if len(folds) < 2:
        return {"seed": seed, "mirror": mirror, "holdout": holdout, "complete": False, "folds_done": len(folds),
                "folds_total": len(plan), "folds": folds}
    return {"seed": seed, "mirror": mirror, "holdout": holdout, "complete": len(folds) == len(plan),
            "folds_done": len(folds), "folds_total": len(plan), "n": int(sum(len(f["y"]) for f in folds)),
            "pb_nearest_accuracy": float(np.mean([l == t for f in folds
                                                  for l, t in zip(f["pb_nearest_labels"], f["truth"])])),
            "nested": _pool_nested(folds) if nested else None, "cross_fitted": _cross_fit(folds),
            "student_t": _cross_fit_student(folds, student_dof) if student_dof is not None else None, "folds": folds}


def _cross_fitted_temperatures(folds: list[dict], raw) -> list[float]:
    """Per fold, the temperature fitted on the other folds' held-out takes; `raw(fold)` gives a fold's log-likelihoods."""
    out = []
    for h in range(len(folds)):
        others = [g for k, g in enumerate(folds) if k != h]
        out.append(fit_temperature(np.concatenate([raw(g) for g in others]), np.concatenate([g["y"] for g in others])))
    return out


def _cross_fit_student(folds: list[dict], dof: float) -> dict:
    """The Student-t centroid scores, each fold's temperature fitted on the other folds' held-out takes."""
    temps = _cross_fitted_temperatures(folds, lambda g: g["raw_log_likelihood_student"])
    posts = [bayes(np.asarray(f["raw_log_likelihood_student"]) / t, np.zeros(len(EMOTIONS))) for f, t in zip(folds, temps)]
    y = np.concatenate([f["y"] for f in folds])
    p = np.concatenate(posts)
    return {"dof": dof, **score_posteriors(p, y), "labels": [EMOTIONS[i] for i in p.argmax(1)]}


def _inner_fit(fit, clips: dict, contents: Sequence[str], held: str) -> dict:
    """Temperatures, the baseline's scale and the pb_mode from an inner leave-one-content-out without `held`."""
    val_raw: dict[str, list[np.ndarray]] = {m: [] for m in PB_MODES}
    val_d, val_y = [], []
    for inner in (c for c in contents if c != held):
        m_in = fit({held, inner})
        va = [c for (k, _), c in clips.items() if k == inner]
        for mode, p in _posteriors(m_in, va).items():
            val_raw[mode].append(p.raw_log_likelihood)
        val_d.append(recognize(m_in, va).distances)
        val_y += [m_in.emotion_names.index(c.emotion) for c in va]
    yv = np.array(val_y)
    acc = {m: float(np.mean(np.concatenate(v).argmax(1) == yv)) for m, v in val_raw.items()}
    return {"temperature": {m: fit_temperature(np.concatenate(v), yv) for m, v in val_raw.items()},
            "tau": fit_distance_scale(np.concatenate(val_d), yv), "validation_accuracy": acc,
            "pb_mode_kept": max(PB_MODES, key=lambda m: (acc[m], m == "centroid"))}  # ties: the simpler one


def _pool_nested(folds: list[dict]) -> dict:
    """Scores over all held-out takes of the folds together, each fold at its inner-fitted values."""
    y = np.concatenate([f["y"] for f in folds])
    pooled = lambda key: np.concatenate([np.asarray(f["nested"]["test"][key]["posterior"]) for f in folds])  # noqa: E731
    kept = np.concatenate([np.asarray(f["nested"]["test"][f["nested"]["pb_mode_kept"]]["posterior"]) for f in folds])
    checks = [_prior_check_raw(f, f["nested"]["pb_mode_kept"], f["nested"]["temperature"][f["nested"]["pb_mode_kept"]])
              for f in folds]
    return {"baseline_distance_softmax": score_posteriors(pooled("baseline_distance_softmax"), y),
            **{m: score_posteriors(pooled(m), y) for m in PB_MODES}, "kept": score_posteriors(kept, y),
            "pb_mode_kept": [f["nested"]["pb_mode_kept"] for f in folds],
            "validation_accuracy": {m: float(np.mean([f["nested"]["validation_accuracy"][m] for f in folds]))
                                    for m in PB_MODES},
            "prior_check": _pool_checks(checks)}


def _cross_fitted_log_likelihood(folds: list[dict], mode: str) -> list[np.ndarray]:
    """Each fold's raw log-likelihoods in `mode` over the temperature fitted on the other folds' held-out takes."""
    temps = _cross_fitted_temperatures(folds, lambda g: g["raw_log_likelihood"][mode])
    return [np.asarray(f["raw_log_likelihood"][mode]) / t for f, t in zip(folds, temps)]


def _cross_fit(folds: list[dict]) -> dict:
    """Each fold's temperature, scale and pb_mode fitted on the other folds' held-out predictions."""
    posts: dict[str, list[np.ndarray]] = {m: [] for m in (*PB_MODES, "baseline_distance_softmax", "kept")}
    temps, kept, checks = [], [], []
    fitted = {m: _cross_fitted_temperatures(folds, lambda g, m=m: g["raw_log_likelihood"][m]) for m in PB_MODES}
    for h, f in enumerate(folds):
        others = [g for k, g in enumerate(folds) if k != h]
        yo = np.concatenate([g["y"] for g in others])
        t = {m: fitted[m][h] for m in PB_MODES}
        acc = {m: float(np.mean(np.concatenate([g["raw_log_likelihood"][m] for g in others]).argmax(1) == yo))
               for m in PB_MODES}
        keep = max(PB_MODES, key=lambda m: (acc[m], m == "centroid"))
        tau = fit_distance_scale(np.concatenate([g["distances"] for g in others]), yo)
        for m in PB_MODES:
            posts[m].append(bayes(np.asarray(f["raw_log_likelihood"][m]) / t[m], np.zeros(len(EMOTIONS))))
        posts["kept"].append(posts[keep][-1])
        posts["baseline_distance_softmax"].append(distance_softmax(np.asarray(f["distances"]), tau))
        temps.append({**t, "tau": tau})
        kept.append(keep)
        checks.append(_prior_check_raw(f, keep, t[keep]))
    y = np.concatenate([f["y"] for f in folds])
    return {**{k: {**score_posteriors(np.concatenate(v), y), "labels": [EMOTIONS[i] for i in np.concatenate(v).argmax(1)]}
               for k, v in posts.items()},
            "temperature": temps, "pb_mode_kept": kept, "prior_check": _pool_checks(checks)}


def _prior_check_raw(fold: dict, mode: str, temperature: float) -> dict:
    """`prior_check` of a fold's stored raw log-likelihoods in one pb_mode at a temperature."""
    raw = np.asarray(fold["raw_log_likelihood"][mode])
    post = EmotionPosterior(emotions=tuple(EMOTIONS), log_likelihood=raw, raw_log_likelihood=raw,
                            log_prior=np.zeros_like(raw), posterior=bayes(raw, np.zeros(raw.shape[1])),
                            pb=np.zeros(raw.shape + (0,)), temperature=1.0, pb_mode=mode)
    return _prior_check_at(post, temperature, fold["truth"])


def _pool_checks(checks: list[dict]) -> dict:
    """Prior checks of several folds as one."""
    n = sum(c["n"] for c in checks)
    mean = lambda k: float(sum(c[k] * c["n"] for c in checks) / n)  # noqa: E731
    return {"mass": checks[0]["mass"], "n": n, "max_abs_error": max(c["max_abs_error"] for c in checks),
            "max_log_odds_error": max(c["max_log_odds_error"] for c in checks),
            "map_moved_to_prior": sum(c["map_moved_to_prior"] for c in checks),
            "posterior_on_prior_emotion_before": mean("posterior_on_prior_emotion_before"),
            "posterior_on_prior_emotion_after": mean("posterior_on_prior_emotion_after")}


def _prior_check_at(raw: EmotionPosterior, temperature: float, truth: Sequence[str]) -> dict:
    """`prior_check` of untempered posteriors at a temperature, the prior on the emotion after each truth."""
    names = list(raw.emotions)
    tempered = dataclasses.replace(raw, log_likelihood=raw.raw_log_likelihood / temperature,
                                   temperature=temperature).with_prior(np.zeros(len(names)))
    return prior_check(tempered, [names[(names.index(t) + 1) % len(names)] for t in truth])


def prior_check(post: EmotionPosterior, wrong: Sequence[str], mass: float = 0.9) -> dict:
    """Eq. 1 with a prior of `mass` on a wrong emotion per sequence, against prior x likelihood by hand.

    Args:
        post: posteriors under a uniform prior (so the posterior is the normalised likelihood).
        wrong: per sequence, the emotion the prior favours.
        mass: its prior probability (the others share 1 - mass).
    Returns:
        max_abs_error: largest difference between `with_prior`'s posterior and
        prior x likelihood renormalised by hand; max_log_odds_error: the same for
        the log-odds of the favoured emotion against every other (Bayes: they
        move by exactly log(mass / other's prior), also where the posterior
        underflows); how many MAP labels move to the favoured emotion; the mean
        posterior on it before and after.
    """
    E = len(post.emotions)
    prior = np.full((len(wrong), E), (1.0 - mass) / (E - 1))
    idx = np.array([post.emotions.index(w) for w in wrong])
    rows = np.arange(len(idx))
    prior[rows, idx] = mass
    moved = post.with_prior(np.log(prior))
    lik = np.exp(post.log_likelihood - post.log_likelihood.max(1, keepdims=True))
    hand = prior * lik / (prior * lik).sum(1, keepdims=True)
    before, after = post.log_posterior, moved.log_posterior
    shift = (after[rows, idx][:, None] - after) - (before[rows, idx][:, None] - before)
    expected = np.log(mass) - np.log(prior)
    return {"mass": mass, "n": len(wrong), "max_abs_error": float(np.abs(moved.posterior - hand).max()),
            "max_log_odds_error": float(np.abs(shift - expected).max()),
            "map_moved_to_prior": int(sum(l == w for l, w in zip(moved.labels, wrong))),
            "posterior_on_prior_emotion_before": float(post.posterior[rows, idx].mean()),
            "posterior_on_prior_emotion_after": float(moved.posterior[rows, idx].mean())}


def _summary_row(test: dict) -> dict:
    """The headline numbers of one test block."""
    row = {"pb_nearest_accuracy": test["pb_nearest_accuracy"]}
    for key in ("centroid", "region", "baseline_distance_softmax"):
        t = test[key]
        row[key] = {k: t[k] for k in ("accuracy", "ece", "brier", "nll") if k in t}
        if "temperature" in t:
            row[key]["temperature"] = t["temperature"]
    return row


def _pooled(reports: list[dict], key: str) -> dict:
    """Calibration of one posterior kind over several reports' test sets together."""
    post = np.concatenate([np.asarray(r["test"][key]["posterior"]) for r in reports])
    y = np.concatenate([[EMOTIONS.index(t) for t in r["truth"]] for r in reports])
    return score_posteriors(post, y)


def run_cli(args) -> dict:
    """`emosim experiment posterior synthetic|bandai` (emosim/cli/experiment_cmd.py): run, write, print the summary."""
    import json

    import torch

    from emosim.plots import plot_pb_posterior, plot_posterior_stream, plot_reliability

    torch.set_num_threads(max(1, args.threads))
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    ensemble = getattr(args, "ensemble", False)
    if ensemble and len(set(seeds)) < 2:
        raise ConfigError(f"--ensemble with --seeds {args.seeds}: an ensemble needs two or more different seeds")
    out = args.out
    summary: dict = {"study": args.study, "seeds": seeds}
    if args.study == "synthetic":
        for case in [c for c in args.cases.split(",") if c]:
            reports, members = [], []
            for seed in seeds:
                rep, model = synthetic_study(case, seed, progress=True, models=args.models)
                atomic_write_json(out / f"synthetic_{case}_s{seed}.json", rep)
                reports.append(rep)
                members.append(model)
                if seed == seeds[0]:
                    names = model.emotion_names
                    plot_pb_posterior(model, out / f"pb_posterior_{case}.png", np.asarray(rep["pb_recognised"]),
                                      np.asarray(rep["test"]["centroid"]["posterior"]), truth=rep["truth"],
                                      title=f"{case}: unseen takes in PB space, coloured by the posterior (seed {seed})")
                    kept = rep.get("streams", {}).get("kept")
                    if kept:
                        t = np.arange(len(kept["posterior"])) / kept["fps"]
                        plot_posterior_stream(t, np.asarray(kept["posterior"]), names, out / f"stream_{case}.png",
                                              switch_s=kept["seam_frame"] / kept["fps"],
                                              pb_confidence=np.asarray(kept["pb_confidence"]),
                                              pb_labels=kept["pb_labels"],
                                              title=f"{case}: {kept['first']} then {kept['second']} (seed {seed})")
            pooled = {k: _pooled(reports, k) for k in ("centroid", "region", "baseline_distance_softmax")}
            plot_reliability(pooled["centroid"]["bins"], out / f"reliability_{case}.png",
                             title=f"{case}, unseen takes, seeds {args.seeds}",
                             baseline=pooled["baseline_distance_softmax"]["bins"])
            summary[case] = {"per_seed": [_summary_row(r["test"]) for r in reports],
                             "pooled": {k: {m: v[m] for m in ("n", "accuracy", "ece", "brier", "nll")}
                                        for k, v in pooled.items()},
                             "pb_nearest_accuracy_mean": float(np.mean([r["test"]["pb_nearest_accuracy"] for r in reports])),
                             "streams": [{k: r["streams"][k] for k in ("n_pairs", "map_within", "pb_nearest_within",
                                                                         "map_reached_within",
                                                                         "pb_nearest_reached_within",
                                                                         "map_settled_median_s",
                                                                         "pb_nearest_settled_median_s", "temperature")}
                                         for r in reports if "streams" in r],
                             "streams_nll": [{k: r["streams_nll"][k] for k in ("n_pairs", "map_within",
                                                                             "map_reached_within",
                                                                             "map_settled_median_s", "temperature")}
                                             for r in reports if "streams_nll" in r],
                             "prior_check": [r["prior_check"] for r in reports]}
            if ensemble:
                ens = synthetic_ensemble(reports, members)
                atomic_write_json(out / f"synthetic_{case}_ensemble.json", ens)
                row = {k: ens[k] for k in ("seeds", "members_map_accuracy", "pb_nearest_accuracy_mean",
                                           "pb_nearest_vote_accuracy", "temperature", "stream_temperature")}
                for k in ("map", "map_untempered"):
                    row[k] = {m: ens[k][m] for m in ("n", "accuracy", "ece", "brier", "nll")}
                for k in ("streams", "streams_untempered"):
                    if k in ens:
                        row[k] = ens[k]
                summary[case]["ensemble"] = row
    else:
        if args.data is None:
            raise ConfigError("posterior bandai needs --data (the folder of dataset-1_*.bvh files)")
        complete = []
        for seed in seeds:
            rep = bandai_study(args.data, seed, mirror=args.mirror, progress=True, holdout=args.holdout,
                               nested=not args.no_nested and args.holdout == "content", fold_dir=out / "folds",
                               max_new_folds=args.max_new_folds)
            tag = f"{'take_' if args.holdout == 'take' else ''}{'mirror_' if args.mirror else ''}s{seed}"
            atomic_write_json(out / f"bandai_{tag}.json", rep)
            if "n" not in rep:  # fewer than two folds done yet
                summary[f"seed_{seed}"] = {k: rep[k] for k in ("folds_done", "folds_total")}
                continue
            row = {"n": rep["n"], "pb_nearest_accuracy": rep["pb_nearest_accuracy"], "complete": rep["complete"],
                   "folds_done": rep["folds_done"], "folds_total": rep["folds_total"]}
            if rep["student_t"] is not None:
                row["student_t"] = {m: rep["student_t"][m] for m in ("dof", "accuracy", "ece", "brier", "nll")}
            for how in ("nested", "cross_fitted"):
                if rep[how] is None:
                    continue
                row[how] = {k: {m: rep[how][k][m] for m in ("accuracy", "ece", "brier", "nll", "mean_confidence")}
                            for k in ("centroid", "region", "kept", "baseline_distance_softmax")}
                row[how].update(pb_mode_kept=rep[how]["pb_mode_kept"], prior_check=rep[how]["prior_check"])
            summary[f"seed_{seed}"] = row
            if rep["complete"]:
                complete.append(rep)
            best = rep["nested"] or rep["cross_fitted"]
            plot_reliability(best["kept"]["bins"], out / f"reliability_bandai_{tag}.png",
                             title=f"Bandai walks, leave one {args.holdout} out, seed {seed}",
                             baseline=best["baseline_distance_softmax"]["bins"])
        if ensemble:
            if len(complete) < 2:
                summary["ensemble"] = {"note": f"{len(complete)} seed(s) complete; the ensemble needs two or more"}
            else:
                ens = bandai_ensemble(complete)
                tag = f"{'take_' if args.holdout == 'take' else ''}{'mirror_' if args.mirror else ''}ensemble"
                atomic_write_json(out / f"bandai_{tag}.json", ens)
                summary["ensemble"] = {k: ens[k] for k in ("seeds", "n")}
                for mode in PB_MODES:
                    summary["ensemble"][mode] = {k: ens[mode][k] for k in ("accuracy", "ece", "brier", "nll",
                                                                           "members_accuracy", "missed")}
                    summary["ensemble"][mode]["subsets"] = {k: {"mean": v["mean"], "min": v["min"]}
                                                            for k, v in ens[mode]["subsets"].items()}
                    summary["ensemble"][mode]["untempered"] = {k: ens[mode]["untempered"][k]
                                                               for k in ("accuracy", "ece", "brier", "nll")}
    name = args.study + ("_take" if args.study == "bandai" and args.holdout == "take" else "") + (
        "_mirror" if args.study == "bandai" and args.mirror else "")
    atomic_write_json(out / f"{name}.json", summary)
    print(json.dumps(summary, indent=2))
    return summary
