"""The project's exceptions: one base, one subclass per area.

Every message names the bad value and what was expected, so a user reading a
single line knows what to fix.
"""

from __future__ import annotations

__all__ = [
    "EmosimError",
    "DataError",
    "ShapeError",
    "ParseError",
    "RigError",
    "ConfigError",
    "LimitError",
    "ModelError",
    "RetargetError",
    "SimulationError",
    "RenderError",
]


class EmosimError(Exception):
    """Base class of every error emosim raises on purpose."""


class DataError(EmosimError):
    """Motion data that cannot be used: wrong labels, NaN values, bad files."""


class ShapeError(DataError, ValueError):
    """An array whose shape is not the one expected at a public boundary."""

    def __init__(self, what: str, expected: str, got: tuple[int, ...] | str):
        self.what, self.expected, self.got = what, expected, got
        super().__init__(f"{what}: expected shape {expected}, got {tuple(got) if not isinstance(got, str) else got}")


class ParseError(DataError):
    """A malformed input file; names the file and the (1-based) line."""

    def __init__(self, path: object, line: int | None, message: str):
        self.path, self.line, self.message = str(path), line, message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class RigError(DataError):
    """A skeleton that cannot be mapped onto the 26 joints (no two legs, no spine, ...); names what is missing.

    `reason` is the message without the file name, for callers that add their own context.
    """

    def __init__(self, message: str, reason: str | None = None):
        self.reason = reason if reason is not None else message
        super().__init__(message)


class ConfigError(EmosimError, ValueError):
    """An invalid configuration value or preset name."""


class LimitError(DataError, ConfigError):
    """An input larger than a limit of `emosim.limits` (frames, joints, seconds, fps, bytes); says how to raise it.

    A DataError (the data is past what is allowed: a loader's callers catch it with the rest of
    bad input) and a ConfigError (the limit is a setting the user can raise).
    """

    def __init__(self, what: str, value: object, limit: object, env: str, below: bool = False):
        self.what, self.value, self.limit, self.env, self.below = what, value, limit, env, below
        relation, change = ("is below the minimum of", "lower") if below else ("exceeds the limit of", "raise")
        super().__init__(f"{what}: {value} {relation} {limit} ({change} it with the environment variable {env}=N)")


class ModelError(EmosimError):
    """RNNPB training, checkpoint or inference problems."""


class RetargetError(EmosimError):
    """Retargeting could not map a clip onto the humanoid."""


class SimulationError(EmosimError):
    """MuJoCo physics diverged or was set up wrongly."""


class RenderError(EmosimError):
    """Off-screen rendering or video encoding failed."""
