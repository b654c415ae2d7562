"""Configuration of PD tracking in physics."""

from __future__ import annotations

import dataclasses

from emosim.errors import ConfigError

__all__ = ["MODES", "TrackConfig"]

#: kinematic: qpos set each frame (ground-truth playback); pd: free root, nothing helps;
#: assist: a residual wrench on the pelvis (PD on the root pose) keeps the body up.
MODES: tuple[str, ...] = ("kinematic", "pd", "assist")


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How a reference is tracked.

    Attributes:
        mode: one of MODES.
        fall_height_ratio: `pd` falls when the pelvis is below this fraction of the
            reference pelvis height at the same frame.
        tilt_limit_deg: `pd` falls when the thorax's up axis tilts beyond this from vertical.
        stop_on_fall: stop the rollout at the fall (pd mode).
        assist_freq_hz: natural frequency of the root PD in `assist` (gains scale with body mass and inertia).
        assist_damping_ratio: damping ratio of that PD.
        initial_state: "reference" (reference state initialisation: pose and velocity of frame 0).
    """

    mode: str = "pd"
    fall_height_ratio: float = 0.6
    tilt_limit_deg: float = 60.0
    stop_on_fall: bool = True
    assist_freq_hz: float = 3.0
    assist_damping_ratio: float = 1.0
    initial_state: str = "reference"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"unknown tracking mode {self.mode!r}; expected one of {', '.join(MODES)}")
        if not 0 < self.fall_height_ratio < 1:
            raise ConfigError(f"fall_height_ratio {self.fall_height_ratio}: expected a value in (0, 1)")
        if not 0 < self.tilt_limit_deg <= 180:
            raise ConfigError(f"tilt_limit_deg {self.tilt_limit_deg}: expected a value in (0, 180]")
        if self.assist_freq_hz <= 0 or self.assist_damping_ratio < 0:
            raise ConfigError("assist_freq_hz must be > 0 and assist_damping_ratio >= 0")
        if self.initial_state != "reference":
            raise ConfigError(f"initial_state {self.initial_state!r}: expected 'reference'")
