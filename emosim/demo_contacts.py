"""The demo's contact-path section: plausibility of generated walks with the contact path on and off, and foot traces.

Kept apart from `emosim.demo` so that page gains one stage and one section:
`contact_path` generates each trained-PB walk a second time without the contact
path (`generate(foot_lock=False)`: the network's joints alone, the retargeter
detecting stance), retargets it, and sets its reference figures beside those of
the demo's own (contact path on) reference; it draws the foot traces of one walk:
generated with and without the contact path, and its source clip.
`contact_section_html` formats the result for the page.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Iterable

from emosim.data.clip import Clip
from emosim.io import atomic_write_json, atomic_write_text

__all__ = ["CONTACT_KEYS", "ContactPath", "contact_path", "contact_rows", "contact_section", "contact_section_html"]

#: (column, field of the reference summary, emosim.evaluate.ReferenceSummary) shown on and off
CONTACT_KEYS = (("skate_cm_s", "foot_skate_cm_s_mean"), ("floating_frac", "floating_frac"),
                ("root_residual_bw", "root_residual_force_bw_mean"), ("com_over_support_frac", "com_over_support_frac"))


@dataclasses.dataclass(frozen=True)
class ContactPath:
    """The contact path on / off: one row per trained-PB walk, and the foot-trace figure (file, caption) or None."""

    rows: tuple[dict[str, Any], ...]
    figure: tuple[str, str] | None


def contact_rows(net, pbs: dict[str, Any], seconds: float, fps: float, on_reports: dict[str, Any], rcfg,
                 map_jobs: Callable[[Callable, Iterable], Iterable] = map, use_cache: bool = True) -> list[dict]:
    """One row per PB name: each CONTACT_KEYS figure with the contact path on (`on_reports`: the ReferenceSummary
    of the demo's report of that walk) and off (generated again without it, retargeted with `rcfg`; the
    retarget + report jobs run through `map_jobs`)."""
    from emosim.demo_motion import MotionJob, run_motion
    from emosim.evaluate import ReportConfig
    from emosim.model import generate

    config = ReportConfig(modes=(), self_collision=False)
    jobs = [MotionJob(f"walk {name} (no contact path)", generate(net, pb, seconds, out_fps=fps, foot_lock=False),
                      rcfg, config, use_cache) for name, pb in pbs.items()]
    rows = []
    for name, (_, report, _) in zip(pbs, map_jobs(run_motion, jobs)):
        got = {"on": on_reports[name], "off": report.reference}
        row: dict[str, Any] = {"walk": name}
        for col, key in CONTACT_KEYS:
            for side in ("off", "on"):
                row[f"{col} ({side})"] = float(getattr(got[side], key))
        rows.append(row)
    return rows


def contact_path(out: Path, net, seconds: float, fps: float, on_reports: dict[str, Any], generated: dict[str, Clip],
                 train_clips: list[Clip], rcfg, map_jobs: Callable[[Callable, Iterable], Iterable] = map,
                 use_cache: bool = True) -> ContactPath:
    """Writes contact_path.json / .md and foot_traces_walk_<emotion>.png to `out`.

    Args:
        net: the demo's walk network; its trained PBs are compared.
        on_reports: {emotion: ReferenceSummary} of the demo's trained-PB walks (contact path on).
        generated: {emotion: clip} the demo's generated walks from the trained PBs (contact path on).
        train_clips: the demo's training clips; the first trained emotion with a source walk is traced.
        rcfg: the demo's retarget settings.
        map_jobs: how to run the retarget + report jobs (the demo's worker pool).
    """
    from emosim.model import generate, pb_points
    from emosim.plots import plot_foot_traces

    pbs = {t.name: t.pb for t in pb_points(net, "trained") if t.name in on_reports}
    rows = contact_rows(net, pbs, seconds, fps, {n: on_reports[n] for n in pbs}, rcfg, map_jobs, use_cache)
    atomic_write_json(out / "contact_path.json", rows)
    if not rows:
        return ContactPath((), None)
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()) + " |" for r in rows]
    atomic_write_text(out / "contact_path.md", "\n".join(lines) + "\n")
    sources = {c.emotion: c for c in train_clips[::-1] if c.behaviour == "walk"}  # the first of each emotion
    traced = next((n for n in pbs if n in sources and n in generated), None)
    figure = None
    if traced is not None:
        src = sources[traced]
        src = src.resample(fps) if src.fps > fps else src
        plot_foot_traces({"generated, contact path": generated[traced],
                          "generated, no contact path": generate(net, pbs[traced], seconds, out_fps=fps, foot_lock=False),
                          "source": src.frames(0, generated[traced].n_frames)},
                         out / f"foot_traces_walk_{traced}.png", title=f"{traced} walk: foot points (thick: in stance)")
        figure = (f"foot_traces_walk_{traced}.png",
                  f"{traced} walk: stance foot positions over time, generated (with and without the contact path) vs source")
    return ContactPath(tuple(rows), figure)


def contact_section_html(result: ContactPath, html_table, figure) -> str:
    """The page section of `contact_path`'s result (html); empty without rows.

    Args:
        html_table, figure: the demo's own table and figure helpers.
    """
    if not result.rows:
        return ""
    return ('<h3 id="contact-path">Contact path: generated walks with it (on) and without it '
            "(off, <code>generate(foot_lock=False)</code>)</h3>"
            "<p>Reference figures after retargeting (no physics): foot skate, fraction of frames with a floating foot, "
            "inverse-dynamics root residual (mean, body weights), centre of mass over the support polygon. "
            '<a href="contact_path.md">contact_path.md</a> · <a href="contact_path.json">contact_path.json</a></p>'
            + html_table(list(result.rows)) + (figure(*result.figure) if result.figure else ""))


def contact_section(out: Path, net, seconds: float, fps: float, reports: list, generated: dict[str, Clip],
                    train_clips: list[Clip], rcfg, html_table, figure) -> str:
    """`contact_path` + `contact_section_html` in one call, from plausibility reports (PlausibilityReport or their
    dicts) named "walk <emotion>"; returns the page section."""
    from emosim.evaluate import PlausibilityReport

    typed = [r if isinstance(r, PlausibilityReport) else PlausibilityReport.from_dict(r) for r in reports]
    on = {r.name.split(" ", 1)[1]: r.reference for r in typed if r.name.startswith("walk ")}
    return contact_section_html(contact_path(out, net, seconds, fps, on, generated, train_clips, rcfg), html_table, figure)
