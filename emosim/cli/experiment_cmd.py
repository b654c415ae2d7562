"""`emosim experiment case1 | case2 | bandai | interval-truth | posterior | contacts`: the paper's case studies
(emosim.model.case_studies), the Bayesian layer's figures (emosim.model.bayes_studies) and the plausibility of
generated walks with the contact path on and off (emosim.model.contact_study)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["register"]


def _takes(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated take numbers, e.g. 2,3,4") from None


def _threads(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text}: expected a positive count")
    return n


def register(sub: argparse._SubParsersAction) -> None:
    """Add `experiment`: the four case studies, the posterior's studies and the contact study."""
    from emosim.cli.argtypes import float_in

    p = sub.add_parser("experiment", help="the paper's case studies on synthetic or Bandai data (JSON, tables, figures)")
    cases = p.add_subparsers(dest="case", metavar="CASE", required=True)
    helps = {"case1": "generation: one net per behaviour, closed loop, PB midpoints, round trip, unseen takes",
             "case2": "personalised recognition on Kinect-like upper bodies: Table 2, accuracy, streaming",
             "bandai": "recognition (leave one content out) and generation on the real Bandai walks",
             "interval-truth": "the midpoint check on the synthetic data's own interval emotions (no training)"}
    for case, text in helps.items():
        c = cases.add_parser(case, help=text, description=text)
        c.add_argument("--out", required=True, type=Path, help="output folder (JSON report, checkpoints, figures)")
        if case == "interval-truth":
            c.set_defaults(func=_run)
            continue
        c.add_argument("--preset", default="fast", choices=("fast", "paper"))
        c.add_argument("--pb-init", default=None, choices=("circle", "features"),
                       help="initial PB layout (default: the preset's)")
        c.add_argument("--seed", type=int, default=None, help="training seed (default: the preset's, 0)")
        c.add_argument("--interval-prior", type=float_in(0.0, 1e12, lo_open=False), default=None, metavar="W",
                       help="weight of the interval prior (default: the preset's; fast 100, paper 0 = off)")
        c.add_argument("--interval-stand-hand-weight", type=float_in(0.0, 1e12), default=None, metavar="W",
                       help="a standing network's prior: its std term on the forearms and hands counts W times "
                            "(default: the preset's; fast 20, paper 1; 1 gives the fast preset before it)")
        c.add_argument("--threads", type=_threads, default=None,
                       help="torch threads; results depend on it a little (BLAS sums in another order)")
        c.add_argument("--contacts", default=None, choices=("on", "off", "auto"),
                       help="foot contact channels of the encoding (default: the preset's, auto); off is the path without them")
        if case == "bandai":
            c.add_argument("--data", required=True, type=Path, help="the folder of Bandai dataset-1_*.bvh files")
        else:
            c.add_argument("--test-takes", type=_takes, default=(2, 3),
                           help="comma-separated unseen takes to recognise (default 2,3)")
        c.set_defaults(func=_run)
    _register_posterior(cases)
    _register_contacts(cases)


def _register_posterior(cases) -> None:
    from emosim.cli.argtypes import int_in

    text = "the Bayesian layer's figures: synthetic unseen takes and stitched streams, Bandai leave one content or take out"
    c = cases.add_parser("posterior", help=text, description=text)
    c.add_argument("study", choices=("synthetic", "bandai"))
    c.add_argument("--out", required=True, type=Path, help="output folder (JSON reports, figures)")
    c.add_argument("--cases", default="walk,stand,upper", help="synthetic: walk, stand (Case 1), upper (Case 2)")
    c.add_argument("--seeds", default="0", type=_seeds, help="comma-separated training seeds (default 0)")
    c.add_argument("--data", type=Path, default=None, help="bandai: the folder of dataset-1_*.bvh files")
    c.add_argument("--models", type=Path, default=None,
                   help="synthetic: folder caching the trained networks (read if there, else written)")
    c.add_argument("--threads", type=_threads, default=1, help="torch threads (default 1)")
    c.add_argument("--mirror", action="store_true", help="bandai: also train on each walk's left-right mirror image")
    c.add_argument("--no-nested", action="store_true",
                   help="bandai: skip the inner folds (4 networks a seed instead of 16); cross-fitted figures only")
    c.add_argument("--holdout", choices=("content", "take"), default="content",
                   help="bandai: leave one content (walking direction) out, or one take (20 folds; no inner folds)")
    c.add_argument("--max-new-folds", type=int_in(1), default=None,
                   help="bandai: train at most this many folds in this call; folds are kept in --out and reused")
    c.add_argument("--ensemble", action="store_true",
                   help="also read the seeds' networks together as one ensemble (emosim.model.ensemble; "
                        "needs two or more --seeds)")
    c.set_defaults(func=lambda args: _study("emosim.model.bayes_studies", args))


