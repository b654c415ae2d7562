"""The physical plausibility report of a motion (reference playback and feasibility; balance, pd and assist tracking)."""

from emosim.evaluate.plausibility import PhysicsSummary, PlausibilityReport, ReferenceSummary
from emosim.evaluate.report import (
    HEADLINE_KEYS,
    ReportConfig,
    evaluate_arrays,
    evaluate_reference,
    reference_feasibility_summary,
    report_arrays,
    report_markdown,
    report_reference,
    rollout_summary,
    write_reports,
)
from emosim.evaluate.self_collision import SelfCollisionProbe

__all__ = ["HEADLINE_KEYS", "PhysicsSummary", "PlausibilityReport", "ReferenceSummary", "ReportConfig",
           "SelfCollisionProbe", "evaluate_arrays", "evaluate_reference", "reference_feasibility_summary",
           "report_arrays", "report_markdown", "report_reference", "rollout_summary", "write_reports"]
