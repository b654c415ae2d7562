"""`emosim demo --quick` end to end (a smoke-sized run: two emotions, 1 s clips, a short training), its cached
rerun, and its report page in headless Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess

import pytest

from emosim.demo import DemoConfig, run_demo, train_cached
from emosim.render import video_info

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


#: The quick demo at smoke size: every stage and every kind of file, on two emotions.
SMOKE = dict(quick=True, emotions=("joy", "sadness"), clip_seconds=1.0,
             preset_changes=(("epochs", 30), ("max_iterations", 20)), workers=2)


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    old = os.environ.get("EMOSIM_CACHE")
    os.environ["EMOSIM_CACHE"] = str(root / "cache")
    try:
        return run_demo(DemoConfig(out_dir=root / "demo", **SMOKE))
    finally:
        if old is None:
            os.environ.pop("EMOSIM_CACHE", None)
        else:
            os.environ["EMOSIM_CACHE"] = old


@pytest.mark.slow
def test_quick_demo_writes_every_referenced_file(quick_demo):
    page = quick_demo.read_text()
    refs = re.findall(r'(?:src|href)="([^"#:]+)"', page)
    assert any(r.endswith(".mp4") for r in refs) and any(r.endswith(".png") for r in refs)
    for ref in refs:
        assert (quick_demo.parent / ref).is_file(), ref
    summary = json.loads((quick_demo.parent / "summary.json").read_text())
    rec = summary["recognition"]["table2"]
    assert rec["truth"] == ["joy", "sadness"] and set(rec["labels"]) <= {"joy", "sadness"}
    assert f"accuracy {rec['accuracy']:.0%} over 2 unseen clips" in page
    # Every stage is timed, wall and CPU, and the page's table shows the same stages.
    stages = [t["stage"] for t in summary["stage_times"]]
    assert stages == ["data", "training", "recognition", "generation", "physics", "videos"]
    assert all(t["wall_s"] >= 0 and t["cpu_s"] >= 0 for t in summary["stage_times"])
    assert all(f"<td>{s}</td>" in page for s in stages)
    # The demo searches by default, and its physics table says how many candidates each motion took.
    assert "<th>balance_search_candidates</th>" in page and "correction search" in page
    for name in summary["videos"]:
        info = video_info(quick_demo.parent / name)
        assert info["frames"] > 10 and info["width"] > 0
    report = json.loads((quick_demo.parent / "plausibility.json").read_text())
    assert [r["name"] for r in report] == ["stand joy", "stand sadness", "walk joy", "walk sadness",
                                           "walk joy (source)", "walk sadness (source)"]
    assert {"reference", "balance", "pd"} <= set(report[0])
    # The page's plausibility table shows the report's numbers.
    for r in report:
        assert f"<td>{r['name']}</td><td>{r['balance']['stop_reason']}</td><td>{r['balance']['mpjpe_mm']:.3g}</td>" in page
    contact = json.loads((quick_demo.parent / "contact_path.json").read_text())
    assert [row["walk"] for row in contact] == ["joy", "sadness"]
    assert contact[0]["skate_cm_s (on)"] == pytest.approx(report[2]["reference"]["foot_skate_cm_s_mean"])


@pytest.mark.slow
def test_cached_rerun_reuses_physics_and_videos(quick_demo, tmp_path, monkeypatch):
    """A second run on the same cache reads the physics and the videos back instead of recomputing them:
    the report (wall times included, which a new rollout would change) and the video bytes are the same."""
    monkeypatch.setenv("EMOSIM_CACHE", str(quick_demo.parent.parent / "cache"))  # the fixture's cache
    again = run_demo(DemoConfig(out_dir=tmp_path / "again", **SMOKE))
    first, second = quick_demo.parent, again.parent
    assert (second / "plausibility.json").read_text() == (first / "plausibility.json").read_text()
    summary = json.loads((first / "summary.json").read_text())
    for name in summary["videos"]:
        assert (second / name).read_bytes() == (first / name).read_bytes(), name
    assert all(t["cached"] for t in json.loads((second / "summary.json").read_text())["training"].values())


@pytest.mark.slow
def test_demo_videos_show_the_balance_rollouts_they_saved(quick_demo):
    """Every single-clip video is physics (balance) and decodes to the frames of the rollout saved
    beside it; the source walk, a physically sound motion, stays up in it: the pelvis within 10 cm
    of the reference's all along, with no outside force."""
    import imageio.v3 as iio
    import numpy as np

    from emosim.sim import Rollout

    videos = sorted(quick_demo.parent.glob("*_balance.mp4"))
    assert {v.name for v in videos} == {"walk_joy_balance.mp4", "source_walk_joy_balance.mp4"}
    for video in videos:
        roll = Rollout.load(video.with_name(video.stem + "_rollout.npz"))
        assert roll.mode == "balance" and roll.n_frames > 10
        assert roll.external_force_bw().max() == 0.0
        frames = iio.imread(video)  # decoded, (N, H, W, 3)
        expected = int(np.floor(roll.duration_s * 30.0 + 1e-9)) + 1
        assert abs(frames.shape[0] - expected) <= 1, (frames.shape, expected)
        # Every frame shows the humanoid: the body's skin colour covers part of each frame.
        r, g, b = (frames[..., k].astype(int) for k in range(3))
        skin = (r > 120) & (r > b + 40) & (g > b)
        assert (skin.reshape(frames.shape[0], -1).mean(axis=1) > 0.002).all()
    source = Rollout.load(quick_demo.parent / "source_walk_joy_balance_rollout.npz")
    assert source.completed, source.stop_reason
    assert np.abs(source.qpos[:, 2] - source.qpos_ref[:, 2]).max() < 0.10


