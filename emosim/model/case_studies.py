"""The paper's two case studies, reproduced on data the project makes itself.

Case 1 (generation): one network per behaviour (stand, walk) on 26-joint clips
of the five emotions at 120 Hz; generate each trained PB and all ten
midpoints; measure the closed-loop error against the training clips and
whether each midpoint's speed / head pitch / arm swing lie between its parents;
the round trip (each generated clip recognised: does it give back its PB?,
`emosim.model.roundtrip`) and, in the same 26-joint view, recognition of
unseen takes.

Case 2 (personalised recognition): train on one subject's 9-joint upper body
at 30 Hz (Kinect-like), recognise other takes of the same subject; the paper's
Table 2 (PB distances, rows = training emotion, columns = recognised
emotion), accuracy and iterations to converge.

`emosim experiment case1 | case2 | bandai | interval-truth` runs them
(emosim/cli/experiment_cmd.py); their figures are in emosim.plots.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from emosim.constants import EMOTIONS, ROOT_JOINT, view_index
from emosim.data.clip import Clip
from emosim.data.metrics import emotion_features, motion_energy_mps
from emosim.io import atomic_write_json, atomic_write_text
from emosim.model.checkpoint import save_checkpoint
from emosim.model.config import Preset, get_preset
from emosim.model.generate import generate, pb_targets
from emosim.model.recognize import distance_table, recognize
from emosim.model.roundtrip import round_trip_report
from emosim.model.train import train
from emosim.model.trained import TrainedRNNPB
from emosim.plots import plot_distance_table, plot_pb_space

__all__ = ["case1_generation", "case2_recognition", "bandai_walk_study", "walk_contents_study", "BANDAI_WALKS",
           "closed_loop_report", "midpoint_report", "interval_truth_report", "features_between", "table_markdown",
           "table_csv", "MIDPOINT_FEATURES"]

MIDPOINT_FEATURES: tuple[str, ...] = ("speed_mps", "head_pitch_deg", "arm_swing_m")


def _relative_pose(clip: Clip) -> np.ndarray:
    """(T, J, 3) positions minus the root, a phase-sensitive but position-free view."""
    r = view_index(clip.view, ROOT_JOINT[clip.view])
    return clip.positions - clip.positions[:, r:r + 1]


def closed_loop_report(model: TrainedRNNPB, clips: Sequence[Clip], seconds: float | None = None) -> dict:
    """Generate each training emotion's centroid PB and compare with its training clips.

    Returns per emotion: finite, mean-pose error (m, mean over joints of the
    distance between time-averaged root-relative poses), frame RMSE over the
    first second (m), the emotion features of generated vs training clip, and
    whether the motion lasts: `motion_energy_mps` (joint speed relative to the
    root) of the training clip and of each whole second generated, and
    `energy_last_second_ratio`, the last second's over the training clip's
    (near 0: the closed loop has settled on a still pose).
    """
    out = {}
    for name, pb in pb_targets(model, "trained"):
        ref = [c for c in clips if c.emotion == name][0]
        secs = seconds if seconds is not None else ref.duration_s
        gen = generate(model, pb, secs, out_fps=ref.fps if ref.view == model.encoder.view else None, emotion=name)
        ref_v = ref.upper() if model.encoder.view == "upper" else ref
        finite = bool(np.isfinite(gen.positions).all())
        a, b = _relative_pose(gen), _relative_pose(ref_v)
        mean_pose_err = float(np.linalg.norm(a.mean(0) - b.mean(0), axis=-1).mean())
        n1 = min(len(a), len(b), int(ref_v.fps) + 1)
        rmse_1s = float(np.sqrt(((a[:n1] - b[:n1]) ** 2).sum(-1).mean()))
        fg, fr = emotion_features(gen), emotion_features(ref_v)
        per_s = int(round(gen.fps))
        energy = [motion_energy_mps(gen.frames(k * per_s, (k + 1) * per_s + 1))
                  for k in range(max(1, (gen.n_frames - 1) // per_s))]
        e_ref = motion_energy_mps(ref_v)
        out[name] = {"finite": finite, "mean_pose_error_m": mean_pose_err, "rmse_first_second_m": rmse_1s,
                     "generated": {k: fg[k] for k in MIDPOINT_FEATURES},
                     "training": {k: fr[k] for k in MIDPOINT_FEATURES},
                     "motion_energy_mps": {"training": e_ref, "generated_by_second": energy},
                     "energy_last_second_ratio": energy[-1] / max(e_ref, 1e-12)}
    return out


def midpoint_report(model: TrainedRNNPB, seconds: float, out_fps: float | None = None, tol: float = 0.05,
                    warmup_s: float = 1.0) -> dict:
    """For every pair of emotions, generate parents and their PB midpoint; which features fall between.

    A feature is "between" when it lies in [min, max] of the two generated
    parents, widened by `tol` times the parents' difference (generation noise).
    Every clip (parents and midpoints alike) is generated for `warmup_s` +
    `seconds` and measured on the last `seconds` only: generation starts from
    a training start pose (`generate.start_features`: a parent's own, the
    blend of both parents' for a midpoint), and the transient from that
    borrowed pose onto the PB's own attractor is not part of the motion the
    PB encodes (`fast` preset, seeds 0-4, before the blended start: standing
    midpoints between their parents on >= 2 features 5, 5, 3, 7, 6 of 10
    without the transient vs 5, 4, 4, 5, 4 with it; walks about the same,
    7-9 of 10 either way).
    """

    def features(pb, emotion):
        clip = generate(model, pb, seconds + warmup_s, out_fps=out_fps, emotion=emotion)
        skip = int(round(warmup_s * clip.fps))
        return emotion_features(clip.frames(skip)), clip

    trained = dict(pb_targets(model, "trained"))
    feats = {n: features(pb, n)[0] for n, pb in trained.items()}
    out = {}
    for (name, pb) in pb_targets(model, "midpoints"):
        a, b = name.split("+")
        fm, gen = features(pb, None)
        between = features_between(fm, feats[a], feats[b], tol)
        out[name] = {"pb": pb.tolist(), "features": {k: fm[k] for k in MIDPOINT_FEATURES},
                     "parents": {a: {k: feats[a][k] for k in MIDPOINT_FEATURES},
                                 b: {k: feats[b][k] for k in MIDPOINT_FEATURES}},
                     "between": between, "n_between": int(sum(between.values())),
                     "finite": bool(np.isfinite(gen.positions).all())}
    return out


def features_between(mid: dict, a: dict, b: dict, tol: float) -> dict[str, bool]:
    """Per feature: does `mid` lie in [min, max] of `a` and `b`, widened by `tol` times their difference?"""
    out = {}
    for k in MIDPOINT_FEATURES:
        lo, hi = sorted((a[k], b[k]))
        out[k] = bool(lo - tol * (hi - lo) <= mid[k] <= hi + tol * (hi - lo))
    return out


def interval_truth_report(behaviour: str, takes: Sequence[int] = tuple(range(10)), subject: str = "s2",
                          duration_s: float = 5.0, fps: float = 120.0, tol: float = 0.05) -> dict:
    """The midpoint check applied to the synthetic data's own interval emotions.

    For every pair of emotions, `synth_blend_clip` makes the true half-way
    emotion (every style parameter blended). The same test as
    `midpoint_report` (>= 2 of the 3 features between the parents) is then
    applied two ways:

    * per take: each take of the blend against the same take of both parents;
    * in expectation: feature means over all `takes`.

    This is the most a model of these data can be asked for. A pair that
    fails in expectation fails for the generator itself, not for the network.
    """
    from emosim.data.synth import synth_blend_clip, synth_clip

    par = {e: [emotion_features(synth_clip(e, behaviour, subject=subject, take=k, duration_s=duration_s, fps=fps))
               for k in takes] for e in EMOTIONS}
    mean = lambda fs: {k: float(np.mean([f[k] for f in fs])) for k in MIDPOINT_FEATURES}  # noqa: E731
    pairs = {}
    for a, b in itertools.combinations(EMOTIONS, 2):
        mid = [emotion_features(synth_blend_clip(a, b, behaviour, subject=subject, take=k, duration_s=duration_s, fps=fps))
               for k in takes]
        per_take = [int(sum(features_between(m, pa, pb, tol).values()) >= 2) for m, pa, pb in zip(mid, par[a], par[b])]
        expected = features_between(mean(mid), mean(par[a]), mean(par[b]), tol)
        pairs[f"{a}+{b}"] = {"takes_between_ge2": int(sum(per_take)), "expected_between": expected,
                             "expected_ge2": bool(sum(expected.values()) >= 2), "expected_features": mean(mid),
                             "expected_parents": {a: mean(par[a]), b: mean(par[b])}}
    return {"behaviour": behaviour, "takes": list(takes), "pairs": pairs,
            "takes_between_ge2": int(sum(p["takes_between_ge2"] for p in pairs.values())),
            "takes_total": len(takes) * len(pairs),
            "expected_ge2": int(sum(p["expected_ge2"] for p in pairs.values()))}


def table_markdown(names: Sequence[str], table: np.ndarray, title: str = "") -> str:
    """Table 2 as markdown: rows = training emotion, columns = recognised emotion."""
    lines = [f"**{title}**", ""] if title else []
    lines.append("| Train \\ Rec. | " + " | ".join(names) + " |")
    lines.append("|---" * (len(names) + 1) + "|")
    for i, n in enumerate(names):
        # Bold: the nearest trained emotion of each recognised column.
        cells = [f"**{v:.4f}**" if i == np.nanargmin(table[:, j]) else f"{v:.4f}" for j, v in enumerate(table[i])]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table_csv(names: Sequence[str], table: np.ndarray) -> str:
    """Table 2 as CSV (first column: training emotion)."""
    rows = ["train\\recognised," + ",".join(names)]
    rows += [n + "," + ",".join(f"{v:.6f}" for v in table[i]) for i, n in enumerate(names)]
    return "\n".join(rows) + "\n"


def _summary(model: TrainedRNNPB, result) -> dict:
    return {"train_seconds": result.seconds, "final_loss": result.final_loss, "epochs": result.state.epoch,
            "min_pb_distance": model.min_pb_distance(), "min_centroid_distance": model.min_centroid_distance(),
            "trained_pb": {n: c.tolist() for n, c in zip(*model.centroids())}}


def case1_generation(out_dir: str | os.PathLike, preset: Preset | None = None, subject: str = "s2", takes=(0, 1),
          behaviours: Sequence[str] = ("stand", "walk"), duration_s: float = 5.0, fps: float = 120.0,
          long_seconds: float = 10.0, test_takes: Sequence[int] = (2, 3), progress: bool = False) -> dict:
    """Case 1 on synthetic 26-joint clips; writes checkpoints, generated clips and case1.json to out_dir.

    Beside generation: the round trip (`round_trip_report`) and the accuracy of
    recognising `test_takes` (unseen takes of the same subject) with the same
    26-joint network.
    """
    from emosim.data.synth import synth_clip

    preset = preset or get_preset("fast")
    out = Path(out_dir)
    report: dict = {"preset": preset.name, "subject": subject, "takes": list(takes), "behaviours": {}}
    for beh in behaviours:
        clips = [synth_clip(e, beh, subject=subject, take=k, duration_s=duration_s, fps=fps)
                 for e in EMOTIONS for k in takes]
        res = train(clips, preset, progress=progress)
        model = res.model
        save_checkpoint(out / f"{beh}.pt", model, res.state)
        entry = _summary(model, res)
        entry["closed_loop"] = closed_loop_report(model, clips)
        entry["closed_loop_long"] = closed_loop_report(model, clips, seconds=long_seconds)
        # emotions whose closed loop settles on a still pose (last second under a fifth of the training motion)
        entry["still_by_end_of_long"] = [n for n, r in entry["closed_loop_long"].items()
                                         if r["energy_last_second_ratio"] < 0.2]
        mids = midpoint_report(model, duration_s, out_fps=fps)
        # the same check on the data's own interval emotions: a pair the generator's blend fails, the net may too
        interval_truth_takes = tuple(range(10))
        truth = interval_truth_report(beh, takes=interval_truth_takes, subject=subject, duration_s=duration_s,
                                      fps=fps)["pairs"]
        for name, m in mids.items():
            m["data_interval_expected_ge2"] = truth[name]["expected_ge2"]
            m["data_interval_takes_between_ge2"] = truth[name]["takes_between_ge2"]
        entry["midpoints"] = mids
        entry["midpoint_warmup_s"] = 1.0  # midpoint_report's default: the transient is not measured
        entry["midpoints_between_ge2"] = int(sum(m["n_between"] >= 2 for m in mids.values()))
        entry["midpoints_failing"] = sorted(n for n, m in mids.items() if m["n_between"] < 2)
        entry["data_interval_failing"] = sorted(n for n, t in truth.items() if not t["expected_ge2"])
        # per take: the pairs whose true interval fails on at least one of the data's takes
        n_takes = len(interval_truth_takes)
        entry["data_interval_failing_takes"] = sorted(n for n, t in truth.items() if t["takes_between_ge2"] < n_takes)
        entry["midpoints_failing_where_data_passes"] = sorted(
            n for n in entry["midpoints_failing"] if n not in entry["data_interval_failing_takes"])
        entry["round_trip"] = round_trip_report(model, seconds=duration_s)
        if test_takes:
            unseen = [synth_clip(e, beh, subject=subject, take=k, duration_s=duration_s, fps=fps)
                      for e in EMOTIONS for k in test_takes]
            rec = recognize(model, unseen)
            entry["unseen_takes"] = {"takes": list(test_takes), "accuracy": rec.accuracy([c.emotion for c in unseen]),
                                     "labels": rec.labels, "truth": [c.emotion for c in unseen]}
        for name, pb in pb_targets(model, "trained") + pb_targets(model, "midpoints"):
            generate(model, pb, duration_s, out_fps=fps).replace(take=0).save(out / "generated" / f"{beh}_{name}.npz")
        report["behaviours"][beh] = entry
    atomic_write_json(out / "case1.json", report)
    return report


def case2_recognition(out_dir: str | os.PathLike, preset: Preset | None = None, subject: str = "s2", train_takes=(0, 1),
          test_takes=(2, 3), behaviour: str = "stand", duration_s: float = 5.0, stream: bool = True,
          progress: bool = False) -> dict:
    """Case 2 on synthetic Kinect-like clips; writes the model, Table 2 (csv/md/png), PB plot and case2.json."""
    from emosim.data.synth import synth_kinect_clip
    from emosim.model.recognize import StreamingRecognizer

    preset = preset or get_preset("fast")
    out = Path(out_dir)
    tr = [synth_kinect_clip(e, behaviour, subject=subject, take=k, duration_s=duration_s)
          for e in EMOTIONS for k in train_takes]
    te = [synth_kinect_clip(e, behaviour, subject=subject, take=k, duration_s=duration_s)
          for e in EMOTIONS for k in test_takes]
    res = train(tr, preset, view="upper", progress=progress)
    model = res.model
    save_checkpoint(out / f"case2_{behaviour}.pt", model, res.state)
    t0 = time.perf_counter()
    rec = recognize(model, te, progress=progress)
    rec_seconds = time.perf_counter() - t0
    truth = [c.emotion for c in te]
    names, table = distance_table(model, rec, truth)
    title = f"PB distances, {behaviour}, subject {subject} (synthetic Kinect)"
    atomic_write_text(out / "table2.csv", table_csv(names, table))
    atomic_write_text(out / "table2.md", table_markdown(names, table, title))
    plot_distance_table(names, table, out / "table2.png", title)
    diag = bool(all(np.nanargmin(table[:, j]) == j for j in range(len(names))))
    report = {"preset": preset.name, "subject": subject, "behaviour": behaviour, "train_takes": list(train_takes),
              "test_takes": list(test_takes), **_summary(model, res),
              "accuracy": rec.accuracy(truth), "labels": rec.labels, "truth": truth,
              "iterations": rec.iterations.tolist(), "iterations_mean": float(rec.iterations.mean()),
              "converged": rec.converged.tolist(), "recognition_seconds": rec_seconds,
              "distance_table": {"rows_train": names, "cols_recognised": names, "values": table.tolist()},
              "diagonal_dominant": diag}
    trajectories = []
    if stream:
        steps_all, per_frame = [], []
        for clip in te[:: max(1, len(test_takes))]:  # one take per emotion
            sr = StreamingRecognizer(model)
            t1 = time.perf_counter()
            steps = sr.run(clip)
            per_frame.append((time.perf_counter() - t1) / len(steps))
            trajectories.append(np.stack([s.pb for s in steps]))
            steps_all.append({"truth": clip.emotion, "final": steps[-1].emotion,
                              "final_confidence": steps[-1].confidence,
                              "correct_fraction_last_half": float(np.mean(
                                  [s.emotion == clip.emotion for s in steps[len(steps) // 2:]]))})
        report["streaming"] = {"per_frame_ms": 1000 * float(np.mean(per_frame)), "clips": steps_all}
    plot_pb_space(model, out / "pb_space.png", rec.pb, rec.labels, trajectories)
    atomic_write_json(out / "case2.json", report)
    return report


BANDAI_WALKS: tuple[str, ...] = ("walk", "walk-left", "walk-right", "walk-back")


def bandai_walk_study(data_dir: str | os.PathLike, out_dir: str | os.PathLike, preset: Preset | None = None,
                contents: Sequence[str] = BANDAI_WALKS, progress: bool = False) -> dict:
    """The Case 1 / Case 2 pipeline on the real Bandai walks (one take per content and style).

    Loads `dataset-1_{content}_{style}_*.bvh` for every content in `contents`
    (not-confident standing in for fear) and runs `walk_contents_study`.
    """
    from emosim.data.bandai import load_bandai

    folder = Path(data_dir)
    clips = {}
    for content in contents:
        for path in sorted(folder.glob(f"dataset-1_{content}_*.bvh")):
            clip = load_bandai(path)
            if clip.emotion in EMOTIONS:
                clips[(content, clip.emotion)] = clip
    if not clips:
        from emosim.errors import DataError

        raise DataError(f"{folder}: no Bandai walk files dataset-1_{{{','.join(contents)}}}_*.bvh")
    return walk_contents_study(clips, out_dir, preset, generation_content=contents[0], progress=progress,
                               report_name="bandai.json", checkpoint_name="bandai_walk.pt")


def walk_contents_study(clips: dict[tuple[str, str], Clip], out_dir: str | os.PathLike, preset: Preset | None = None,
                        generation_content: str = "walk", progress: bool = False, report_name: str = "study.json",
                        checkpoint_name: str = "walk.pt", midpoint_seconds: float = 5.0) -> dict:
    """Recognition and generation on walks with one take per (content, emotion), e.g. Bandai.

    Recognition ("unseen takes" are the walks of a held-out content):
    leave-one-content-out, i.e. train on the other contents' walks of every
    emotion and recognise the held-out content's walk of each emotion.

    Generation (Case 1 on these data): a network trained on the
    `generation_content` walks only, one clip per emotion as in Case 1; a
    10 s closed-loop walk per trained PB against its training clip, and the
    ten midpoints. (A network trained on all contents shares one PB per
    emotion across walking forwards, sideways and back, so its closed-loop
    walks mix the directions: on Bandai their speeds were off by up to
    2.7x, e.g. sadness 1.65 m/s generated vs 0.60 m/s trained.)

    Args:
        clips: {(content, emotion): Clip}.
        out_dir: where the generation checkpoint and the JSON report go.
        preset: default the `fast` preset.
        generation_content: the content whose walks train the generation net.
    """
    preset = preset or get_preset("fast")
    contents = list(dict.fromkeys(k for k, _ in clips))
    folds = []
    for held in contents:
        tr = [c for (k, _), c in clips.items() if k != held]
        te = [c for (k, _), c in clips.items() if k == held]
        if not te or not tr:
            continue
        res = train(tr, preset, progress=progress)
        rec = recognize(res.model, te)
        truth = [c.emotion for c in te]
        folds.append({"held_out": held, "accuracy": rec.accuracy(truth), "labels": rec.labels, "truth": truth,
                      "iterations_mean": float(rec.iterations.mean()), "train_seconds": res.seconds,
                      "min_centroid_distance": res.model.min_centroid_distance()})
    n_correct = sum(sum(a == b for a, b in zip(f["labels"], f["truth"])) for f in folds)
    n_total = sum(len(f["truth"]) for f in folds)
    report = {"preset": preset.name, "contents": contents, "folds": folds,
              "accuracy": n_correct / max(n_total, 1), "n_recognised": n_total}
    gen_clips = [c for (k, _), c in clips.items() if k == generation_content]
    if len(gen_clips) >= 2:
        res = train(gen_clips, preset, progress=progress)
        save_checkpoint(Path(out_dir) / checkpoint_name, res.model, res.state)
        mids = midpoint_report(res.model, midpoint_seconds)
        report["generation"] = {"content": generation_content, **_summary(res.model, res),
                                "closed_loop_10s": closed_loop_report(res.model, gen_clips, seconds=10.0),
                                "midpoints": mids,
                                "midpoints_between_ge2": int(sum(m["n_between"] >= 2 for m in mids.values())),
                                "round_trip": round_trip_report(res.model, seconds=midpoint_seconds)}
    atomic_write_json(Path(out_dir) / report_name, report)
    return report
