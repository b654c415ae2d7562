"""The plausibility report: its measures, and that implausible motions score worse."""

from __future__ import annotations

import json

import numpy as np
import pytest

from emosim.contact import corner_contact_metrics
from emosim.evaluate import ReportConfig, evaluate_arrays, report_markdown, write_reports
from emosim.evaluate.metrics import (
    _cone_distance,
    mpjpe_mm,
    normalised_jerk,
    point_in_hull,
)


@pytest.fixture(scope="module")
def model():
    from emosim.humanoid import load_model

    return load_model()


def _rocking(model, frames=240, freq_hz=1.0, amp_m=0.2):
    """The standing pose rocked back and forth along x (feet dragged along)."""
    q = np.tile(model.qpos0, (frames, 1))
    t = np.arange(frames) / 120.0
    q[:, 0] += amp_m * np.sin(2 * np.pi * freq_hz * t)
    return q


def test_point_in_hull_and_cone_distance():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float)
    assert point_in_hull(np.array([0.5, 0.2]), square)
    assert not point_in_hull(np.array([1.5, 0.5]), square)
    assert not point_in_hull(np.array([0.0, 0.0]), square[:2])
    f = np.array([[0.0, 0.0, 10.0], [5.0, 0.0, 10.0], [20.0, 0.0, 10.0], [0.0, 0.0, -3.0]])
    d = _cone_distance(f, mu=1.0)
    assert d[0] == 0 and d[1] == 0
    assert d[2] == pytest.approx(10.0 / np.sqrt(2))
    assert d[3] == pytest.approx(3.0)


def test_mpjpe_and_jerk():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 26, 3))
    assert mpjpe_mm(a, a) == 0
    assert mpjpe_mm(a + [0.01, 0, 0], a) == pytest.approx(10.0)
    assert mpjpe_mm(a + [0.01, 0, 0], a, root_relative=True) == pytest.approx(0.0, abs=1e-9)
    t = np.linspace(0, 1, 121)[:, None, None]
    smooth = np.broadcast_to(np.sin(2 * np.pi * t), (121, 26, 3)).copy()
    noisy = smooth + rng.normal(scale=0.01, size=smooth.shape)
    assert normalised_jerk(noisy, 120) > 10 * normalised_jerk(smooth, 120)
    # dimensionless: the same motion scaled in size scores the same
    assert normalised_jerk(3 * smooth, 120) == pytest.approx(normalised_jerk(smooth, 120), rel=1e-9)


def test_contact_metrics_on_boxes():
    corners = np.zeros((10, 4, 8, 3))
    corners[..., 2] = 0.0
    m = corner_contact_metrics(corners, 30.0)
    assert m["foot_skate_cm_s_mean"] == 0 and m["penetration_mm_max"] == 0 and m["floating_frac"] == 0
    sliding = corners.copy()
    sliding[..., 0] += (np.arange(10) / 30.0 * 0.5)[:, None, None]  # 0.5 m/s on the floor
    assert corner_contact_metrics(sliding, 30.0)["foot_skate_cm_s_mean"] == pytest.approx(50.0)
    sunk = corners.copy()
    sunk[..., 2] -= 0.004
    sunk[:5, ..., 2] += 0.002  # 2 mm deep in half the frames, 4 mm in the others
    m = corner_contact_metrics(sunk, 30.0)
    assert m["penetration_mm_max"] == pytest.approx(4.0) and m["penetration_mm_mean"] == pytest.approx(3.0)
    lifted = corners.copy()
    lifted[..., 2] += 0.1
    m = corner_contact_metrics(lifted, 30.0)
    assert m["floating_mm_mean"] == pytest.approx(100.0) and m["floating_frac"] == 1.0


def test_report_has_every_section(model):
    report = evaluate_arrays(model, _rocking(model, 120), 120.0, name="rock")
    json.dumps(report)  # JSON-ready
    ref = report["reference"]
    for key in ("foot_skate_cm_s_mean", "penetration_mm_mean", "penetration_mm_max", "floating_mm_mean",
                "com_over_support_frac", "root_residual_force_bw_mean", "required_residual_bw_mean",
                "required_residual_bw_max", "feasible_frac", "joint_limit_violation_frac", "self_collision_frac",
                "normalised_jerk"):
        assert key in ref
    for mode in ("balance", "pd", "assist"):
        for key in ("completed", "stop_reason", "mpjpe_mm", "mpjpe_root_relative_mm", "accel_error_mps2_mean",
                    "time_to_fall_s", "actuator_saturation_frac", "joint_torque_nm_rms", "mechanical_power_w_mean",
                    "external_force_bw_mean", "realtime_factor"):
            assert key in report[mode], (mode, key)
    assert report["balance"]["external_force_bw_max"] == 0.0 and report["pd"]["external_force_bw_max"] == 0.0
    for key in ("external_force_bw_max", "external_torque_bw_m_mean"):
        assert key in report["assist"]


