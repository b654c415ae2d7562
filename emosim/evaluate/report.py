"""The physical plausibility report: one dictionary per motion, JSON and markdown out.

A motion is judged three ways on the same humanoid: played back kinematically
(does the reference itself skate, penetrate, float, bend joints past their
limits, pass limbs through each other, need force from nowhere by inverse
dynamics?), tracked in `pd` (does it stay up on its own?) and in `assist`
(how much help does it need to stay up?).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from emosim.evaluate.metrics import (
    acceleration_error,
    com_support_fraction,
    contact_metrics,
    inverse_dynamics_root_residual,
    joint_limit_violations,
    mpjpe_mm,
    normalised_jerk,
)
from emosim.evaluate.self_collision import SelfCollisionProbe
from emosim.io import atomic_write_json, atomic_write_text
from emosim.errors import SimulationError
from emosim.sim import Rollout, TrackConfig, track_arrays
from emosim.sim.tracker import model_and_spec, same_humanoid

__all__ = ["ReportConfig", "evaluate_arrays", "evaluate_reference", "report_markdown", "write_reports"]


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """Which parts of the report to compute.

    Attributes:
        modes: physics modes to run ("pd", "assist"); kinematic playback always runs.
        self_collision: run the self-collision probe (one collision pass per frame).
        saturation_tol: an actuator counts as saturated above this fraction of its force limit.
    """

    modes: tuple[str, ...] = ("pd", "assist")
    self_collision: bool = True
    saturation_tol: float = 0.99


def _tracking_section(roll: Rollout) -> dict[str, float]:
    sim, ref = roll.keypoints_world_m, roll.keypoints_ref_world_m
    return {
        "mpjpe_mm": mpjpe_mm(sim, ref),
        "mpjpe_root_relative_mm": mpjpe_mm(sim, ref, root_relative=True),
        "accel_error_mps2": acceleration_error(sim, ref, roll.fps),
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
        "joint_torque_rms_nm": float(np.sqrt((force**2).mean())),
        "mechanical_power_w": float(power.mean()),
    }


def evaluate_arrays(
    model,
    qpos_ref: np.ndarray,
    fps: float,
    qvel_ref: np.ndarray | None = None,
    name: str = "",
    config: ReportConfig = ReportConfig(),
    spec=None,
) -> dict[str, Any]:
    """The plausibility report of a reference (T, nq) at `fps` on `model`.

    Args:
        model: the compiled humanoid the reference was retargeted to.
        qpos_ref, qvel_ref: the reference (qvel from finite differences when None).
        fps: frame rate.
        name: label of the motion in the report.
        config: what to compute.
        spec: the model's MjSpec, for the self-collision probe (default: assets/humanoid.xml).
    """
    qpos_ref = np.asarray(qpos_ref, dtype=np.float64)
    kin = track_arrays(model, qpos_ref, fps, qvel_ref=qvel_ref, config=TrackConfig(mode="kinematic"))
    qvel_ref = kin.qvel  # the reference velocities (given or differenced once), for every mode below
    report: dict[str, Any] = {
        "name": name,
        "frames": int(qpos_ref.shape[0]),
        "fps": float(fps),
        "duration_s": float((qpos_ref.shape[0] - 1) / fps),
    }
    reference = {"normalised_jerk": normalised_jerk(kin.keypoints_world_m, fps)}
    reference.update(contact_metrics(kin.foot_corners_world_m, fps))
    reference["com_over_support_frac"] = com_support_fraction(kin.com_world_m, kin.foot_corners_world_m)
    reference.update(inverse_dynamics_root_residual(model, kin.qpos, kin.qvel, fps, kin.foot_corners_world_m))
    reference.update(joint_limit_violations(model, qpos_ref))
    if config.self_collision:
        probe = SelfCollisionProbe(spec)
        if not same_humanoid(model, probe.model):
            raise SimulationError("self-collision probe: the model given is not the one its spec builds: pass "
                                  "the spec the reference was made with (Reference.spec())")
        reference.update(probe.sequence(qpos_ref))
    report["reference"] = reference

    for mode in config.modes:
        roll = track_arrays(model, qpos_ref, fps, qvel_ref=qvel_ref, config=TrackConfig(mode=mode, stop_on_fall=True),
                            spec=spec)
        section: dict[str, Any] = {"stop_reason": roll.stop_reason, "frames_simulated": roll.n_frames}
        section.update(_tracking_section(roll))
        section.update(contact_metrics(roll.foot_corners_world_m, fps))
        section.update(_effort_section(model, roll, config.saturation_tol))
        if mode == "pd":
            section["fell"] = roll.fell
            section["time_to_fall_s"] = roll.time_to_fall_s if roll.fell else report["duration_s"]
        if mode == "assist":
            bw = roll.body_weight_n
            f = np.linalg.norm(roll.residual_wrench[:, :3], axis=1) / bw
            t = np.linalg.norm(roll.residual_wrench[:, 3:], axis=1) / bw
            section.update({
                "residual_force_mean_bw": float(f.mean()),
                "residual_force_peak_bw": float(f.max()),
                "residual_torque_mean_bw_m": float(t.mean()),
                "residual_torque_peak_bw_m": float(t.max()),
            })
        report[mode] = section
    return report


def evaluate_reference(reference, config: ReportConfig = ReportConfig(), name: str | None = None) -> dict[str, Any]:
    """The report of a retarget.Reference (anything with qpos, fps, optional qvel and bone_scales)."""
    model, spec = model_and_spec(reference)
    if name is None:
        name = Path(getattr(reference, "source", "") or "").stem
    return evaluate_arrays(model, reference.qpos, reference.fps, qvel_ref=getattr(reference, "qvel", None),
                           name=name, config=config, spec=spec)


def _flatten(report: dict[str, Any]) -> dict[str, Any]:
    flat = {}
    for key, value in report.items():
        if isinstance(value, dict):
            for k, v in value.items():
                flat[f"{key}.{k}"] = v
        else:
            flat[key] = value
    return flat


def report_markdown(reports: Sequence[dict[str, Any]]) -> str:
    """A markdown table: one row per measure, one column per motion (side by side)."""
    flats = [_flatten(r) for r in reports]
    keys: list[str] = []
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


def write_reports(reports: Iterable[dict[str, Any]], json_path: str | os.PathLike | None = None,
                  markdown_path: str | os.PathLike | None = None) -> None:
    """Write reports as JSON (a list) and/or a markdown table, atomically."""
    reports = list(reports)
    if json_path is not None:
        atomic_write_json(json_path, reports)
    if markdown_path is not None:
        atomic_write_text(markdown_path, report_markdown(reports))
