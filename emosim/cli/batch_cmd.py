"""`emosim batch`, `emosim sweep`: many motions or case-study runs on a process pool or a Ray cluster, resumable."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["register"]


def _add_backend_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="the batch folder (a rerun into it skips finished items)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: Ray tasks (pip install 'emosim[ray]')")
    p.add_argument("--address", default=None,
                   help="Ray cluster to join, e.g. auto or HOST:6379 (default: start a local one); --backend ray")
    p.add_argument("--workers", type=int, default=None,
                   help="processes (local) or concurrent tasks (ray); default: the CPU count / the whole cluster")
    p.add_argument("--max-retries", type=int, default=2,
                   help="tries again for an item whose worker process died (default 2)")
    p.add_argument("--retry-failed", action="store_true", help="compute again the items recorded as failed")
    p.add_argument("--json", action="store_true", help="print the counts as JSON")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the batch and sweep commands."""
    from emosim.batch.pipeline import RETARGET_CHOICES
    from emosim.batch.sweep import CASES
    from emosim.cli.physics_cmd import balance_arg

    p = sub.add_parser("batch", help="retarget, track and report every clip of a folder or generation spec")
    p.add_argument("spec", type=Path,
                   help="a folder of motion files (.npz clips or references, .bvh, .mvnx, .csv), or a generation "
                        "spec (.json / .toml: models = [checkpoints], pb = [trained|midpoints|X,Y], seconds = [...], "
                        "fps)")
    p.add_argument("--modes", default="balance,pd,assist",
                   help="physics modes of each report (default balance,pd,assist, as emosim evaluate)")
    p.add_argument("--no-feasibility", action="store_true", help="skip the per-frame contact QP (required residual)")
    p.add_argument("--no-self-collision", action="store_true", help="skip the self-collision probe")
    p.add_argument("--retarget", choices=RETARGET_CHOICES, default="default",
                   help="retargeting settings: default (as emosim evaluate) or fast (preview quality)")
    p.add_argument("--search", action="store_true",
                   help="balance with the correction search (rewind at each failure, try corrections of the "
                        "controller's targets; slower where a motion fails)")
    balance_arg(p)
    _add_backend_arguments(p)
    p.set_defaults(func=_batch)

    p = sub.add_parser("sweep", help="a case study over seeds and settings, aggregated (mean, spread, per seed)")
    p.add_argument("case", choices=CASES)
    p.add_argument("--seeds", default="0-4", help="seeds: 0-19, 3 or 0,2,5-7 (default 0-4)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a preset field for every run, e.g. --set epochs=400; KEY=V1,V2 sweeps the values too "
                        "(repeatable)")
    p.add_argument("--preset", default="fast", choices=("fast", "paper"))
    p.add_argument("--data", type=Path, default=None, help="the Bandai folder of dataset-1_*.bvh files (case bandai)")
    _add_backend_arguments(p)
    p.set_defaults(func=_sweep)


def _backend_kwargs(args: argparse.Namespace) -> dict:
    from emosim.errors import ConfigError

    if args.workers is not None and not 1 <= args.workers <= 4096:
        raise ConfigError(f"--workers {args.workers}: expected a count from 1 to 4096")
    if not 0 <= args.max_retries <= 100:
        raise ConfigError(f"--max-retries {args.max_retries}: expected a count from 0 to 100")
    if args.backend == "ray":
        from emosim.batch.backends import import_ray

        import_ray()  # say how to install it before any work starts
    return {"backend": args.backend, "workers": args.workers, "address": args.address,
            "max_retries": args.max_retries, "retry_failed": args.retry_failed}


def _report(result, args: argparse.Namespace, extra: dict | None = None) -> int:
    from emosim.batch.table import has_pyarrow

    summary = {**result.summary(), **(extra or {})}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        table = "results.parquet" if has_pyarrow() else "results.csv"
        print(f"{summary['items']} items: {summary['computed']} computed, {summary['skipped']} already done, "
              f"{summary['failed']} failed, {summary['retried']} retried -> {result.out_dir / table}")
    return 0


def _warn_without_pyarrow() -> None:
    from emosim.batch.table import has_pyarrow

    if not has_pyarrow():
        print("emosim: pyarrow is not installed: writing results.csv and results.md, no results.parquet "
              "(pip install 'emosim[batch]')", file=sys.stderr)


def _batch(args: argparse.Namespace) -> int:
    from emosim.batch import PipelineConfig, folder_items, generation_items, run_batch
    from emosim.batch.pipeline import write_emotion_summary
    from emosim.batch.table import LEAD_COLUMNS

    from emosim.sim.balance import parse_balance_settings

    kwargs = _backend_kwargs(args)
    config = PipelineConfig(modes=tuple(m for m in args.modes.split(",") if m), feasibility=not args.no_feasibility,
                            self_collision=not args.no_self_collision, retarget=args.retarget, search=args.search,
                            balance=parse_balance_settings(args.balance or []))
    _warn_without_pyarrow()
    if args.spec.is_dir():
        items, shared = folder_items(args.spec, config.to_dict(), skip=[args.out]), None
    else:
        items, shared = generation_items(args.spec, config.to_dict())
    headline = [*LEAD_COLUMNS[:3], "emotion"]
    for mode in config.modes:
        headline += [f"{mode}.completed", f"{mode}.time_to_fall_s", f"{mode}.mpjpe_mm", f"{mode}.foot_skate_cm_s_mean"]
    headline += ["reference.foot_skate_cm_s_mean", "reference.required_residual_bw_mean", "seconds"]
    result = run_batch(items, args.out, shared=shared, markdown_columns=headline, **kwargs)
    write_emotion_summary(result.rows, config.modes, args.out)
    return _report(result, args)


def _sweep(args: argparse.Namespace) -> int:
    from emosim.batch.sweep import parse_seeds, parse_settings, run_sweep

    kwargs = _backend_kwargs(args)
    _warn_without_pyarrow()
    result, summary = run_sweep(args.case, parse_seeds(args.seeds), parse_settings(args.set), args.out,
                                preset=args.preset, data=args.data, **kwargs)
    return _report(result, args, {"figures": len(summary)})
