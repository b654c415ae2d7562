"""The plausibility report as typed, frozen records: `PlausibilityReport` and its parts.

`emosim.evaluate.report` computes the figures; these classes hold them. Each class
is built from the figures' dictionary with `from_dict` (a missing or unknown key
raises there, at the first report, instead of when a reader asks for it at the
end of a long run) and writes them back with `to_dict`, which gives the JSON of
`plausibility.json` and `emosim report --json`, key for key and in order.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from emosim.errors import DataError

__all__ = ["PhysicsSummary", "PlausibilityReport", "ReferenceSummary"]


def _build(cls, figures: Mapping[str, Any], what: str):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = [k for k in figures if k not in names]
    required = [f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if k not in figures]
    if unknown or missing:
        raise DataError(f"{what}: unknown keys {unknown}, missing keys {missing}; expected the fields of {cls.__name__}")
    return cls(**figures)


def _without_none(record, optional: tuple[str, ...]) -> dict[str, Any]:
    """The record's fields in order, dropping the optional ones that were not computed (None)."""
    return {f.name: getattr(record, f.name) for f in dataclasses.fields(record)
            if not (f.name in optional and getattr(record, f.name) is None)}


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReferenceSummary:
    """The reference played back kinematically (no physics): how plausible the motion itself is.

    Contact figures come from the foot-box corners, `root_residual_*` from contact-free inverse
    dynamics, `required_residual_*` (None without the feasibility QP) from the contact QP with a
    root slack, `self_collision_*` (None without the probe) from one collision pass per frame.
    """

    normalised_jerk: float
    foot_skate_cm_s_mean: float
    penetration_mm_mean: float
    penetration_mm_max: float
    floating_mm_mean: float
    floating_frac: float
    com_over_support_frac: float
    required_residual_bw_mean: float | None = None
    required_residual_bw_max: float | None = None
    required_residual_force_bw_mean: float | None = None
    required_residual_torque_bw_m_mean: float | None = None
    feasible_frac: float | None = None
    root_residual_force_bw_mean: float
    root_residual_force_bw_max: float
    joint_limit_violation_frac: float
    joint_limit_violation_deg_max: float
    self_collision_frac: float | None = None
    self_collision_depth_mm_max: float | None = None

    _OPTIONAL = ("required_residual_bw_mean", "required_residual_bw_max", "required_residual_force_bw_mean",
                 "required_residual_torque_bw_m_mean", "feasible_frac", "self_collision_frac",
                 "self_collision_depth_mm_max")

    @classmethod
    def from_dict(cls, figures: Mapping[str, Any]) -> "ReferenceSummary":
        """From the figures' dictionary (the "reference" part of a report)."""
        return _build(cls, figures, "reference summary")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object, without the parts that were not computed."""
        return _without_none(self, self._OPTIONAL)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PhysicsSummary:
    """One physics mode's rollout of the reference (balance, pd or assist).

    The first fields are `emosim.evaluate.rollout_summary`'s (what `emosim track --json`
    prints); then tracking quality, the feet in physics and the actuator effort;
    `fall_*` only where it fell, `external_torque_*` only for assist.
    """

    mode: str
    frames: int
    frames_simulated: int
    stop_reason: str
    completed: bool
    fell: bool
    time_to_fall_s: float | None
    mpjpe_mm: float
    mpjpe_root_relative_mm: float
    external_force_bw_mean: float
    external_force_bw_max: float
    qp_failures: int
    realtime_factor: float
    wall_time_s: float
    search_candidates: int = 0
    search_repairs: int = 0
    search_sim_s: float = 0.0
    search_settings: str = ""
    fall_direction: str | None = None
    fall_direction_deg: float | None = None
    fall_capture_point_outside_m: float | None = None
    fall_onset_s: float | None = None
    fall_support_at_onset: str | None = None
    accel_error_mps2_mean: float
    normalised_jerk: float
    foot_skate_cm_s_mean: float
    penetration_mm_mean: float
    penetration_mm_max: float
    floating_mm_mean: float
    floating_frac: float
    actuator_saturation_frac: float
    joint_torque_nm_rms: float
    mechanical_power_w_mean: float
    external_torque_bw_m_mean: float | None = None
    external_torque_bw_m_max: float | None = None

    _OPTIONAL = ("fall_direction", "fall_direction_deg", "fall_capture_point_outside_m", "fall_onset_s",
                 "fall_support_at_onset", "external_torque_bw_m_mean", "external_torque_bw_m_max")

    @classmethod
    def from_dict(cls, figures: Mapping[str, Any]) -> "PhysicsSummary":
        """From the figures' dictionary (one mode's part of a report)."""
        return _build(cls, figures, f"{figures.get('mode', 'physics')} summary")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (time_to_fall_s is null when it did not fall)."""
        return _without_none(self, self._OPTIONAL)

    @property
    def outcome(self) -> str:
        """The outcome in a few words: completed, fell at t s, or what stopped it."""
        if self.completed:
            return "completed"
        if self.fell and self.time_to_fall_s is not None:
            way = f" {self.fall_direction}" if self.fall_direction else ""
            return f"fell{way} at {self.time_to_fall_s:.1f} s"
        return self.stop_reason


@dataclasses.dataclass(frozen=True)
class PlausibilityReport:
    """The plausibility report of one motion.

    Attributes:
        name: label of the motion.
        frames, fps, duration_s: the reference's length.
        reference: the reference played back kinematically.
        physics: one summary per physics mode run, in the order they ran.
    """

    name: str
    frames: int
    fps: float
    duration_s: float
    reference: ReferenceSummary
    physics: tuple[PhysicsSummary, ...] = ()

    def mode(self, mode: str) -> PhysicsSummary | None:
        """The summary of one physics mode, or None if it was not run."""
        return next((p for p in self.physics if p.mode == mode), None)

    @property
    def balance(self) -> PhysicsSummary | None:
        return self.mode("balance")

    @property
    def pd(self) -> PhysicsSummary | None:
        return self.mode("pd")

    @property
    def assist(self) -> PhysicsSummary | None:
        return self.mode("assist")

    def to_dict(self) -> dict[str, Any]:
        """The report's JSON object: name, frames, fps, duration_s, reference, then one key per mode."""
        out: dict[str, Any] = {"name": self.name, "frames": self.frames, "fps": self.fps,
                               "duration_s": self.duration_s, "reference": self.reference.to_dict()}
        out.update({p.mode: p.to_dict() for p in self.physics})
        return out

    @classmethod
    def from_dict(cls, report: Mapping[str, Any]) -> "PlausibilityReport":
        """From a report's JSON object (as `to_dict` writes it)."""
        from emosim.sim import PHYSICS_MODES

        known = {"name", "frames", "fps", "duration_s", "reference", *PHYSICS_MODES}
        unknown = [k for k in report if k not in known]
        if unknown or "reference" not in report:
            raise DataError(f"plausibility report {report.get('name')!r}: unknown keys {unknown} or no 'reference'; "
                            f"expected name, frames, fps, duration_s, reference and some of {', '.join(PHYSICS_MODES)}")
        return cls(name=str(report.get("name", "")), frames=int(report["frames"]), fps=float(report["fps"]),
                   duration_s=float(report["duration_s"]), reference=ReferenceSummary.from_dict(report["reference"]),
                   physics=tuple(PhysicsSummary.from_dict(v) for k, v in report.items() if k in PHYSICS_MODES))
