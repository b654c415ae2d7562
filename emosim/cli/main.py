"""Entry point of the `emosim` console script.

Each area registers its sub-commands from its own module (`register(sub)`),
so the data, model, retargeting, physics and demo commands grow separately.
Heavy imports (torch, mujoco) happen inside the handlers, keeping `--help` fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from emosim.errors import EmosimError

__all__ = ["main", "build_parser", "COMMAND_MODULES"]

#: Modules under emosim.cli that register sub-commands, in --help order.
COMMAND_MODULES: tuple[str, ...] = ("data_cmd", "model_cmd", "experiment_cmd", "retarget_cmd", "physics_cmd", "mirror_cmd",
                                     "demo_cmd", "batch_cmd")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="emosim",
        description="Emotion-conditioned human motion: mocap -> RNNPB -> retarget -> MuJoCo physics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"emosim.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"emosim.cli.{name}":
                continue  # that area is not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the process exit code (0 ok, 2 bad input, 1 failure)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except EmosimError as exc:
        print(f"emosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"emosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"emosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
