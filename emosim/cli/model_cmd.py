"""`emosim train | calibrate | recognize | generate`: the RNNPB's three modes and its posterior (Eq. 1, 2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from emosim.cli.argtypes import float_in, fps_arg, int_in, limited_float, seed
from emosim.jsonout import to_json

__all__ = ["register"]


def _ints(text: str) -> tuple[int, ...]:
    """Comma-separated take numbers, each in [0, 1000]."""
    take = int_in(0, 1000)
    try:
        values = tuple(take(v) for v in text.split(",") if v.strip()) if len(text) < 200 else ()
    except argparse.ArgumentTypeError:
        values = ()
    if not values:
        raise argparse.ArgumentTypeError(f"{text[:40]!r}: expected comma-separated integers in [0, 1000], e.g. 0,1")
    return values


def register(sub: argparse._SubParsersAction) -> None:
    """Add the train, calibrate, recognize and generate commands."""
    p = sub.add_parser("train", help="learning mode: train one RNNPB on the clips of one behaviour")
    p.add_argument("--data", required=True, help="'synth' or a folder of clips (.npz, .bvh, .mvnx, .csv)")
    p.add_argument("--behaviour", required=True, choices=("stand", "walk"))
    p.add_argument("--view", default="full", choices=("full", "upper"),
                   help="full: 26 joints; upper: the 9-joint Kinect view (synth: the noisy 30 Hz Kinect clips)")
    p.add_argument("--preset", default="fast", choices=("fast", "paper"),
                   help="fast: documented deviations, seconds; paper: Table 1 verbatim (slow)")
    p.add_argument("--out", required=True, type=Path, help="checkpoint to write (.pt)")
    p.add_argument("--seed", type=seed, default=None, help="weight-init seed (default: the preset's)")
    p.add_argument("--epochs", type=int_in(0, 10_000_000), default=None,
                   help="epochs (default: the preset's); 0 initialises and saves without training (final_loss null)")
    p.add_argument("--pb-init", default=None, choices=("circle", "features"),
                   help="initial PB layout: evenly on a circle, or from the data's principal components "
                        "(default: the preset's; see emosim.model.config)")
    p.add_argument("--interval-prior", type=float_in(0.0, 1e12, lo_open=False), default=None, metavar="W",
                   help="weight of the interval prior (default: the preset's; fast 100, paper 0 = off; "
                        "see emosim.model.config)")
    p.add_argument("--interval-stand-hand-weight", type=float_in(0.0, 1e12), default=None, metavar="W",
                   help="a standing network's prior: its std term on the forearms and hands counts W times "
                        "(default: the preset's; fast 20, paper 1)")
    p.add_argument("--subject", default=None, help="only this subject's clips (synth default: s2)")
    p.add_argument("--takes", type=_ints, default=(0, 1), help="synth takes to train on (default 0,1)")
    p.add_argument("--resume", action="store_true",
                   help="continue training the checkpoint at --out (a killed or stopped run: to its --epochs; "
                        "with --epochs N: N more)")
    p.add_argument("--checkpoint-every", type=int, default=0, metavar="EPOCHS",
                   help="also write --out every EPOCHS epochs while training (default 0: by time only)")
    p.add_argument("--checkpoint-seconds", type=float, default=60.0, metavar="S",
                   help="write --out after every S seconds of training (default 60; 0: never). Ctrl-C or "
                        "SIGTERM writes it too, then stops")
    p.add_argument("--mirror", action="store_true",
                   help="also learn each clip's left-right mirror image (same emotion): twice the takes; "
                        "pass it again with --resume")
    p.add_argument("--validation", default=None, metavar="DATA",
                   help="'synth' or a folder of labelled clips to fit the posterior's temperatures on "
                        "(never the clips you test on); default: temperature 1, not calibrated")
    p.add_argument("--validation-takes", type=_ints, default=(4, 5),
                   help="synth takes of --validation synth (default 4,5; recognize tests 2,3 by default)")
    p.set_defaults(func=_train)

    p = sub.add_parser("calibrate", help="fit the emotion posterior's temperature of a checkpoint on validation clips")
    p.add_argument("--model", required=True, type=Path, help="checkpoint, rewritten in place")
    p.add_argument("--data", required=True, help="'synth' or a folder of labelled validation clips")
    p.add_argument("--takes", type=_ints, default=(4, 5), help="synth takes (default 4,5)")
    p.add_argument("--pb-mode", default=None, choices=("centroid", "region"),
                   help="where each emotion's likelihood is taken in PB space (default: the checkpoint's)")
    p.set_defaults(func=_calibrate)

    p = sub.add_parser("ensemble", help="read several checkpoints together (Eq. 1 over an ensemble): fit its own "
                                        "temperatures on validation clips and write the ensemble file")
    p.add_argument("--models", required=True, type=Path, nargs="+", metavar="CKPT",
                   help="calibrated checkpoints trained on the same emotions (e.g. other --seed)")
    p.add_argument("--data", required=True, help="'synth' or a folder of labelled validation clips (never test clips)")
    p.add_argument("--takes", type=_ints, default=(4, 5), help="synth takes (default 4,5)")
    p.add_argument("--no-streams", action="store_true", help="fit the batch temperature only")
    p.add_argument("--out", required=True, type=Path, help="ensemble file to write (.json; names the checkpoints)")
    p.set_defaults(func=_ensemble)

    p = sub.add_parser("recognize", help="recognition mode: fit PBs of new clips, report emotions")
    p.add_argument("--model", type=Path, default=None, help="checkpoint (or give --ensemble)")
    p.add_argument("--data", required=True, help="'synth' or a folder of clips")
    p.add_argument("--takes", type=_ints, default=(2, 3), help="synth takes to recognise (default 2,3)")
    p.add_argument("--stream", action="store_true",
                   help="also run frame-by-frame streaming recognition (PB lag and the Bayes filter)")
    p.add_argument("--switch-rate", type=float_in(0.0, 1000.0), default=0.5, metavar="HZ",
                   help="the Bayes filter's expected emotion switches per second (default 0.5)")
    _add_prior_arguments(p, "prior P(S) of the posterior")
    p.add_argument("--pb-mode", default=None, choices=("centroid", "region"),
                   help="where each emotion's likelihood is taken in PB space (default: the checkpoint's)")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR",
                   help="write reliability.png and pb_posterior.png there")
    p.add_argument("--ensemble", type=Path, default=None, metavar="JSON",
                   help="an ensemble file (emosim ensemble): the posterior and the stream filter are the ensemble's "
                        "(emosim.model.ensemble); the PB reading is its first member's (instead of --model)")
    p.add_argument("--json", action="store_true", help="print JSON (default: a short table)")
    p.set_defaults(func=_recognize)

    p = sub.add_parser("generate", help="generation mode: closed-loop clips from trained, midpoint or given PBs")
    p.add_argument("--model", required=True, type=Path)
    p.add_argument("--pb", default="trained", help="'trained', 'midpoints' or a point 'X,Y' in (0, 1)^2")
    p.add_argument("--emotion", default=None, metavar="MIX",
                   help="generate from a distribution over emotions instead, e.g. joy:0.7,sadness:0.3: "
                        "the PB is the weighted mean of the emotions' trained PBs (unlisted emotions share "
                        "the rest of 1)")
    _add_prior_arguments(p, "the state S from a context (Eq. 2's P(S|E)) instead of --pb", prior=False)
    p.add_argument("--seconds", type=limited_float("max_seconds"), default=5.0, help="clip length (default 5)")
    p.add_argument("--fps", type=fps_arg, default=None,
                   help="output rate (default 120 Hz for full view, else the model's)")
    p.add_argument("--out", required=True, type=Path, help="folder for the .npz clips")
    p.set_defaults(func=_generate)


def _add_prior_arguments(p: argparse.ArgumentParser, what: str, prior: bool = True) -> None:
    """--prior (optionally), --context and --context-table."""
    if prior:
        p.add_argument("--prior", default=None, metavar="DIST",
                       help=f"{what}: e.g. joy:0.4,sadness:0.1 (unlisted emotions share the rest; default uniform)")
    p.add_argument("--context", default=None, metavar="LABEL",
                   help=f"{what} from a context label of --context-table (e.g. praised, threatened)")
    p.add_argument("--context-table", type=Path, default=None, metavar="JSON",
                   help="context table file (default: the shipped emosim/model/contexts/default.json)")


def _distribution(args: argparse.Namespace, emotions: list[str], text: str | None):
    """(E,) distribution from a DIST string or --context (None if neither); both given is an error."""
    from emosim.errors import ConfigError
    from emosim.model.context import (as_distribution, context_distribution, default_context_table,
                                      load_context_table)

    if text is not None and args.context is not None:
        raise ConfigError("give either a distribution or --context, not both")
    if args.context is not None:
        table = load_context_table(args.context_table) if args.context_table else default_context_table()
        return context_distribution(args.context, table, emotions)
    if args.context_table is not None:
        raise ConfigError("--context-table needs --context LABEL")
    return None if text is None else as_distribution(text, emotions)


def _load_clips(data: str, behaviour: str | None, view: str, subject: str | None, takes: tuple[int, ...]):
    """The labelled clips of a data source: 'synth' (those takes) or a folder."""
    return [c for _, c in _load_files(data, behaviour, view, subject, takes)]


def _load_files(data: str, behaviour: str | None, view: str, subject: str | None, takes: tuple[int, ...]):
    """[(file, clip)]: the file each clip came from ('synth/NAME' for synthetic clips)."""
    from emosim.constants import EMOTIONS
    from emosim.errors import DataError

    if data == "synth":
        from emosim.data.synth import synth_clip, synth_kinect_clip

        subj = subject or "s2"
        make = synth_kinect_clip if view == "upper" else synth_clip
        clips = [make(e, behaviour, subject=subj, take=k) for e in EMOTIONS for k in takes]
        return [(f"synth/{c.name}", c) for c in clips]
    folder = Path(data)
    if not folder.is_dir():
        raise DataError(f"--data {data!r}: expected 'synth' or a folder of clips")
    from emosim.data.dataset import SUPPORTED_SUFFIXES, Dataset

    clips = list(Dataset.from_dir(folder))
    files = sorted(p for p in folder.glob("*") if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES)
    if len(files) != len(clips):  # from_dir reads these files in this order
        files = [Path(c.source or c.name) for c in clips]
    keep = [(str(f), c) for f, c in zip(files, clips) if c.emotion in EMOTIONS
            and (behaviour is None or c.behaviour == behaviour) and (subject is None or c.subject == subject)]
    if not keep:
        raise DataError(f"{folder}: no clips with behaviour {behaviour!r}, subject {subject!r} and one of the emotions "
                        f"{', '.join(EMOTIONS)} (found {len(clips)} clips)")
    return [(f, c.upper() if view == "upper" else c) for f, c in keep]


def _train(args: argparse.Namespace) -> int:
    import signal

    from emosim.errors import ConfigError
    from emosim.io import check_writable

    if args.checkpoint_every < 0 or not args.checkpoint_seconds >= 0:
        raise ConfigError(f"--checkpoint-every {args.checkpoint_every}, --checkpoint-seconds "
                          f"{args.checkpoint_seconds}: expected numbers >= 0 (0: off)")
    check_writable(args.out, "--out")  # before torch loads and the training runs, not after them

    from emosim.model.checkpoint import load_checkpoint, save_checkpoint
    from emosim.model.bayes_filter import calibrate_stream
    from emosim.cli.argtypes import preset_from_args
    from emosim.model.posterior import calibrate
    from emosim.model.train import StopOnSignals, train
    preset = preset_from_args(args.preset, seed=args.seed, pb_init=args.pb_init, interval_prior=args.interval_prior,
                              interval_stand_hand_weight=args.interval_stand_hand_weight)
    clips = _load_clips(args.data, args.behaviour, args.view, args.subject, args.takes)
    if args.mirror:  # a sad walk mirrored is a sad walk (Clip.mirrored); the Bandai study's --mirror
        clips = clips + [c.mirrored() for c in clips]
    validation = (_load_clips(args.validation, args.behaviour, args.view, args.subject, args.validation_takes)
                  if args.validation is not None else None)
    resume = None
    if args.epochs is not None and not args.resume:
        preset = preset.with_(epochs=args.epochs)  # the checkpoint records the run's target, for --resume
    if args.resume:
        model, state = load_checkpoint(args.out)
        if args.epochs is not None and state is not None:
            model.preset = model.preset.with_(epochs=state.epoch + args.epochs)
        resume = (model, state)
        preset = model.preset
    with StopOnSignals() as stop:
        res = train(clips, preset, view=args.view, resume=resume, progress=True, stop=stop,
                    checkpoint=lambda model, state: save_checkpoint(args.out, model, state),
                    checkpoint_every=args.checkpoint_every, checkpoint_seconds=args.checkpoint_seconds)
    if res.stopped:
        save_checkpoint(args.out, res.model, res.state)
        print(f"emosim train: stopped by {signal.Signals(stop.signum).name} after epoch {res.state.epoch} of "
              f"{preset.train.epochs}; checkpoint written to {args.out} (continue with --resume)", file=sys.stderr)
        return 128 + stop.signum
    m = calibrate_stream(calibrate(res.model, validation), validation) if validation else res.model
    save_checkpoint(args.out, m, res.state)
    print(to_json({"model": str(args.out), "clips": len(clips), "mirror": args.mirror, "epochs": res.state.epoch,
                      "train_seconds": round(res.seconds, 3), "final_loss": res.final_loss,
                      "min_pb_distance": m.min_pb_distance(), "min_centroid_distance": m.min_centroid_distance(),
                      "trained_pb": {n: c.tolist() for n, c in zip(*m.centroids())},
                      **_likelihood_summary(m)}))
    return 0


def _likelihood_summary(model) -> dict:
    """The posterior's settings for JSON output."""
    lik = model.likelihood
    return {"temperature": lik.temperature, "stream_temperature": lik.stream_temperature,
            "calibrated": lik.calibrated, "validation_clips": lik.n_validation,
            "pb_mode": lik.pb_mode} if lik is not None else {"temperature": None, "calibrated": False}


