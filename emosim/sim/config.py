"""Configuration of tracking a reference in physics."""

from __future__ import annotations

import dataclasses
import typing
from typing import Literal

import numpy as np

from emosim.config_check import check_choices, check_range
from emosim.errors import ConfigError
from emosim.sim.balance.config import BalanceConfig
from emosim.sim.search import SearchConfig

__all__ = ["MODES", "PHYSICS_MODES", "Mode", "Push", "TrackConfig"]

Mode = Literal["kinematic", "pd", "assist", "balance"]

#: kinematic: qpos set each frame (ground-truth playback); pd: the position servos track the
#: reference, nothing helps; assist: a residual wrench on the pelvis (PD on the root pose) keeps
#: the body up; balance: the inverse-dynamics balance controller, motor torques only.
MODES: tuple[str, ...] = typing.get_args(Mode)
#: The modes that simulate physics.
PHYSICS_MODES: tuple[str, ...] = ("pd", "assist", "balance")


@dataclasses.dataclass(frozen=True)
class Push:
    """An external force on a body for a while (a perturbation test); it counts as external force.

    Attributes:
        force_n: (3,) force in the world frame, N, applied at the body's centre of mass.
        start_s: when it starts, s from the start of the rollout.
        duration_s: how long it lasts, s.
        body: the body pushed (default the pelvis).
    """

    force_n: tuple[float, float, float]
    start_s: float
    duration_s: float
    body: str = "pelvis"

    def __post_init__(self) -> None:
        force = np.asarray(self.force_n, dtype=float)
        if force.shape != (3,) or not np.isfinite(force).all():
            raise ConfigError(f"Push.force_n {self.force_n!r}: expected three finite numbers (N)")
        if not (self.start_s >= 0 and self.duration_s > 0):
            raise ConfigError(f"Push: start_s {self.start_s!r} must be >= 0 and duration_s {self.duration_s!r} > 0")
        object.__setattr__(self, "force_n", tuple(float(v) for v in force))


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How a reference is tracked, and what counts as having tracked it.

    A rollout is "completed" only if it reaches the end of the reference, did not fall, and
    stayed tracked: its root-relative MPJPE (mean over the 26 keypoints, pelvis subtracted)
    averaged over every `tracking_window_s` window stays under `tracking_threshold_mm`.
    Otherwise its stop_reason says "fell", "lost tracking at T s" or "diverged at T s: ...".
    The same rule holds in every physics mode.

    Attributes:
        mode: one of MODES.
        fall_height_ratio: the body has fallen when the pelvis is below this fraction of the
            reference pelvis height at the same frame...
        tilt_limit_deg: ... or the thorax's up axis turns beyond this from the reference thorax's.
        stop_on_fall: stop the rollout at the fall.
        tracking_threshold_mm: root-relative MPJPE limit of a tracked window.
        tracking_window_s: length of that window.
        assist_freq_hz: natural frequency of the root PD in `assist` (gains scale with body mass and inertia).
        assist_damping_ratio: damping ratio of that PD.
        balance: the balance controller's settings (mode "balance").
        push: an optional external push (perturbation tests), in any physics mode.
        search: mode "balance" only: rewind before each failure and search corrections of the
            controller's targets (emosim.sim.search.SearchConfig); None: the controller alone.
        initial_state: "reference" (reference state initialisation: pose and velocity of frame 0).
    """

    mode: Mode = "pd"
    fall_height_ratio: float = 0.6
    tilt_limit_deg: float = 60.0
    stop_on_fall: bool = True
    tracking_threshold_mm: float = 100.0
    tracking_window_s: float = 1.0
    assist_freq_hz: float = 3.0
    assist_damping_ratio: float = 1.0
    balance: BalanceConfig = BalanceConfig()
    push: Push | None = None
    search: SearchConfig | None = None
    initial_state: Literal["reference"] = "reference"

    def __post_init__(self) -> None:
        check_choices(self, {"mode": "tracking mode"})
        check_range("fall_height_ratio", self.fall_height_ratio, gt=0, lt=1)
        check_range("tilt_limit_deg", self.tilt_limit_deg, gt=0, le=180)
        check_range("tracking_threshold_mm", self.tracking_threshold_mm, gt=0)
        check_range("tracking_window_s", self.tracking_window_s, gt=0)
        check_range("assist_freq_hz", self.assist_freq_hz, gt=0)
        check_range("assist_damping_ratio", self.assist_damping_ratio, ge=0)
        if not isinstance(self.balance, BalanceConfig):
            raise ConfigError(f"balance: expected a BalanceConfig, got {type(self.balance).__name__}")
        if self.push is not None and not isinstance(self.push, Push):
            raise ConfigError(f"push: expected a Push or None, got {type(self.push).__name__}")
        if self.search is not None:
            if not isinstance(self.search, SearchConfig):
                raise ConfigError(f"search: expected a SearchConfig or None, got {type(self.search).__name__}")
            if self.mode != "balance":
                raise ConfigError(f"search: corrections are searched over the balance controller; mode is {self.mode!r}")

    def replace(self, **changes) -> "TrackConfig":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)
