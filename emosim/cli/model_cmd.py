"""`emosim train | recognize | generate`: the RNNPB's three modes from the command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["register"]


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers, e.g. 0,1") from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the train, recognize and generate commands."""
    p = sub.add_parser("train", help="learning mode: train one RNNPB on the clips of one behaviour")
    p.add_argument("--data", required=True, help="'synth' or a folder of clips (.npz, .bvh, .mvnx, .csv)")
    p.add_argument("--behaviour", required=True, choices=("stand", "walk"))
    p.add_argument("--view", default="full", choices=("full", "upper"),
                   help="full: 26 joints; upper: the 9-joint Kinect view (synth: the noisy 30 Hz Kinect clips)")
    p.add_argument("--preset", default="fast", choices=("fast", "paper"),
                   help="fast: documented deviations, seconds; paper: Table 1 verbatim (slow)")
    p.add_argument("--out", required=True, type=Path, help="checkpoint to write (.pt)")
    p.add_argument("--seed", type=int, default=None, help="weight-init seed (default: the preset's)")
    p.add_argument("--epochs", type=int, default=None, help="epochs (default: the preset's)")
    p.add_argument("--pb-init", default=None, choices=("circle", "features"),
                   help="initial PB layout: evenly on a circle, or from the data's principal components "
                        "(default: the preset's; see emosim.model.config)")
    p.add_argument("--interval-prior", type=float, default=None, metavar="W",
                   help="weight of the interval prior (default: the preset's; fast 100, paper 0 = off; "
                        "see emosim.model.config)")
    p.add_argument("--subject", default=None, help="only this subject's clips (synth default: s2)")
    p.add_argument("--takes", type=_ints, default=(0, 1), help="synth takes to train on (default 0,1)")
    p.add_argument("--resume", action="store_true", help="continue training the checkpoint at --out")
    p.set_defaults(func=_train)

    p = sub.add_parser("recognize", help="recognition mode: fit PBs of new clips, report emotions")
    p.add_argument("--model", required=True, type=Path)
    p.add_argument("--data", required=True, help="'synth' or a folder of clips")
    p.add_argument("--takes", type=_ints, default=(2, 3), help="synth takes to recognise (default 2,3)")
    p.add_argument("--stream", action="store_true", help="also run frame-by-frame streaming recognition")
    p.add_argument("--json", action="store_true", help="print JSON (default: a short table)")
    p.set_defaults(func=_recognize)

    p = sub.add_parser("generate", help="generation mode: closed-loop clips from trained, midpoint or given PBs")
    p.add_argument("--model", required=True, type=Path)
    p.add_argument("--pb", default="trained", help="'trained', 'midpoints' or a point 'X,Y' in (0, 1)^2")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--fps", type=float, default=None, help="output rate (default 120 Hz for full view, else the model's)")
    p.add_argument("--out", required=True, type=Path, help="folder for the .npz clips")
    p.set_defaults(func=_generate)


def _load_clips(data: str, behaviour: str | None, view: str, subject: str | None, takes: tuple[int, ...]):
    from emosim.constants import EMOTIONS
    from emosim.errors import DataError

    if data == "synth":
        from emosim.data.synth import synth_clip, synth_kinect_clip

        subj = subject or "s2"
        make = synth_kinect_clip if view == "upper" else synth_clip
        return [make(e, behaviour, subject=subj, take=k) for e in EMOTIONS for k in takes]
    folder = Path(data)
    if not folder.is_dir():
        raise DataError(f"--data {data!r}: expected 'synth' or a folder of clips")
    from emosim.data.dataset import Dataset

    clips = list(Dataset.from_dir(folder))
    keep = [c for c in clips if c.emotion in EMOTIONS and (behaviour is None or c.behaviour == behaviour)
            and (subject is None or c.subject == subject)]
    if not keep:
        raise DataError(f"{folder}: no clips with behaviour {behaviour!r}, subject {subject!r} and one of the emotions "
                        f"{', '.join(EMOTIONS)} (found {len(clips)} clips)")
    return [c.upper() if view == "upper" else c for c in keep]


def _train(args: argparse.Namespace) -> int:
    from emosim.model.checkpoint import load_checkpoint, save_checkpoint
    from emosim.model.config import get_preset
    from emosim.model.train import train

    preset = get_preset(args.preset)
    if args.seed is not None:
        preset = preset.with_(seed=args.seed)
    if args.pb_init is not None:
        preset = preset.with_(pb_init=args.pb_init)
    if args.interval_prior is not None:
        preset = preset.with_(interval_prior=args.interval_prior)
    clips = _load_clips(args.data, args.behaviour, args.view, args.subject, args.takes)
    resume = None
    if args.resume:
        model, state = load_checkpoint(args.out)
        resume = (model, state)
        preset = model.preset
    res = train(clips, preset, view=args.view, epochs=args.epochs, resume=resume, progress=True)
    save_checkpoint(args.out, res.model, res.state)
    m = res.model
    print(json.dumps({"model": str(args.out), "clips": len(clips), "epochs": res.state.epoch,
                      "train_seconds": round(res.seconds, 3), "final_loss": res.final_loss,
                      "min_pb_distance": m.min_pb_distance(), "min_centroid_distance": m.min_centroid_distance(),
                      "trained_pb": {n: c.tolist() for n, c in zip(*m.centroids())}}, indent=2))
    return 0


def _recognize(args: argparse.Namespace) -> int:
    import numpy as np

    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.recognize import StreamingRecognizer, distance_table, recognize

    model, _ = load_checkpoint(args.model)
    view = model.encoder.view
    subject = model.subjects[0] if args.data == "synth" else None
    clips = _load_clips(args.data, model.behaviour, view, subject, args.takes)
    rec = recognize(model, clips, progress=True)
    truth = [c.emotion for c in clips]
    names, table = distance_table(model, rec, truth)
    out = {"model": str(args.model), "clips": len(clips), "accuracy": rec.accuracy(truth),
           "emotions": names,
           "distance_table": {"rows_train": names, "cols_recognised": names,
                              "values": [[None if np.isnan(v) else float(v) for v in row] for row in table]},
           "iterations": rec.iterations.tolist(), "iterations_mean": float(rec.iterations.mean()),
           "converged": rec.converged.tolist(),
           "results": [{"clip": c.name, "truth": c.emotion, "recognised": l, "confidence": float(k),
                        "pb": p.tolist()} for c, l, k, p in zip(clips, rec.labels, rec.confidence, rec.pb)]}
    if args.stream:
        stream = []
        for c in clips:
            steps = StreamingRecognizer(model).run(c)
            stream.append({"clip": c.name, "truth": c.emotion, "final": steps[-1].emotion,
                           "final_confidence": steps[-1].confidence,
                           "pb_trajectory": [s.pb.round(5).tolist() for s in steps]})
        out["stream"] = stream
        out["stream_accuracy"] = float(np.mean([s["final"] == s["truth"] for s in stream]))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"accuracy {out['accuracy']:.3f} over {len(clips)} clips, mean iterations {out['iterations_mean']:.0f}")
        print("train\\rec " + " ".join(f"{n:>8}" for n in names))
        for n, row in zip(names, table):
            print(f"{n:>9} " + " ".join(f"{v:8.4f}" for v in row))
    return 0


def _generate(args: argparse.Namespace) -> int:
    from emosim.errors import ConfigError
    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.generate import generate, pb_targets

    if not args.seconds > 0:
        raise ConfigError(f"--seconds {args.seconds}: expected a positive length")
    model, _ = load_checkpoint(args.model)
    fps = args.fps or (120.0 if model.encoder.view == "full" else model.encoder.fps)
    written = []
    for name, pb in pb_targets(model, args.pb):
        clip = generate(model, pb, args.seconds, out_fps=fps)
        written.append(str(clip.save(args.out / f"{model.behaviour or 'any'}_{name}.npz")))
    print(json.dumps({"written": written}, indent=2), file=sys.stdout)
    return 0