def _calibrate(args: argparse.Namespace) -> int:
    from emosim.model.bayes_filter import calibrate_stream
    from emosim.model.checkpoint import load_checkpoint, save_checkpoint
    from emosim.model.posterior import calibrate

    model, state = load_checkpoint(args.model)
    subject = model.subjects[0] if args.data == "synth" else None
    clips = _load_clips(args.data, model.behaviour, model.encoder.view, subject, args.takes)
    model = calibrate_stream(calibrate(model, clips, pb_mode=args.pb_mode), clips)
    save_checkpoint(args.model, model, state)
    print(to_json({"model": str(args.model), "clips": len(clips), **_likelihood_summary(model)}))
    return 0


def _ensemble(args: argparse.Namespace) -> int:
    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.ensemble import Ensemble, calibrate_ensemble

    members = [load_checkpoint(path)[0] for path in args.models]
    ens = Ensemble(members, [str(p) for p in args.models])
    first = members[0]
    subject = first.subjects[0] if args.data == "synth" else None
    clips = _load_clips(args.data, first.behaviour, first.encoder.view, subject, args.takes)
    ens = calibrate_ensemble(ens, clips, streams=not args.no_streams)
    ens.save(args.out)
    print(to_json({"ensemble": str(args.out), "members": ens.names, "emotions": list(ens.emotions),
                   "clips": len(clips), "temperature": ens.temperature, "stream_temperature": ens.stream_temperature,
                   "members_temperature": [m.likelihood.temperature for m in members],
                   "members_stream_temperature": [m.likelihood.stream_temperature for m in members]}))
    return 0