@pytest.mark.slow
def test_report_page_loads_in_headless_chromium(quick_demo, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        # CI must not pass without the page check: .ci/run installs chromium.
        assert not os.environ.get("CI"), "chromium is missing in CI; .ci/run should have installed it"
        pytest.skip("Debian's chromium is not installed here (apt-get install chromium; .ci/run does)")
    res = subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          "--virtual-time-budget=20000", "--dump-dom", quick_demo.resolve().as_uri()],
                         capture_output=True, text=True, timeout=180)
    status = re.search(r'<p id="media-status" data-state="(\w+)" data-failed="([^"]*)">([^<]*)</p>', res.stdout)
    assert status, res.stdout[-2000:] + res.stderr[-2000:]
    assert status.group(1) == "ok", f"not loaded: {status.group(2)} ({status.group(3)})"


def test_demo_config_rejects_bad_values(tmp_path):
    from emosim.errors import ConfigError

    with pytest.raises(ConfigError, match="happy"):
        DemoConfig(emotions=("joy", "happy"))
    with pytest.raises(ConfigError, match="at least two"):
        DemoConfig(emotions=("joy",))
    with pytest.raises(ConfigError, match="workers 0"):
        DemoConfig(workers=0)
    with pytest.raises(ConfigError, match="unknown demo video_quality 'pretty'; expected one of fast, full"):
        DemoConfig(video_quality="pretty")
    assert DemoConfig().render_quality.shadows is False and DemoConfig(video_quality="full").render_quality.shadows
    assert DemoConfig(quick=True).video_size == (320, 240) and DemoConfig().cell_size == (240, 180)


def test_train_cached_reuses_the_checkpoint(tmp_path, monkeypatch):
    from emosim.model import get_preset
    from emosim.data.synth import synth_clip

    monkeypatch.setenv("EMOSIM_CACHE", str(tmp_path))
    clips = [synth_clip(e, "stand", duration_s=0.5, fps=30.0) for e in ("joy", "sadness")]
    preset = get_preset("fast").with_(epochs=3, hidden=8)
    first, info1 = train_cached(clips, preset, name="t")
    second, info2 = train_cached(clips, preset, name="t")
    assert not info1["cached"] and info2["cached"] and info1["checkpoint"] == info2["checkpoint"]
    assert (first.pb == second.pb).all()
    from emosim.model import pb_points

    kinds = [(t.name, t.kind) for t in pb_points(first, "trained") + pb_points(first, "midpoints")
             + pb_points(first, "0.3,0.6")]
    assert kinds == [("joy", "trained"), ("sadness", "trained"), ("joy+sadness", "midpoint"),
                     ("pb_0.30_0.60", "mixture")]
    _, info3 = train_cached(clips[:1] + [synth_clip("fear", "stand", duration_s=0.5, fps=30.0)], preset, name="t")
    assert not info3["cached"], "other data, other cache entry"


def test_demo_networks_train_the_same_on_one_thread_as_on_two():
    """The demo trains on one torch thread per process (a fifth of the CPU); that must not change the
    network: the demo's layer sizes on short clips give the same weights bit for bit on one and two threads."""
    import torch

    from emosim.data.synth import synth_clip
    from emosim.model import get_preset
    from emosim.model.train import train

    clips = [synth_clip(e, "walk", duration_s=1.0, fps=30.0) for e in ("joy", "sadness")]
    preset = get_preset("fast").with_(epochs=4)
    threads = torch.get_num_threads()
    weights = []
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            weights.append(train(clips, preset).model.net.state_dict())
    finally:
        torch.set_num_threads(threads)
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])


def _fail(_):
    raise ValueError("the first job fails")


def _mark(path):
    import time
    from pathlib import Path

    time.sleep(0.3)
    Path(path).write_text("ran")
    return path


@pytest.mark.slow
def test_worker_pool_drops_queued_jobs_when_the_run_stops(tmp_path):
    """A run that stops on an error does not wait for the jobs still queued in the pool (the source clips'
    physics is queued while the networks train): close() cancels those not started."""
    from emosim.demo import _Pool

    pool = _Pool(2)
    try:
        failing = pool.submit(_fail, None)
        queued = [pool.submit(_mark, str(tmp_path / f"job{i}")) for i in range(20)]
        with pytest.raises(ValueError, match="first job fails"):
            failing.result()
    finally:
        pool.close()
    ran = len(list(tmp_path.glob("job*")))
    assert ran < len(queued), f"all {ran} queued jobs ran before the pool closed"
    assert pool.worker_cpu_s == 0.0, "no result was taken, so no CPU was counted"
