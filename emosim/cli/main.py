"""Entry point of the `emosim` console script.

Each area registers its sub-commands from its own module (`register(sub)`),
so the data, model, retargeting, physics and demo commands grow separately.
Heavy imports (torch, mujoco) happen inside the handlers, keeping `--help` fast.
"""

from __future__ import annotations

import argparse
import importlib
import pickle
import re
import sys
import zipfile

from emosim.errors import EmosimError

__all__ = ["main", "build_parser", "one_line", "COMMAND_MODULES"]

#: Modules under emosim.cli that register sub-commands, in --help order.
COMMAND_MODULES: tuple[str, ...] = ("data_cmd", "model_cmd", "experiment_cmd", "retarget_cmd", "physics_cmd", "mirror_cmd",
                                     "demo_cmd", "batch_cmd")


#: Longest error line the CLI prints; longer messages (a hostile file's megabyte token) are cut.
MAX_ERROR_CHARS = 500


def one_line(text: object) -> str:
    """`text` on one line (whitespace runs become one space), cut to MAX_ERROR_CHARS."""
    line = " ".join(str(text).split())
    return line if len(line) <= MAX_ERROR_CHARS else line[: MAX_ERROR_CHARS - 3] + "..."


#: emosim.io.atomic_path's temporary names: DIR/.NAME.<8 random characters>SUFFIX beside the target DIR/NAME.
_TEMP_NAME = re.compile(r"^(?P<dir>.*/)?\.(?P<name>[^/]+)\.[a-z0-9_]{8}(\.[^./]+)?$")


def user_path(filename: object) -> str:
    """The path the user gave for one of emosim.io's temporary names (the name itself otherwise)."""
    match = _TEMP_NAME.match(str(filename))
    return f"{match['dir'] or ''}{match['name']}" if match else str(filename)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (the sub-parsers inherit it)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every available sub-command."""
    parser = _Parser(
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
    _refuse_empty_values(parser, args)
    try:
        return int(args.func(args) or 0)
    except EmosimError as exc:
        return _fail(args, exc, 2)
    except OSError as exc:  # unreadable, missing or unwritable path
        where = f"{user_path(exc.filename)}: " if getattr(exc, "filename", None) else ""
        return _fail(args, f"{where}{exc.strerror or exc}", 2)
    except (zipfile.BadZipFile, pickle.UnpicklingError, UnicodeDecodeError, EOFError, ValueError) as exc:
        # bad input that reached a library below emosim's own checks (numpy, zipfile, pickle)
        return _fail(args, f"cannot use the input ({type(exc).__name__}: {exc})", 2)
    except MemoryError:
        return _fail(args, "out of memory; the input is too large (see emosim.limits for the size limits)", 1)
    except KeyboardInterrupt:
        print(f"emosim {args.command}: interrupted", file=sys.stderr)
        return 130


def _refuse_empty_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """argparse (3.11) reads `--seconds=--` as an empty list without calling the option's type: refuse it.

    Walks the parser and the sub-command parsers the arguments chose.
    """
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = getattr(args, action.dest, None)
            if chosen in action.choices:
                _refuse_empty_values(action.choices[chosen], args)
        elif action.nargs is None and action.option_strings and getattr(args, action.dest, None) == []:
            parser.error(f"argument {'/'.join(action.option_strings)}: expected one value, got none ('--')")


def _fail(args: argparse.Namespace, message: object, code: int) -> int:
    """Print `emosim COMMAND: error: MESSAGE` as one line; returns the exit code."""
    print(one_line(f"emosim {args.command}: error: {message}"), file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