def _recognize(args: argparse.Namespace) -> int:
    import numpy as np

    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.posterior import likelihood_of
    from emosim.errors import ConfigError
    from emosim.model.recognize import distance_table, recognize

    if (args.model is None) == (args.ensemble is None):
        raise ConfigError("recognize: give --model CKPT or --ensemble JSON (one of them)")
    ensemble = None
    if args.ensemble is not None:
        from emosim.model.ensemble import Ensemble

        ensemble = Ensemble.load(args.ensemble)
        model = ensemble.members[0]
    else:
        model, _ = load_checkpoint(args.model)
    view = model.encoder.view
    subject = model.subjects[0] if args.data == "synth" else None
    files = _load_files(args.data, model.behaviour, view, subject, args.takes)
    clips = [c for _, c in files]
    prior = _distribution(args, model.emotion_names, args.prior)  # bad input fails before the long part
    posterior_asked = prior is not None or args.pb_mode is not None or args.plots is not None
    if posterior_asked:
        likelihood_of(model)  # says how to fix a checkpoint without one
    rec = recognize(model, clips, progress=True)
    truth = [c.emotion for c in clips]
    names, table = distance_table(model, rec, truth)
    out = {"model": str(args.model or ensemble.names[0]), "clips": len(clips), "accuracy": rec.accuracy(truth),
           "emotions": names,
           "distance_table": {"rows_train": names, "cols_recognised": names,
                              "values": [[None if np.isnan(v) else float(v) for v in row] for row in table]},
           "iterations": rec.iterations.tolist(), "iterations_mean": float(rec.iterations.mean()),
           "converged": rec.converged.tolist(),
           "results": [{"clip": c.name, "truth": c.emotion, "recognised": l, "confidence": float(k),
                        "pb": p.tolist()} for c, l, k, p in zip(clips, rec.labels, rec.confidence, rec.pb)]}
    if model.likelihood is None:  # a checkpoint from before Eq. 1: the PB reading only
        out.update({k: None for k in ("accuracy_map", "ece", "brier", "nll", "per_clip")},
                   posterior_note="this checkpoint has no likelihood model; retrain it for the posterior")
        post = cal = None
    else:
        post, cal, block = _posterior_report(model, files, prior, args.pb_mode, ensemble)
        out.update(block)
        if ensemble:
            out["ensemble"]["file"] = str(args.ensemble)
    if args.stream:
        out.update(_stream(model, clips, prior, args.switch_rate, ensemble))
    if args.plots is not None:
        from emosim.plots import plot_pb_posterior, plot_reliability

        plot_reliability(cal.bins, args.plots / "reliability.png", title=f"{args.model.name}: MAP confidence")
        plot_pb_posterior(model, args.plots / "pb_posterior.png", rec.pb, post.posterior, truth=truth)
        out["plots"] = [str(args.plots / "reliability.png"), str(args.plots / "pb_posterior.png")]
    if args.json:
        print(to_json(out))
        return 0
    line = f"accuracy {out['accuracy']:.3f} (PB nearest)"
    if cal is not None:
        how = f"ensemble of {len(ensemble.members)} networks" if ensemble else f"temperature {post.temperature:.4g}"
        line += (f", {cal.accuracy:.3f} (posterior MAP); ECE {cal.ece:.3f}, Brier {cal.brier:.3f}, NLL {cal.nll:.3f}, "
                 + how)
    print(f"{line}; {len(clips)} clips, mean iterations {out['iterations_mean']:.0f}")
    print("train\\rec " + " ".join(f"{n:>8}" for n in names))
    for n, row in zip(names, table):
        print(f"{n:>9} " + " ".join(f"{v:8.4f}" for v in row))
    return 0


