"""The physical plausibility report: one `PlausibilityReport` per motion, JSON and markdown out.

A motion is judged on the same humanoid: played back kinematically (does the reference
itself skate, penetrate, float, bend joints past their limits, pass limbs through each
other, and how much outside force does it need: the contact QP with a root slack,
`required_residual_bw_*`, beside the contact-free inverse dynamics residual?), then in
physics: `balance` (can the humanoid do it on its own actuators?), `pd` (do plain servos
hold it up?) and `assist` (how much help keeps it up?). Every physics section says whether
the rollout completed, by the one rule of emosim.sim.TrackConfig.

`report_arrays` / `report_reference` return the typed report (emosim.evaluate.plausibility);
`evaluate_arrays` / `evaluate_reference` its JSON dictionary (`PlausibilityReport.to_dict()`).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from emosim.contact import corner_contact_metrics
from emosim.evaluate.metrics import (
    acceleration_error,
    com_support_fraction,
    inverse_dynamics_root_residual,
    joint_limit_violations,
    mpjpe_mm,
    normalised_jerk,
)
from emosim.evaluate.plausibility import PhysicsSummary, PlausibilityReport, ReferenceSummary
from emosim.evaluate.self_collision import SelfCollisionProbe
from emosim.io import atomic_write_json, atomic_write_text
from emosim.errors import SimulationError
from emosim.sim import Rollout, TrackConfig, track_arrays
from emosim.sim.tracker import model_and_spec, same_humanoid

__all__ = ["ReportConfig", "evaluate_arrays", "evaluate_reference", "report_arrays", "report_reference",
           "report_markdown", "rollout_summary", "clock_summary", "reference_feasibility_summary", "write_reports", "HEADLINE_KEYS"]

#: The rows the markdown table puts first: can the humanoid do it, and how much help does it need?
HEADLINE_KEYS: tuple[str, ...] = (
    "balance.completed", "balance.stop_reason", "balance.time_to_fall_s", "balance.fall_direction",
    "balance.fall_onset_s", "balance.mpjpe_mm",
    "balance.mpjpe_root_relative_mm", "reference.required_residual_bw_mean", "reference.required_residual_bw_max",
    "pd.completed", "pd.time_to_fall_s", "pd.mpjpe_mm", "assist.completed", "assist.mpjpe_root_relative_mm",
    "assist.external_force_bw_mean",
)


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """Which parts of the report to compute.

    Attributes:
        modes: physics modes to run (of "balance", "pd", "assist"); kinematic playback always runs.
        self_collision: run the self-collision probe (one collision pass per frame).
        feasibility: run the contact QP with root slack on every reference frame.
        saturation_tol: an actuator counts as saturated above this fraction of its force limit.
        track: the tracking settings (fall and tracking criteria, balance gains); its mode is
            replaced by each of `modes`.
    """

    modes: tuple[str, ...] = ("balance", "pd", "assist")
    self_collision: bool = True
    feasibility: bool = True
    saturation_tol: float = 0.99
    track: TrackConfig = TrackConfig()

    def __post_init__(self) -> None:
        from emosim.errors import ConfigError
        from emosim.sim import PHYSICS_MODES

        bad = [m for m in self.modes if m not in PHYSICS_MODES]
        if bad:
            raise ConfigError(f"report modes {', '.join(map(repr, bad))}: expected some of {', '.join(PHYSICS_MODES)}")


def rollout_summary(roll: Rollout, reference_frames: int | None = None) -> dict[str, Any]:
    """The outcome of a rollout in the words every report and `emosim track --json` use.

    Keys: mode, frames (of the reference), frames_simulated, stop_reason, completed, fell,
    time_to_fall_s (None if it did not fall), mpjpe_mm, mpjpe_root_relative_mm (means over
    frames and keypoints), external_force_bw_mean / _max (assist's pelvis wrench and any push;
    0 for pd and balance), qp_failures (balance), realtime_factor, wall_time_s (the search's
    time included), and search_candidates, search_repairs, search_sim_s, search_settings
    (TrackConfig.search: candidate corrections simulated, failures got past, candidates' simulated
    seconds, 0 without; the controller settings of the pass kept, "" for TrackConfig.balance),
    then, for a rollout that fell, why (emosim.sim.fall; each None where it did not fall):
    fall_direction (forward, backward, left or right of the body), fall_direction_deg,
    fall_capture_point_outside_m, fall_onset_s (since when its capture point stayed over 10 cm
    from the reference's) and fall_support_at_onset (the foot boxes down then).
    """
    from emosim.sim.fall import fall_summary

    sim, ref = roll.keypoints_world_m, roll.keypoints_ref_world_m
    external = roll.external_force_bw()
    return {
        "mode": roll.mode,
        "frames": int(reference_frames if reference_frames is not None else roll.n_frames),
        "frames_simulated": roll.n_frames,
        "stop_reason": roll.stop_reason,
        "completed": roll.completed,
        "fell": bool(roll.fell),
        "time_to_fall_s": roll.time_to_fall_s,
        "mpjpe_mm": mpjpe_mm(sim, ref),
        "mpjpe_root_relative_mm": mpjpe_mm(sim, ref, root_relative=True),
        "external_force_bw_mean": float(external.mean()),
        "external_force_bw_max": float(external.max()),
        "qp_failures": int(roll.qp_failures),
        "realtime_factor": float(roll.realtime_factor),
        "wall_time_s": float(roll.wall_time_s),
        "search_candidates": int(roll.search_candidates),
        "search_repairs": int(roll.search_repairs),
        "search_sim_s": float(roll.search_sim_s),
        "search_settings": str(roll.search_settings),
        **fall_summary(roll),
    }


def clock_summary(roll: Rollout) -> dict[str, float]:
    """The reference clock of a rollout (`emosim track --json` adds these to rollout_summary's keys).

    A balance controller with a warped clock (BalanceConfig.phase_gain / phase_wait_landing)
    tracks the reference at a time that may lead or lag simulation time; rollout_summary's
    errors and stop reason are then judged at the tracked reference time. Keys:
    clock_lag_max_s, clock_lead_max_s (how far the clock fell behind / ran ahead), clock_warp_mean
    (reference s per simulated s), and the errors against the reference at simulation time,
    mpjpe_sim_time_mm and mpjpe_root_relative_sim_time_mm; unwarped: 0, 0, 1 and the same errors.
    """
    lag = roll.clock_lag_s()
    return {
        "clock_lag_max_s": float(max(0.0, lag.max())),
        "clock_lead_max_s": float(max(0.0, -lag.min())),
        "clock_warp_mean": roll.clock_warp_mean(),
        "mpjpe_sim_time_mm": float(roll.error_sim_time_mm().mean()),
        "mpjpe_root_relative_sim_time_mm": float(roll.error_sim_time_mm(True).mean()),
    }


def _tracking_section(roll: Rollout) -> dict[str, float]:
    sim, ref = roll.keypoints_world_m, roll.keypoints_ref_world_m
    return {
        "accel_error_mps2_mean": acceleration_error(sim, ref, roll.fps),
        "normalised_jerk": normalised_jerk(sim, roll.fps),
    }


def _effort_section(model, roll: Rollout, tol: float) -> dict[str, float]:
    force = roll.actuator_force
    limit = np.abs(roll.forcerange).max(axis=1)
    limited = limit > 0
    sat = (np.abs(force[:, limited]) >= tol * limit[limited]).mean() if limited.any() else 0.0
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    power = np.abs(force * roll.qvel[:, dof]).sum(axis=1)
    return {
        "actuator_saturation_frac": float(sat),
        "joint_torque_nm_rms": float(np.sqrt((force**2).mean())),
        "mechanical_power_w_mean": float(power.mean()),
    }


def report_arrays(
    model,
    qpos_ref: np.ndarray,
    fps: float,
    qvel_ref: np.ndarray | None = None,
    name: str = "",
    config: ReportConfig = ReportConfig(),
    spec=None,
    contacts: np.ndarray | None = None,
    rollouts: dict[str, Rollout] | None = None,
) -> PlausibilityReport:
    """The plausibility report of a reference (T, nq) at `fps` on `model`.

    Args:
        model: the compiled humanoid the reference was retargeted to.
        qpos_ref, qvel_ref: the reference (qvel from finite differences when None).
        fps: frame rate.
        name: label of the motion in the report.
        config: what to compute.
        spec: the model's MjSpec, for the self-collision probe and the assist / balance
            variants (default: assets/humanoid.xml).
        contacts: (T, 4) stance flags of the reference (retarget.Reference.contacts), for the
            balance controller's schedule and the feasibility QP; None: from the heights alone.
        rollouts: if given, filled with mode -> Rollout (to render or save what was measured).
    """
    qpos_ref = np.asarray(qpos_ref, dtype=np.float64)
    kin = track_arrays(model, qpos_ref, fps, qvel_ref=qvel_ref, config=TrackConfig(mode="kinematic"))
    qvel_ref = kin.qvel  # the reference velocities (given or differenced once), for every mode below
    reference: dict[str, Any] = {"normalised_jerk": normalised_jerk(kin.keypoints_world_m, fps)}
    reference.update(corner_contact_metrics(kin.foot_corners_world_m, fps))
    reference["com_over_support_frac"] = com_support_fraction(kin.com_world_m, kin.foot_corners_world_m)
    if config.feasibility:
        reference.update(reference_feasibility_summary(model, qpos_ref, fps, contacts, config.track.balance, spec))
    reference.update(inverse_dynamics_root_residual(model, kin.qpos, kin.qvel, fps, kin.foot_corners_world_m))
    reference.update(joint_limit_violations(model, qpos_ref))
    if config.self_collision:
        probe = SelfCollisionProbe(spec)
        if not same_humanoid(model, probe.model):
            raise SimulationError("self-collision probe: the model given is not the one its spec builds: pass "
                                  "the spec the reference was made with (Reference.spec())")
        reference.update(probe.sequence(qpos_ref))
    summary = ReferenceSummary.from_dict(reference)  # a renamed figure fails here, before the physics
    physics = []
    for mode in config.modes:
        roll = track_arrays(model, qpos_ref, fps, qvel_ref=qvel_ref, spec=spec, contacts=contacts,
                            config=config.track.replace(mode=mode, search=config.track.search if mode == "balance" else None))
        section = rollout_summary(roll, qpos_ref.shape[0])
        if not roll.fell:
            section["time_to_fall_s"] = None
        section.update(_tracking_section(roll))
        section.update(corner_contact_metrics(roll.foot_corners_world_m, fps))
        section.update(_effort_section(model, roll, config.saturation_tol))
        if mode == "assist":
            torque = np.linalg.norm(roll.residual_wrench[:, 3:], axis=1) / roll.body_weight_n
            section["external_torque_bw_m_mean"] = float(torque.mean())
            section["external_torque_bw_m_max"] = float(torque.max())
        physics.append(PhysicsSummary.from_dict(section))
        if rollouts is not None:
            rollouts[mode] = roll
    return PlausibilityReport(name=name, frames=int(qpos_ref.shape[0]), fps=float(fps),
                              duration_s=float((qpos_ref.shape[0] - 1) / fps),
                              reference=summary, physics=tuple(physics))


def evaluate_arrays(model, qpos_ref: np.ndarray, fps: float, qvel_ref: np.ndarray | None = None, name: str = "",
                    config: ReportConfig = ReportConfig(), spec=None, contacts: np.ndarray | None = None,
                    rollouts: dict[str, Rollout] | None = None) -> dict[str, Any]:
    """`report_arrays(...).to_dict()`: the report as its JSON dictionary."""
    return report_arrays(model, qpos_ref, fps, qvel_ref=qvel_ref, name=name, config=config, spec=spec,
                         contacts=contacts, rollouts=rollouts).to_dict()


def report_reference(reference, config: ReportConfig = ReportConfig(), name: str | None = None,
                     rollouts: dict[str, Rollout] | None = None) -> PlausibilityReport:
    """The report of a retarget.Reference (anything with qpos, fps, optional qvel, contacts and bone_scales).

    `rollouts`, if given, is filled with mode -> Rollout.
    """
    model, spec = model_and_spec(reference)
    if name is None:
        name = Path(getattr(reference, "source", "") or "").stem
    return report_arrays(model, reference.qpos, reference.fps, qvel_ref=getattr(reference, "qvel", None),
                           name=name, config=config, spec=spec, contacts=getattr(reference, "contacts", None),
                         rollouts=rollouts)


def evaluate_reference(reference, config: ReportConfig = ReportConfig(), name: str | None = None,
                       rollouts: dict[str, Rollout] | None = None) -> dict[str, Any]:
    """`report_reference(...).to_dict()`: the report of a retarget.Reference as its JSON dictionary."""
    return report_reference(reference, config, name=name, rollouts=rollouts).to_dict()


def reference_feasibility_summary(model, qpos_ref: np.ndarray, fps: float, contacts: np.ndarray | None,
                                  balance, spec=None) -> dict[str, float]:
    """required_residual_bw_mean / _max and friends (emosim.sim.balance.feasibility) of a reference."""
    from emosim.sim.balance import ControlReference, balance_model
    from emosim.sim.balance.feasibility import reference_feasibility

    motor = balance_model(spec)
    if not same_humanoid(model, motor):
        raise SimulationError("feasibility: the model given is not the one its spec builds: pass the spec the "
                              "reference was made with (Reference.spec())")
    prepared = ControlReference(motor, qpos_ref, fps, contacts, balance)
    return reference_feasibility(motor, prepared, balance).summary()


def _flatten(report: dict[str, Any]) -> dict[str, Any]:
    flat = {}
    for key, value in report.items():
        if isinstance(value, dict):
            for k, v in value.items():
                flat[f"{key}.{k}"] = v
        else:
            flat[key] = value
    return flat


def _as_dict(report: PlausibilityReport | dict[str, Any]) -> dict[str, Any]:
    return report.to_dict() if isinstance(report, PlausibilityReport) else report


def report_markdown(reports: Sequence[PlausibilityReport | dict[str, Any]]) -> str:
    """A markdown table: one row per measure, one column per motion (side by side)."""
    reports = [_as_dict(r) for r in reports]
    flats = [_flatten(r) for r in reports]
    keys: list[str] = [k for k in HEADLINE_KEYS if any(k in f for f in flats)]
    for f in flats:
        keys += [k for k in f if k not in keys and k != "name"]
    names = [str(r.get("name") or f"motion {i + 1}") for i, r in enumerate(reports)]
    lines = ["| measure | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    for key in keys:
        lines.append(f"| {key} | " + " | ".join(fmt(f.get(key)) for f in flats) + " |")
    return "\n".join(lines) + "\n"


def write_reports(reports: Iterable[PlausibilityReport | dict[str, Any]], json_path: str | os.PathLike | None = None,
                  markdown_path: str | os.PathLike | None = None) -> None:
    """Write reports as JSON (a list) and/or a markdown table, atomically."""
    reports = [_as_dict(r) for r in reports]
    if json_path is not None:
        atomic_write_json(json_path, reports)
    if markdown_path is not None:
        atomic_write_text(markdown_path, report_markdown(reports))
