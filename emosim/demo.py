"""`emosim demo`: the whole pipeline on the embedded synthetic data (or a mocap folder).

synthesise (or load) -> train stand and walk RNNPBs (cached by data + config
hash) -> recognition table (Case 2) -> generate every trained PB and the
midpoints -> retarget -> track (balance, pd, assist) -> plausibility report ->
grid videos and single clips of the balance controller's physics -> plots -> one
static index.html linking everything.
"""

from __future__ import annotations

import dataclasses
import html
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from emosim.constants import EMOTIONS
from emosim.data.clip import Clip
from emosim.data.metrics import emotion_features
from emosim.errors import DataError
from emosim.io import atomic_write_json, atomic_write_text
from emosim.model.cached import train_cached
from emosim.progress import stage

__all__ = ["DemoConfig", "run_demo", "train_cached"]


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """What the demo runs.

    Attributes:
        out_dir: output folder (index.html goes there).
        data: None for the embedded synthetic data, else a folder of mocap files.
        quick: the ~1-minute version (one subject, short clips, small videos,
            trained PBs only in physics).
        seed: seed of every random step.
        cache: reuse trained networks from the cache ($EMOSIM_CACHE).
    """

    out_dir: Path = Path("renders/demo")
    data: Path | None = None
    quick: bool = False
    seed: int = 0
    cache: bool = True

    @property
    def seconds(self) -> float:
        """Length of synthetic and generated clips."""
        return 2.0 if self.quick else 4.0

    @property
    def sim_fps(self) -> float:
        """Frame rate at which generated clips are retargeted and tracked."""
        return 30.0 if self.quick else 60.0

    @property
    def cell_size(self) -> tuple[int, int]:
        """Grid video cell size (width, height)."""
        return (128, 96) if self.quick else (240, 180)


# ---------------------------------------------------------------- utilities
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return html.escape("" if v is None else str(v))