def _posterior_report(model, files, prior, pb_mode, ensemble=None):
    """Eq. 1 for the clips: (EmotionPosterior, Calibration, the JSON fields); with `ensemble`, the ensemble's."""
    import numpy as np

    from emosim.model.calibration import calibration
    from emosim.model.ensemble import ensemble_posterior
    from emosim.model.posterior import emotion_posterior

    clips = [c for _, c in files]
    truth = [c.emotion for c in clips]
    post = (ensemble_posterior(ensemble, clips, prior, pb_mode=pb_mode) if ensemble
            else emotion_posterior(model, clips, prior, pb_mode=pb_mode))
    known = [t in post.emotions for t in truth]  # a clip of an emotion the model lacks cannot be scored
    y = post.truth_index([t for t, k in zip(truth, known) if k])
    cal = calibration(post.posterior[known], y)
    names = list(post.emotions)
    block = {"accuracy_map": cal.accuracy, "ece": cal.ece, "brier": cal.brier, "nll": cal.nll,
             "prior": {e: float(p) for e, p in zip(names, np.exp(post.log_prior[0]))},
             **_likelihood_summary(model), "pb_mode": post.pb_mode, "reliability": list(cal.bins),
             "per_clip": [{"file": f, "truth": c.emotion, **post.row(i)} for i, (f, c) in enumerate(files)]}
    if ensemble:
        block.update(temperature=ensemble.temperature, stream_temperature=ensemble.stream_temperature,
                     calibrated=ensemble.n_validation > 0, validation_clips=ensemble.n_validation)
        block["ensemble"] = {"file": None, "members": ensemble.names,
                             "members_accuracy_map": [float(np.mean(m.posterior[known].argmax(1) == y))
                                                      for m in post.members],
                             "members_temperature": [m.temperature for m in post.members]}
    return post, cal, block


