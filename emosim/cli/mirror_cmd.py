"""`emosim mirror`: perceive an emotion in a clip, answer it with the humanoid's own motion."""

from __future__ import annotations

import argparse
from pathlib import Path

from emosim.cli.argtypes import limited_float, seed
from emosim.jsonout import to_json

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the mirror command."""
    from emosim.mirror import DEFAULT_MODE, STATE_PBS

    p = sub.add_parser("mirror", help="the perception-action loop: recognise a clip's emotion posterior, "
                                      "answer with a regulated stand or walk in physics, render both")
    p.add_argument("clip", type=Path, help="observed motion: .npz, .bvh, .mvnx or .csv (26-joint)")
    p.add_argument("--out", required=True, type=Path, help="folder for mirror.mp4, mirror.json and the response")
    p.add_argument("--policy", default="mirror",
                   help="mirror, contrast (the emotion whose trained PB is farthest) or a context table .json "
                        "whose labels are perceived emotions (e.g. emosim/model/contexts/respond.json)")
    p.add_argument("--mode", default=DEFAULT_MODE,
                   help=f"physics mode of the response, one of emosim.sim.MODES (default {DEFAULT_MODE})")
    p.add_argument("--model", type=Path, default=None,
                   help="perceiving network checkpoint (default: the cached synthetic network of the clip's behaviour)")
    p.add_argument("--ensemble", type=Path, default=None, metavar="JSON",
                   help="perceive with an ensemble file (emosim ensemble) instead of --model; its first member "
                        "answers unless --response-model")
    p.add_argument("--response-model", type=Path, default=None, help="answering network (default: --model)")
    p.add_argument("--behaviour", default=None, choices=("stand", "walk"),
                   help="the observed behaviour (default: the clip's label, else from its speed)")
    p.add_argument("--respond-with", default=None, choices=("stand", "walk"),
                   help="the humanoid's behaviour (default: the observed one)")
    p.add_argument("--seconds", type=limited_float("max_seconds"), default=None, help="response length (default: the clip's, 2-10 s)")
    p.add_argument("--prior", default=None, metavar="DIST", help="prior of the observed emotion, e.g. joy:0.4")
    p.add_argument("--state-pb", default="mean", choices=STATE_PBS,
                   help="the answer's PB: mean (barycentre of the state, a blend), map (the most probable "
                        "emotion's PB) or sample (an emotion drawn from the state, --seed)")
    p.add_argument("--seed", type=seed, default=0, help="the draw of --state-pb sample")
    p.add_argument("--size", default="400x300", help="WIDTHxHEIGHT of each half of the video (default 400x300)")
    p.add_argument("--fast-retarget", action="store_true", help="few retargeting iterations (previews)")
    p.set_defaults(func=_mirror)


def _mirror(args: argparse.Namespace) -> int:
    from emosim.mirror import MirrorConfig, run_mirror
    from emosim.model.checkpoint import load_checkpoint
    from emosim.render import parse_size

    config = MirrorConfig(policy=args.policy, mode=args.mode, behaviour=args.behaviour,
                          response_behaviour=args.respond_with, seconds=args.seconds, prior=args.prior,
                          cell_size=parse_size(args.size), fast_retarget=args.fast_retarget, state_pb=args.state_pb,
                          seed=args.seed)
    if args.model and args.ensemble:
        from emosim.errors import ConfigError

        raise ConfigError("mirror: give --model or --ensemble, not both")
    if args.ensemble:
        from emosim.model.ensemble import Ensemble

        model = Ensemble.load(args.ensemble)
    else:
        model = load_checkpoint(args.model)[0] if args.model else None
    response = load_checkpoint(args.response_model)[0] if args.response_model else None
    summary = run_mirror(args.clip, args.out, config, model=model, response_model=response)
    print(to_json(summary))
    return 0
