"""The demo's contact-path section: plausibility of generated walks with the contact path on and off, and foot traces.

Kept apart from `emosim.demo` so that page gains one call: `contact_section`
generates each trained-PB walk a second time without the contact path
(`generate(foot_lock=False)`: the network's joints alone, the retargeter
detecting stance), retargets it, and sets its reference figures beside those
of the demo's own (contact path on) reference; it draws the foot traces of one
walk: generated with and without the contact path, and its source clip.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from emosim.data.clip import Clip
from emosim.io import atomic_write_json, atomic_write_text

__all__ = ["CONTACT_KEYS", "contact_rows", "contact_section"]

#: (column, key of the reference report) shown on and off
CONTACT_KEYS = (("skate_cm_s", "foot_skate_cm_s_mean"), ("floating_frac", "floating_frac"),
                ("root_residual_bw", "root_residual_force_bw_mean"), ("com_over_support_frac", "com_over_support_frac"))


def contact_rows(net, pbs: dict[str, Any], seconds: float, fps: float, on_reports: dict[str, dict], rcfg) -> list[dict]:
    """One row per PB name: each CONTACT_KEYS figure with the contact path on (`on_reports`: the reference part of
    the demo's report of that walk) and off (generated again without it, retargeted with `rcfg`)."""
    from retarget import retarget

    from emosim.evaluate import ReportConfig, evaluate_reference
    from emosim.model import generate

    rows = []
    for name, pb in pbs.items():
        off = retarget(generate(net, pb, seconds, out_fps=fps, foot_lock=False), config=rcfg)
        got = {"on": on_reports[name], "off": evaluate_reference(off, ReportConfig(modes=(), self_collision=False))["reference"]}
        row: dict[str, Any] = {"walk": name}
        for col, key in CONTACT_KEYS:
            for side in ("off", "on"):
                row[f"{col} ({side})"] = float(got[side][key])
        rows.append(row)
    return rows


def contact_section(out: Path, net, seconds: float, fps: float, reports: list[dict], generated: dict[str, Clip],
                    train_clips: list[Clip], rcfg, html_table, figure) -> str:
    """Writes contact_path.json / .md and foot_traces_walk_<emotion>.png to `out`; returns the page section (html).

    Args:
        net: the demo's walk network; its trained PBs are compared.
        reports: the demo's plausibility reports (named "walk <emotion>" for those walks).
        generated: {emotion: clip} the demo's generated walks from the trained PBs (contact path on).
        train_clips: the demo's training clips; the first trained emotion with a source walk is traced.
        rcfg: the demo's retarget settings.
        html_table, figure: the demo's own table and figure helpers.
    """
    from emosim.model import generate, pb_targets
    from emosim.plots import plot_foot_traces

    by_name = {r["name"]: r["reference"] for r in reports}
    pbs = {n: pb for n, pb in pb_targets(net, "trained") if f"walk {n}" in by_name}
    rows = contact_rows(net, pbs, seconds, fps, {n: by_name[f"walk {n}"] for n in pbs}, rcfg)
    atomic_write_json(out / "contact_path.json", rows)
    if not rows:
        return ""
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()) + " |" for r in rows]
    atomic_write_text(out / "contact_path.md", "\n".join(lines) + "\n")
    sources = {c.emotion: c for c in train_clips[::-1] if c.behaviour == "walk"}  # the first of each emotion
    traced = next((n for n in pbs if n in sources and n in generated), None)
    fig = ""
    if traced is not None:
        src = sources[traced]
        src = src.resample(fps) if src.fps > fps else src
        plot_foot_traces({"generated, contact path": generated[traced],
                          "generated, no contact path": generate(net, pbs[traced], seconds, out_fps=fps, foot_lock=False),
                          "source": src.frames(0, generated[traced].n_frames)},
                         out / f"foot_traces_walk_{traced}.png", title=f"{traced} walk: foot points (thick: in stance)")
        fig = figure(f"foot_traces_walk_{traced}.png",
                     f"{traced} walk: stance foot positions over time, generated (with and without the contact path) vs source")
    return ('<h3 id="contact-path">Contact path: generated walks with it (on) and without it '
            "(off, <code>generate(foot_lock=False)</code>)</h3>"
            "<p>Reference figures after retargeting (no physics): foot skate, fraction of frames with a floating foot, "
            "inverse-dynamics root residual (mean, body weights), centre of mass over the support polygon. "
            '<a href="contact_path.md">contact_path.md</a> · <a href="contact_path.json">contact_path.json</a></p>'
            + html_table(rows) + fig)