def _stream(model, clips, prior, switch_rate: float, ensemble=None) -> dict:
    """Both streaming readings of every clip: the PB lag (paper) and the Bayes filter (with `ensemble`, its own)."""
    import numpy as np

    from emosim.model.bayes_filter import BayesFilter, FilterConfig
    from emosim.model.ensemble import EnsembleFilter
    from emosim.model.recognize import StreamingRecognizer

    stream = []
    for c in clips:
        steps = StreamingRecognizer(model).run(c)
        row = {"clip": c.name, "truth": c.emotion, "final": steps[-1].emotion, "final_confidence": steps[-1].confidence,
               "pb_trajectory": [s.pb.round(5).tolist() for s in steps]}
        if model.likelihood is not None:
            config = FilterConfig(switch_rate_hz=switch_rate)
            filt = (EnsembleFilter(ensemble, config, prior=prior) if ensemble
                    else BayesFilter(model, config, prior=prior)).run(c)
            row.update(final_map=filt[-1].emotion, map_trajectory=[s.emotion for s in filt],
                       final_posterior={e: float(p) for e, p in zip(model.emotion_names, filt[-1].posterior)})
        stream.append(row)
    out = {"stream": stream, "stream_accuracy": float(np.mean([s["final"] == s["truth"] for s in stream]))}
    if model.likelihood is not None:
        out["stream_accuracy_map"] = float(np.mean([s["final_map"] == s["truth"] for s in stream]))
    return out