def _register_contacts(cases) -> None:
    from emosim.cli.argtypes import positive_float

    text = "plausibility of generated walks after retargeting (skate, floating, root residual), contact path on and off"
    c = cases.add_parser("contacts", help=text, description=text)
    c.add_argument("--model", required=True, type=Path, help="a checkpoint (e.g. case1's walk.pt)")
    c.add_argument("--out", required=True, type=Path, help="JSON report (rewritten after every clip)")
    c.add_argument("--points", default="trained,midpoints", help="trained, midpoints or both (comma-separated)")
    c.add_argument("--foot-lock", default="on,off", help="on, off or both (comma-separated)")
    c.add_argument("--seconds", type=positive_float, default=4.0)
    c.add_argument("--fps", type=positive_float, default=60.0, help="rate of retargeting (the demo's 60 Hz)")
    c.add_argument("--sources", action="store_true", help="also score the synthetic source clips (walk, stand)")
    c.add_argument("--threads", type=_threads, default=None, help="torch threads")
    c.set_defaults(func=lambda args: _study("emosim.model.contact_study", args))


def _seeds(text: str) -> str:
    try:
        seeds = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated seeds >= 0, e.g. 0,1,2")
    return text


def _study(module: str, args) -> int:
    import importlib

    importlib.import_module(module).run_cli(args)
    return 0


def _preset(args):
    from emosim.cli.argtypes import preset_from_args

    return preset_from_args(args.preset, contacts=args.contacts, pb_init=args.pb_init, seed=args.seed,
                            interval_prior=args.interval_prior, interval_stand_hand_weight=args.interval_stand_hand_weight)


def _round_trip_summary(r: dict) -> dict:
    return {"round_trip_trained_correct": r["trained_correct_frac"],
            "round_trip_trained_pb_distance": round(r["trained_pb_distance_mean"], 4),
            "round_trip_midpoints_nearer": f"{r['midpoints_nearer']}/{r['midpoints_total']}"}


def _run(args) -> int:
    from emosim.model import case_studies as cs

    if args.case == "interval-truth":
        from emosim.io import atomic_write_json

        rep = {b: cs.interval_truth_report(b) for b in ("stand", "walk")}
        atomic_write_json(args.out / "interval_truth.json", rep)
        print(json.dumps({b: {k: r[k] for k in ("takes_between_ge2", "takes_total", "expected_ge2")}
                          for b, r in rep.items()}, indent=2))
        return 0
    preset = _preset(args)
    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    if args.case == "case1":
        rep = cs.case1_generation(args.out, preset, test_takes=args.test_takes, progress=True)
        summary = {b: {**{k: e[k] for k in ("train_seconds", "final_loss", "min_pb_distance", "midpoints_between_ge2",
                                            "midpoints_failing", "data_interval_failing", "data_interval_failing_takes",
                                            "midpoints_failing_where_data_passes", "still_by_end_of_long")},
                       **_round_trip_summary(e["round_trip"]),
                       "unseen_takes_accuracy": e.get("unseen_takes", {}).get("accuracy")}
                   for b, e in rep["behaviours"].items()}
    elif args.case == "case2":
        rep = cs.case2_recognition(args.out, preset, test_takes=args.test_takes, progress=True)
        summary = {k: rep[k] for k in ("accuracy", "iterations_mean", "diagonal_dominant", "min_centroid_distance")}
        print((args.out / "table2.md").read_text())
    else:
        rep = cs.bandai_walk_study(args.data, args.out, preset, progress=True)
        summary = {"accuracy": rep["accuracy"], "folds": [(f["held_out"], f["accuracy"]) for f in rep["folds"]]}
        if "generation" in rep:
            g = rep["generation"]
            summary["generation"] = {"midpoints_between_ge2": g["midpoints_between_ge2"], **_round_trip_summary(g["round_trip"]),
                                     "speed_generated_vs_trained_mps": {
                                         k: [round(v["generated"]["speed_mps"], 3), round(v["training"]["speed_mps"], 3)]
                                         for k, v in g["closed_loop_10s"].items()}}
    print(json.dumps(summary, indent=2))
    return 0