def test_lifted_feet_score_worse(model):
    source = np.tile(model.qpos0, (240, 1))
    lifted = source.copy()
    lifted[:, 2] += 0.10
    cfg = ReportConfig(modes=("assist",), self_collision=False)
    a = evaluate_arrays(model, source, 120.0, name="source", config=cfg)
    b = evaluate_arrays(model, lifted, 120.0, name="lifted", config=cfg)
    assert b["reference"]["floating_mm_mean"] > a["reference"]["floating_mm_mean"] + 80
    assert b["reference"]["com_over_support_frac"] < a["reference"]["com_over_support_frac"]
    assert b["reference"]["root_residual_force_bw_mean"] > a["reference"]["root_residual_force_bw_mean"] + 0.5
    # Held 10 cm above the floor, the whole weight is outside help, before any simulation.
    assert b["reference"]["required_residual_bw_mean"] == pytest.approx(1.0, abs=0.05)
    assert a["reference"]["required_residual_bw_mean"] < 0.01 and a["reference"]["feasible_frac"] == 1.0
    assert b["assist"]["external_force_bw_mean"] > a["assist"]["external_force_bw_mean"] + 0.5


@pytest.mark.slow
def test_doubled_speed_scores_worse(model):
    cfg = ReportConfig(modes=("pd", "assist"), self_collision=False)
    normal = evaluate_arrays(model, _rocking(model, 240, freq_hz=1.0), 120.0, config=cfg)
    # Speed doubled: the same motion played in half the time.
    fast = evaluate_arrays(model, _rocking(model, 240, freq_hz=2.0), 120.0, config=cfg)
    assert fast["reference"]["root_residual_force_bw_mean"] > normal["reference"]["root_residual_force_bw_mean"]
    assert fast["reference"]["required_residual_bw_mean"] > normal["reference"]["required_residual_bw_mean"]
    assert fast["reference"]["foot_skate_cm_s_mean"] > 1.5 * normal["reference"]["foot_skate_cm_s_mean"]
    assert fast["assist"]["external_force_bw_mean"] > normal["assist"]["external_force_bw_mean"]


def test_self_collision_is_flagged(model):
    from emosim.evaluate import SelfCollisionProbe

    probe = SelfCollisionProbe()
    q = np.tile(model.qpos0, (5, 1))
    assert probe.sequence(q)["self_collision_frac"] == 0
    for name in ("right_hip_abduction", "left_hip_abduction"):
        adr = model.jnt_qposadr[model.joint(name).id]
        lo, hi = model.jnt_range[model.joint(name).id]
        # whichever end of the range swings the thighs into each other
        q[2:, adr] = hi if probe.frame(_with(q[0], adr, hi))[0] else lo
    result = probe.sequence(q)
    assert result["self_collision_frac"] == pytest.approx(3 / 5) and result["self_collision_depth_mm_max"] > 10


def _with(qpos, adr, value):
    q = qpos.copy()
    q[adr] = value
    return q


def test_side_by_side_markdown_and_files(tmp_path, model):
    cfg = ReportConfig(modes=(), self_collision=False)
    reports = [evaluate_arrays(model, _rocking(model, 60), 120.0, name=n, config=cfg) for n in ("a", "b")]
    md = report_markdown(reports)
    assert md.splitlines()[0] == "| measure | a | b |"
    assert any(line.startswith("| reference.floating_mm_mean |") for line in md.splitlines())
    write_reports(reports, tmp_path / "r.json", tmp_path / "r.md")
    assert json.loads((tmp_path / "r.json").read_text())[1]["name"] == "b"


def test_typed_report_round_trips_and_rejects_renamed_figures(model):
    from emosim.errors import DataError
    from emosim.evaluate import PlausibilityReport, ReferenceSummary, report_arrays

    cfg = ReportConfig(modes=("pd", "assist"), self_collision=False)
    report = report_arrays(model, _rocking(model, 60), 120.0, name="rock", config=cfg)
    as_dict = report.to_dict()
    # The JSON of the typed report is the report's JSON: the same keys in the same order.
    assert list(as_dict) == ["name", "frames", "fps", "duration_s", "reference", "pd", "assist"]
    assert "self_collision_frac" not in as_dict["reference"] and "required_residual_bw_mean" in as_dict["reference"]
    assert "external_torque_bw_m_mean" in as_dict["assist"] and "external_torque_bw_m_mean" not in as_dict["pd"]
    assert PlausibilityReport.from_dict(json.loads(json.dumps(as_dict))) == report
    assert report.pd.mode == "pd" and report.balance is None
    assert report.assist.external_force_bw_mean == as_dict["assist"]["external_force_bw_mean"]
    renamed = dict(as_dict["reference"])
    renamed["foot_skate_mean"] = renamed.pop("foot_skate_cm_s_mean")
    with pytest.raises(DataError, match="foot_skate_mean"):
        ReferenceSummary.from_dict(renamed)
    with pytest.raises(DataError, match="walk"):
        PlausibilityReport.from_dict({**as_dict, "walk": {}})