def _generate(args: argparse.Namespace) -> int:
    from emosim.errors import ConfigError
    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.generate import generate, pb_targets
    from emosim.model.mixture import mixture_pb

    if not args.seconds > 0:
        raise ConfigError(f"--seconds {args.seconds}: expected a positive length")
    model, _ = load_checkpoint(args.model)
    names = model.emotion_names
    fps = args.fps or (120.0 if model.encoder.view == "full" else model.encoder.fps)
    state = _distribution(args, names, args.emotion)
    if state is not None:
        label = args.context or "_".join(f"{e}{w:.2f}" for e, w in zip(names, state) if w > 0)
        targets = [(f"mix_{label}", mixture_pb(model, state), names[int(state.argmax())])]
    else:
        targets = [(name, pb, None) for name, pb in pb_targets(model, args.pb)]
    written, pbs = [], {}
    for name, pb, emotion in targets:
        clip = generate(model, pb, args.seconds, out_fps=fps, emotion=emotion)
        written.append(str(clip.save(args.out / f"{model.behaviour or 'any'}_{name}.npz")))
        pbs[name] = pb.tolist()
    out = {"written": written, "pb": pbs}
    if state is not None:
        out["state"] = {e: float(w) for e, w in zip(names, state)}
    print(to_json(out), file=sys.stdout)
    return 0