def _html_table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "<p>(no rows)</p>"
    keys = list(rows[0])
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(k))}</td>" for k in keys) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _md_table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>emosim demo</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
th {{ background: #f3f3f3; }} img, video {{ max-width: 100%; }} figure {{ margin: 1em 0; }}
figcaption {{ font-size: 0.85em; color: #555; }} .grid {{ display: flex; flex-wrap: wrap; gap: 1em; }}
.grid figure {{ flex: 1 1 300px; }} code {{ background: #f3f3f3; padding: 0 0.2em; }}
</style></head><body>
<h1>emosim demo</h1>
<p>Data: {data}. {mode} run, seed {seed}. Generated {when} in {seconds:.0f} s.
Pipeline: clip (T, 26, 3) &rarr; RNNPB &rarr; clip &rarr; retarget &rarr; reference qpos &rarr; physics (balance controller) &rarr; report / video.</p>
{sections}
<p id="media-status" data-state="pending">Checking that every image and video loads&hellip;</p>
<script>
// Marks the page with how many images and videos loaded; tests read data-state.
window.addEventListener("load", function () {{
  var imgs = Array.from(document.images), vids = Array.from(document.querySelectorAll("video"));
  var failed = imgs.filter(function (i) {{ return !(i.complete && i.naturalWidth > 0); }}).map(function (i) {{ return i.src; }});
  var pending = vids.length;
  function done() {{
    var el = document.getElementById("media-status");
    el.dataset.state = failed.length ? "failed" : "ok";
    el.dataset.failed = failed.join(" ");
    el.textContent = (imgs.length - failed.filter(function (f) {{ return !f.endsWith(".mp4"); }}).length) + " of " + imgs.length +
      " images and " + (vids.length - failed.filter(function (f) {{ return f.endsWith(".mp4"); }}).length) + " of " + vids.length + " videos loaded";
  }}
  if (!pending) {{ done(); return; }}
  vids.forEach(function (v) {{
    function settle(ok) {{ if (v.dataset.settled) return; v.dataset.settled = "1"; if (!ok) failed.push(v.currentSrc || v.src); if (--pending === 0) done(); }}
    if (v.readyState >= 1) {{ settle(v.videoWidth > 0); return; }}
    v.addEventListener("loadedmetadata", function () {{ settle(v.videoWidth > 0); }});
    v.addEventListener("error", function () {{ settle(false); }});
    v.load();
  }});
}});
</script>
</body></html>
"""


def _outcome(roll) -> str:
    """A rollout's outcome in a few words: completed, or what stopped it."""
    if roll.completed:
        return "completed"
    if roll.fell:
        return f"fell at {roll.time_to_fall_s:.1f} s"
    return roll.stop_reason


def _figure(src: str, caption: str, video: bool = False) -> str:
    media = (f'<video src="{html.escape(src)}" controls loop muted playsinline></video>' if video
             else f'<img src="{html.escape(src)}" alt="{html.escape(caption)}">')
    return f"<figure>{media}<figcaption>{html.escape(caption)}</figcaption></figure>"


# ------------------------------------------------------------------- stages
def _load_data(config: DemoConfig) -> tuple[list[Clip], list[Clip], list[Clip]]:
    """(train clips, held-out clips, kinect train+test clips) for the demo."""
    if config.data is None:
        from emosim.data.synth import synth_clip, synth_kinect_clip

        # One performer, as in the paper's personalised setting; unseen takes are the test.
        train_takes, test_takes = (0, 1), (2,) if config.quick else (2, 3)
        make = lambda takes: [synth_clip(e, b, subject="s2", take=k, seed=config.seed, duration_s=config.seconds)  # noqa: E731
                              for b in ("walk", "stand") for e in EMOTIONS for k in takes]
        train, test = make(train_takes), make(test_takes)
        kinect = [synth_kinect_clip(e, "stand", subject="s2", take=k, seed=config.seed, duration_s=config.seconds)
                  for e in EMOTIONS for k in train_takes + test_takes]
        return train, test, kinect
    from emosim.data.dataset import Dataset

    clips = [c for c in Dataset.from_dir(config.data, pattern="**/*") if c.emotion in EMOTIONS and c.behaviour in ("walk", "stand")
             and c.view == "full"]
    if not clips:
        raise DataError(f"{config.data}: no 26-joint clips labelled with one of {', '.join(EMOTIONS)} and stand/walk")
    train, test = [], []
    for key in sorted({(c.behaviour, c.emotion) for c in clips}):
        group = sorted((c for c in clips if (c.behaviour, c.emotion) == key), key=lambda c: c.take)
        if len(group) > 1:
            train += group[:-1]
            test.append(group[-1])
        else:
            train += group
    return train, test, []


def run_demo(config: DemoConfig = DemoConfig()) -> Path:
    """Run every stage; returns the path of index.html."""
    from retarget import RetargetConfig, retarget

    from emosim.evaluate import ReportConfig, evaluate_reference, report_markdown
    from emosim.model import generate, get_preset, pb_targets, recognize
    from emosim.model.case_studies import table_csv, table_markdown
    from emosim.model.recognize import distance_table
    from emosim.plots import plot_distance_table, plot_feature_bars, plot_pb_space, plot_skeleton_strip
    from emosim.render import GridCell, render_grid, render_video
    from emosim.sim import TrackConfig, model_and_spec

    start = time.time()
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    summary: dict[str, Any] = {"quick": config.quick, "seed": config.seed,
                               "data": str(config.data or "embedded synthetic")}
    sections: list[str] = []

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        t0 = time.time()
        result = fn()
        timings[name] = round(time.time() - t0, 2)
        return result

    n_stages = 8
    stage(f"1/{n_stages} data: " + ("synthesising emotional stand/walk clips" if config.data is None else f"loading {config.data}"))
    train_clips, test_clips, kinect = timed("data", lambda: _load_data(config))
    stage(f"    {len(train_clips)} training clips, {len(test_clips)} held-out clips")
    rows = []
    for c in train_clips + test_clips:
        rows.append({"behaviour": c.behaviour, "emotion": c.emotion, "take": c.take, "held_out": c in test_clips,
                     **{k: round(v, 3) for k, v in emotion_features(c).items()}})
    atomic_write_text(out / "data_features.md", _md_table(rows))
    firsts = [next(c for c in train_clips if c.behaviour == "walk" and c.emotion == e) for e in EMOTIONS
              if any(c.behaviour == "walk" and c.emotion == e for c in train_clips)]
    if firsts:
        plot_skeleton_strip(firsts, out / "source_walks.png")
        sections.append("<h2>1. Source motion</h2>" + _figure("source_walks.png", "Source walks, one row per emotion (the 26-point avatar)")
                        + "<p>Per-clip features: <a href=\"data_features.md\">data_features.md</a></p>")

    stage(f"2/{n_stages} learning mode: one RNNPB per behaviour (fast preset; cached)")
    preset = get_preset("fast")
    nets, train_info = {}, {}
    for behaviour in ("stand", "walk"):
        clips = [c for c in train_clips if c.behaviour == behaviour]
        if len({c.emotion for c in clips}) < 2:
            continue
        nets[behaviour], train_info[behaviour] = timed(f"train_{behaviour}", lambda: train_cached(
            clips, preset, use_cache=config.cache, name=f"demo_{behaviour}"))
        train_info[behaviour]["min_pb_distance"] = nets[behaviour].min_pb_distance()
    summary["training"] = train_info

    stage(f"3/{n_stages} recognition mode (Case 2: PB distances between trained and recognised emotions)")
    recog_sections = []
    if kinect:
        k_train = [c for c in kinect if c.take in (0, 1)]
        k_test = [c for c in kinect if c.take not in (0, 1)]
        upper, info = timed("train_upper", lambda: train_cached(k_train, preset, view="upper", use_cache=config.cache,
                                                                 name="demo_upper"))
        cases = [("upper-body stand (Kinect-like, 30 Hz)", upper, k_test, "table2")]
        summary["training"]["upper"] = info
    else:
        cases = [(f"{b} (held-out takes)", nets[b], [c for c in test_clips if c.behaviour == b], f"table2_{b}")
                 for b in nets if any(c.behaviour == b for c in test_clips)]
    summary["recognition"] = {}
    for title, net, clips, stem in cases:
        rec = timed(f"recognize_{stem}", lambda: recognize(net, clips))
        truth = [c.emotion for c in clips]
        names, table = distance_table(net, rec, truth)
        atomic_write_text(out / f"{stem}.csv", table_csv(names, table))
        atomic_write_text(out / f"{stem}.md", table_markdown(names, table, title))
        plot_distance_table(names, table, out / f"{stem}.png", title)
        plot_pb_space(net, out / f"{stem}_pb_space.png", rec.pb, rec.labels)
        acc = rec.accuracy(truth)
        summary["recognition"][stem] = {"title": title, "accuracy": acc, "iterations_mean": float(rec.iterations.mean()),
                                        "labels": rec.labels, "truth": truth}
        recog_sections.append(f"<h3>{html.escape(title)}: accuracy {acc:.0%} over {len(clips)} unseen clips, "
                              f"{rec.iterations.mean():.0f} iterations on average</h3>"
                              + '<div class="grid">' + _figure(f"{stem}.png", "Table 2: PB distance, rows trained, columns recognised")
                              + _figure(f"{stem}_pb_space.png", "PB space: o trained, x midpoints, ^ recognised") + "</div>"
                              + f'<p><a href="{stem}.csv">{stem}.csv</a> · <a href="{stem}.md">{stem}.md</a></p>')
    sections.append("<h2>2. Recognition (Case 2)</h2>" + "".join(recog_sections))

    stage(f"4/{n_stages} generation mode: every trained PB and the midpoints")
    generated: dict[tuple[str, str], tuple[Clip, np.ndarray]] = {}
    for behaviour, net in nets.items():
        targets = pb_targets(net, "trained") + pb_targets(net, "midpoints")
        for name, pb in targets:
            clip = generate(net, pb, config.seconds, out_fps=config.sim_fps)
            clip = clip.replace(source=f"rnnpb {behaviour} {name} pb=({pb[0]:.3f}, {pb[1]:.3f})")
            clip.save(out / "generated" / f"{behaviour}_{name}.npz")
            generated[(behaviour, name)] = (clip, pb)
    gen_rows = []
    for (behaviour, name), (clip, pb) in generated.items():
        gen_rows.append({"behaviour": behaviour, "pb_point": name, "pb": f"({pb[0]:.2f}, {pb[1]:.2f})",
                         **{k: round(v, 3) for k, v in emotion_features(clip).items()}})
    atomic_write_text(out / "generated_features.md", _md_table(gen_rows))
    sections.append("<h2>3. Generation</h2><p>Features of every generated clip (trained PBs and midpoints):</p>"
                    + _html_table(gen_rows))

    stage(f"5/{n_stages} retarget + track (balance, pd, assist) + plausibility report")
    in_physics = [(k, v) for k, v in generated.items() if "+" not in k[1] or not config.quick]
    refs, reports, rollouts = {}, [], {}
    rcfg = RetargetConfig.fast() if config.quick else RetargetConfig()
    # Whole rollouts (not stopped at a fall), so the videos show what happened.
    report_config = ReportConfig(modes=("balance", "pd") if config.quick else ("balance", "pd", "assist"),
                                 self_collision=not config.quick, track=TrackConfig(stop_on_fall=False))
    t0 = time.time()
    for (behaviour, name), (clip, pb) in in_physics:
        ref = retarget(clip, config=rcfg)
        refs[(behaviour, name)] = ref
        rollouts[(behaviour, name)] = {}
        reports.append(evaluate_reference(ref, report_config, name=f"{behaviour} {name}", rollouts=rollouts[(behaviour, name)]))
    sources = {}
    for behaviour in ("walk",) if config.quick else tuple(nets):
        for e in EMOTIONS:
            src = next((c for c in train_clips if c.behaviour == behaviour and c.emotion == e), None)
            if src is None:
                continue
            src = src.resample(config.sim_fps) if src.fps > config.sim_fps else src
            ref = retarget(src, config=rcfg)
            sources[(behaviour, e)] = ref
            rollouts[("source", behaviour, e)] = {}
            reports.append(evaluate_reference(ref, report_config, name=f"{behaviour} {e} (source)",
                                              rollouts=rollouts[("source", behaviour, e)]))
    timings["physics"] = round(time.time() - t0, 2)
    atomic_write_json(out / "plausibility.json", reports)
    atomic_write_text(out / "plausibility.md", report_markdown(reports))
    bars = {}
    for r in reports:
        if r["name"].split(" ", 1)[1] in EMOTIONS and r["name"].startswith("walk"):
            bars[r["name"].split(" ")[1]] = {
                "balance root-relative MPJPE (mm)": r["balance"]["mpjpe_root_relative_mm"],
                "required residual (BW)": r["reference"]["required_residual_bw_mean"],
                "pd time to fall (s)": r["pd"]["time_to_fall_s"] if r["pd"]["fell"] else r["duration_s"],
                "foot skate (cm/s)": r["reference"]["foot_skate_cm_s_mean"],
            }
    if bars:
        plot_feature_bars(bars, out / "plausibility_walk.png", title="generated walks: plausibility per emotion")
    key_rows = [{"motion": r["name"], "balance": r["balance"]["stop_reason"],
                 "balance_mpjpe_mm": r["balance"]["mpjpe_mm"],
                 "balance_root_rel_mm": r["balance"]["mpjpe_root_relative_mm"],
                 "required_residual_bw": r["reference"]["required_residual_bw_mean"],
                 "pd": r["pd"]["stop_reason"],
                 "assist": r["assist"]["stop_reason"] if "assist" in r else None,
                 "assist_force_bw": r["assist"]["external_force_bw_mean"] if "assist" in r else None,
                 "ref_root_residual_bw": r["reference"]["root_residual_force_bw_mean"],
                 "ref_foot_skate_cm_s": r["reference"]["foot_skate_cm_s_mean"],
                 "ref_penetration_mm_max": r["reference"]["penetration_mm_max"],
                 "ref_joint_limit_frac": r["reference"]["joint_limit_violation_frac"]} for r in reports]
    sections.append("<h2>4. Physical plausibility</h2><p>Generated motions (RNNPB) and their source mocap side by side. "
                    "<em>balance</em>: the humanoid executes the motion on its own actuators (inverse-dynamics balance "
                    "controller, no force on the body); <em>completed</em> means it reached the end without falling and "
                    "kept the root-relative error under 100 mm over every second. <em>required residual</em>: the outside "
                    "force the reference itself needs, by the contact QP. Full report: "
                    "<a href=\"plausibility.md\">plausibility.md</a>, <a href=\"plausibility.json\">plausibility.json</a>.</p>"
                    + (_figure("plausibility_walk.png", "Generated walks, per emotion") if bars else "")
                    + _html_table(key_rows))
    if "walk" in nets:  # issue 13: the contact path on / off beside each other, and a foot-trace plot
        from emosim.demo_contacts import contact_section

        sections.append(timed("contact_path", lambda: contact_section(
            out, nets["walk"], config.seconds, config.sim_fps, reports,
            {n: c for (b, n), (c, _) in generated.items() if b == "walk"}, train_clips, rcfg, _html_table, _figure)))

    stage(f"6/{n_stages} videos: grid (rows emotions, columns stand / walk) and single clips, in physics")
    videos = []

    def cell(key):  # the balance controller's rollout of a reference
        ref, roll = refs.get(key), rollouts.get(key, {}).get("balance")
        if ref is None or roll is None:
            return None
        return GridCell(ref.model(), roll.qpos, ref.fps, label=f"{key[1]} {key[0]} | {_outcome(roll)}",
                        skeleton=ref.target_positions_m[:roll.n_frames])

    rows_gen = [[cell((b, e)) for b in ("stand", "walk")] for e in EMOTIONS]
    if any(c for r in rows_gen for c in r):
        timed("video_grid", lambda: render_grid(out / "grid_trained.mp4", rows_gen, cell_size=config.cell_size,
                                                               shadows=not config.quick))
        videos.append(("grid_trained.mp4", "Generated from each trained PB, executed in physics by the balance controller: "
                                           "rows emotions, columns stand / walk (skeleton ghost beside, outcome in the label)"))
    if not config.quick:
        mids = [k for k in refs if "+" in k[1] and k[0] == "walk"]
        if mids:
            rows_mid = [[cell(k)] for k in mids]
            timed("video_midpoints", lambda: render_grid(out / "grid_midpoints_walk.mp4", rows_mid, cell_size=config.cell_size))
            videos.append(("grid_midpoints_walk.mp4", "Walks generated from the ten PB midpoints ('interval' emotions), in physics"))
    size = (320, 240) if config.quick else (640, 480)

    def single(stem: str, ref, roll, caption: str, note: str) -> None:
        model, _ = model_and_spec(ref)
        roll.save(out / f"{stem}_rollout.npz")  # what the video shows, frame by frame
        timed(f"video_{stem}", lambda: render_video(out / f"{stem}.mp4", model, roll.qpos, fps=ref.fps, width=size[0],
                                                    height=size[1], skeleton=ref.target_positions_m[:roll.n_frames],
                                                    ghost_offset_m=(0.0, -0.9, 0.0),
                                                    captions=f"{caption} | balance: {_outcome(roll)}", shadows=not config.quick))
        videos.append((f"{stem}.mp4", f"{note} executed in physics by the balance controller ({_outcome(roll)}), "
                                      "skeleton ghost beside"))

    for e in EMOTIONS[:1] if config.quick else EMOTIONS:
        ref, roll = refs.get(("walk", e)), rollouts.get(("walk", e), {}).get("balance")
        if ref is not None and roll is not None:
            clip, pb = generated[("walk", e)]
            single(f"walk_{e}_balance", ref, roll, f"{e} walk | PB ({pb[0]:.2f}, {pb[1]:.2f})", f"Generated {e} walk")
    # The mocap the network learned from, in the same physics: what a physically sound walk looks like.
    e = EMOTIONS[0]
    ref, roll = sources.get(("walk", e)), rollouts.get(("source", "walk", e), {}).get("balance")
    if ref is not None and roll is not None:
        single(f"source_walk_{e}_balance", ref, roll, f"{e} walk | source clip", f"Source {e} walk (training clip)")
    sections.append("<h2>5. Videos</h2>" + "".join(_figure(src, cap, video=True) for src, cap in videos))

    stage(f"7/{n_stages} summary")
    summary["timings_s"] = timings
    summary["videos"] = [v[0] for v in videos]
    atomic_write_json(out / "summary.json", summary)
    atomic_write_json(out / "config.json", {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(config).items()})
    sections.append("<h2>Timings</h2>" + _html_table([{"stage": k, "seconds": v} for k, v in timings.items()]))

    stage(f"8/{n_stages} report page")
    page = _PAGE.format(data=html.escape(summary["data"]), mode="Quick" if config.quick else "Full", seed=config.seed,
                        when=time.strftime("%Y-%m-%d %H:%M:%S"), seconds=time.time() - start, sections="\n".join(sections))
    index = out / "index.html"
    atomic_write_text(index, page)
    stage(f"done in {time.time() - start:.0f} s: {index}")
    return index
