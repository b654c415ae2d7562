"""Foot locking: planted feet stay put at the floor, bones stay exact, the body follows its stance feet."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.constants import FOOT_INDICES, JOINT_INDEX
from emosim.contact import skate_mps
from emosim.data.metrics import stance_contacts
from emosim.data.skeleton import bone_lengths
from emosim.data.synth import synth_clip
from emosim.errors import ConfigError, ShapeError
from emosim.model.footlock import FootLockConfig, lock_feet, stance_flags, swing_overshoot_m

FEET = list(FOOT_INDICES)
FLOOR = np.array([0.07525, 0.0, 0.07525, 0.0])  # the synthetic skeleton's ankle and ball heights when flat


@pytest.fixture(scope="module")
def walk():
    return synth_clip("joy", "walk", duration_s=3.0, fps=30.0)


def _wobble(clip, amp_m=0.04):
    """The whole body shaken horizontally: every planted foot slides with it."""
    t = np.arange(clip.n_frames) / clip.fps
    shift = np.stack([amp_m * np.sin(2 * np.pi * 1.7 * t), 0.5 * amp_m * np.sin(2 * np.pi * 2.3 * t), 0 * t], 1)
    return clip.positions + shift[:, None, :]


def test_planted_points_stay_put_on_the_floor_with_exact_bones(walk):
    labels = stance_contacts(walk)
    sliding = _wobble(walk)
    lengths = bone_lengths(walk.positions)[0]
    assert skate_mps(sliding[:, FEET], labels, walk.fps) > 0.05
    pos, flags = lock_feet(sliding, labels.astype(float), walk.fps, lengths, FLOOR)
    assert np.array_equal(flags, labels)
    assert skate_mps(pos[:, FEET], flags, walk.fps) < 1e-9
    for p in range(4):  # in stance exactly at the floor, and never below it
        assert np.allclose(pos[flags[:, p], FEET[p], 2], FLOOR[p], atol=1e-9) or FLOOR[p] > 0
        assert pos[:, FEET[p], 2].min() >= FLOOR[p] - 1e-9
    assert np.allclose(bone_lengths(pos), lengths[None], atol=1e-9)


def test_the_body_follows_its_stance_feet(walk):
    """A body gliding 0.3 m/s faster than its feet push it is brought back onto them; without
    the root following, only the legs change."""
    t = np.arange(walk.n_frames) / walk.fps
    drifted = walk.positions + np.stack([0.3 * t, 0 * t, 0 * t], 1)[:, None, :]
    labels = stance_contacts(walk).astype(float)
    lengths = bone_lengths(walk.positions)[0]
    pelvis = JOINT_INDEX["Pelvis"]
    travel = lambda p: p[-16, pelvis, 0] - p[15, pelvis, 0]  # noqa: E731 (the middle two seconds)
    followed, _ = lock_feet(drifted, labels, walk.fps, lengths, FLOOR)
    assert abs(travel(followed) - travel(walk.positions)) < 0.1 < abs(travel(drifted) - travel(walk.positions))
    kept, _ = lock_feet(drifted, labels, walk.fps, lengths, FLOOR, FootLockConfig(root_follow=False))
    assert np.allclose(kept[:, pelvis, :2], drifted[:, pelvis, :2])


def test_the_root_speed_cap_keeps_the_body_no_faster_than_the_network_walks(walk):
    """A body gliding 0.3 m/s slower than its feet push it (its stance feet slide backwards): followed, it
    travels as far as the feet push it; with `root_speed_cap` no further than the network's own root, and a
    body faster than its feet is still brought back onto them."""
    t = np.arange(walk.n_frames) / walk.fps
    labels = stance_contacts(walk).astype(float)
    lengths = bone_lengths(walk.positions)[0]
    pelvis = JOINT_INDEX["Pelvis"]
    travel = lambda p: p[-16, pelvis, 0] - p[15, pelvis, 0]  # noqa: E731 (the middle two seconds)
    slow = walk.positions - np.stack([0.3 * t, 0 * t, 0 * t], 1)[:, None, :]
    assert travel(slow) < travel(walk.positions) - 0.5
    followed, _ = lock_feet(slow, labels, walk.fps, lengths, FLOOR, FootLockConfig(root_speed_cap=None))
    assert abs(travel(followed) - travel(walk.positions)) < 0.1
    assert FootLockConfig().root_speed_cap == 0.3  # the default: capped, at the network's speed or 0.3 m/s
    for cap in (0.0, 0.3):
        capped, _ = lock_feet(slow, labels, walk.fps, lengths, FLOOR, FootLockConfig(root_speed_cap=cap))
        assert travel(capped) <= travel(slow) + 0.02
        assert np.allclose(bone_lengths(capped), lengths[None], atol=1e-9)
    fast = walk.positions + np.stack([0.3 * t, 0 * t, 0 * t], 1)[:, None, :]
    capped, _ = lock_feet(fast, labels, walk.fps, lengths, FLOOR)
    assert abs(travel(capped) - travel(walk.positions)) < 0.1
    # a body slower than the floor speed (a stand's sway) follows its feet as without the cap
    crawl = walk.positions * np.array([0.1, 1.0, 1.0]) - np.stack([0.1 * t, 0 * t, 0 * t], 1)[:, None, :]
    free, _ = lock_feet(crawl, labels, walk.fps, lengths, FLOOR, FootLockConfig(root_speed_cap=None))
    capped, _ = lock_feet(crawl, labels, walk.fps, lengths, FLOOR, FootLockConfig(root_speed_cap=0.3))
    assert np.allclose(capped, free)


def test_a_stand_in_stance_throughout_keeps_both_feet_planted():
    stand = synth_clip("anger", "stand", duration_s=2.0, fps=30.0)
    pos, flags = lock_feet(_wobble(stand, 0.02), np.ones((stand.n_frames, 4)), stand.fps,
                           bone_lengths(stand.positions)[0], FLOOR)
    assert flags.all()
    assert np.ptp(pos[:, FEET], axis=0).max() < 1e-9


def test_stance_flags_fill_short_gaps_and_drop_short_runs():
    col = np.array([0.9] * 5 + [0.4] + [0.9] * 5 + [0.2] * 10 + [0.9] + [0.1] * 5 + [0.6] * 4)
    flags = stance_flags(np.repeat(col[:, None], 4, axis=1), fps=30.0)[:, 0]
    assert flags[:11].all()  # a one-frame dip is no step
    assert not flags[11:27].any()  # a one-frame run is flicker
    assert flags[27:].all()  # 4 frames = 0.13 s is a stance
    assert not stance_flags(np.repeat(col[:, None], 4, axis=1), 30.0, FootLockConfig(threshold=0.95)).any()


def test_stance_flags_bridge_short_flights_and_the_clip_edges():
    """A walk has no flight: a hand-over where every channel dips under the threshold keeps the
    points that were down; so do the frames before the first stance and after the last."""
    T = 30
    v = np.zeros((T, 4))
    v[6:14, 0] = v[6:16, 1] = 0.9  # right heel, right ball
    v[17:25, 2] = v[17:27, 3] = 0.9  # left foot lands one frame after the right ball lifts
    flags = stance_flags(v, fps=30.0)
    assert flags.any(axis=1).all()  # no frame without a point down
    assert flags[16, 1] and not flags[16, 0] and not flags[16, 2:].any()  # the gap: the right ball kept
    assert flags[:6, :2].all() and not flags[:6, 2:].any()  # before the first stance: its points
    assert flags[27:, 3].all() and not flags[27:, :3].any()  # after the last: its points (the left ball)
    off = stance_flags(v, 30.0, FootLockConfig(bridge_s=0.0))
    assert not off[16].any() and not off[:6].any() and not off[27:].any()
    wide = v.copy()
    wide[17:20] = 0.0  # a 4-frame (0.13 s) flight in the middle is longer than bridge_s: left alone
    assert not stance_flags(wide, 30.0)[16:20].any()


def test_lift_off_rises_at_an_angle(walk):
    """Released, a ball rises at least as far as it moves (clearance 2 on its target; the rigid foot
    gives some of it back), where without clearance it skims the floor."""
    labels = stance_contacts(walk)
    lengths = bone_lengths(walk.positions)[0]

    def rise_over_move(clearance):
        pos, flags = lock_feet(_wobble(walk), labels.astype(float), walk.fps, lengths, FLOOR,
                               FootLockConfig(clearance=clearance))
        out = []
        for p in (1, 3):  # the balls
            for e in np.flatnonzero(flags[:-1, p] & ~flags[1:, p]) + 1:  # first frame after a stance
                moved = np.linalg.norm(pos[e, FEET[p], :2] - pos[e - 1, FEET[p], :2])
                out.append((pos[e, FEET[p], 2] - FLOOR[p]) / moved)
        return np.array(out)

    with_clearance = rise_over_move(2.0)
    assert len(with_clearance) >= 4 and (with_clearance >= 1.0).all()
    assert (rise_over_move(0.0) < 1.0).any()


def test_a_released_foot_never_rises_above_its_free_swing(walk):
    """Lift-off leaves the floor at an angle but no higher than the free motion swings: the lock released
    on time, and released late (the network's channels hold a foot down after it has left, 0.07 s here),
    puts no contact point more than 1 cm over its own free swing peak. Before the cone was capped at the
    free point, the released ball's target rose twice its catching-up distance above the floor, the near-
    vertical foot carried the ankle with it, and this walk's heels rose 4-5 cm (on time) and 17-18 cm
    (late) over their swing peaks."""
    from emosim.contact import true_runs

    labels = stance_contacts(walk)
    lengths = bone_lengths(walk.positions)[0]
    late = labels.copy()
    for p in range(4):
        for s, e in true_runs(labels[:, p]):
            late[s:e + 2, p] = True
    for values in (labels, late):
        pos, flags = lock_feet(walk.positions, values.astype(float), walk.fps, lengths, FLOOR)
        assert (~flags).any(axis=0).all()  # every point has a swing
        assert swing_overshoot_m(pos, walk.positions, flags, FLOOR) < 0.01
    flick = pos.copy()  # the measure sees a flick: 5 cm for one frame, mid-swing of the right heel
    s, e = true_runs(~flags[:, 0])[1]
    flick[(s + e) // 2, FEET[0], 2] = walk.positions[s:e, FEET[0], 2].max() + 0.05
    assert swing_overshoot_m(flick, walk.positions, flags) == pytest.approx(0.05)


def test_a_foot_lands_no_higher_than_its_own_swing(walk):
    """A foot that the network barely lifts (its swing after the ball leaves squashed to a fifth, the heel
    2 cm over its floor) and that lands well short of its lock (the landed foot slides 40 cm over its
    stance, so the lock, the run's mean, lies 20 cm past the landing; the root left alone) is carried to the
    lock no higher than its own swing's peak: the touch-down cone stops there (`FootLockConfig.landing_min_m`).
    Left whole, the cone lifted the target twice its distance from the lock above the floor and the heel
    rose 6.7 cm over its swing (the generated midpoints' 17-19 cm: synthetic seed 3 joy+sadness, Bandai
    seed 0 sadness+fear)."""
    from emosim.constants import JOINT_INDEX as J
    from emosim.contact import true_runs

    labels = stance_contacts(walk)
    lengths = bone_lengths(walk.positions)[0]
    pos = walk.positions.copy()
    s = true_runs(~labels[:, 1])[1][0]  # the right ball's lift-off
    hs, he = true_runs(labels[:, 0])[1]  # the right heel's next stance
    for p in (0, 1):
        pos[s:hs, FEET[p], 2] = FLOOR[p] + 0.2 * np.maximum(pos[s:hs, FEET[p], 2] - FLOOR[p], 0.0)
    fwd = _unit2(pos[he, J["Pelvis"], :2] - pos[hs, J["Pelvis"], :2])
    for j in ("RightFoot", "RightToe"):  # the landed foot slides forward 40 cm, and stays ahead after
        pos[hs:he, J[j], :2] += np.linspace(0.0, 0.4, he - hs)[:, None] * fwd
        pos[he:, J[j], :2] += 0.4 * fwd
    over = {}
    for landing in (0.0, None):
        locked, flags = lock_feet(pos, labels.astype(float), walk.fps, lengths, FLOOR,
                                  FootLockConfig(landing_min_m=landing, root_follow=False))
        assert np.allclose(bone_lengths(locked), lengths[None], atol=1e-9)
        over[landing] = swing_overshoot_m(locked, pos, flags, FLOOR)
    assert FootLockConfig().landing_min_m == 0.0
    assert over[0.0] < 0.005
    assert over[None] > 0.05  # the whole cone: the heel lifted well over its swing


def _unit2(v):
    return v / np.linalg.norm(v)


def test_a_free_leg_is_never_stretched_straight_and_a_planted_one_is_left_alone():
    """swing_reach pulls a free ankle towards its hip (the synthetic generator's pull_in) so the leg stays
    below that fraction of its length; the planted foot and every bone are as without it."""
    from emosim.constants import BONES

    stand = synth_clip("joy", "stand", duration_s=2.0, fps=30.0)
    lengths = bone_lengths(stand.positions)[0]
    J = JOINT_INDEX
    leg = sum(lengths[BONES.index((J[a], J[b]))] for a, b in (("RightUpperLeg", "RightLowerLeg"), ("RightLowerLeg", "RightFoot")))
    values = np.zeros((stand.n_frames, 4))
    values[:, 2:] = 1.0  # the left foot planted throughout, the right one never down
    reach, pos = {}, {}
    for swing_reach in (0.0, 0.95):
        pos[swing_reach], flags = lock_feet(stand.positions, values, stand.fps, lengths, FLOOR,
                                            FootLockConfig(swing_reach=swing_reach))
        assert not flags[:, :2].any() and flags[:, 2:].all()
        assert np.allclose(bone_lengths(pos[swing_reach]), lengths[None], atol=1e-9)
        reach[swing_reach] = np.linalg.norm(pos[swing_reach][:, J["RightFoot"]] - pos[swing_reach][:, J["RightUpperLeg"]],
                                            axis=1) / leg
    assert reach[0.0].max() > 0.95 > reach[0.95].max()  # this stand's free leg hangs nearly straight without it
    left = [J["LeftLowerLeg"], J["LeftFoot"], J["LeftToe"]]
    assert np.allclose(pos[0.95][:, left], pos[0.0][:, left], atol=1e-12)
    with pytest.raises(ConfigError, match="swing_reach"):
        FootLockConfig(swing_reach=1.5)


def test_errors_name_the_problem(walk):
    lengths = bone_lengths(walk.positions)[0]
    with pytest.raises(ShapeError, match="contact values"):
        lock_feet(walk.positions, np.ones((3, 4)), walk.fps, lengths, FLOOR)
    with pytest.raises(ConfigError, match="threshold"):
        FootLockConfig(threshold=1.5)
    with pytest.raises(ConfigError, match="landing_min_m=-0.01"):
        FootLockConfig(landing_min_m=-0.01)


@pytest.fixture(scope="module")
def net():
    from emosim.model.config import fast
    from emosim.model.train import train

    torch.manual_seed(0)
    clips = [synth_clip(e, "walk", duration_s=2.0, fps=30.0) for e in ("joy", "sadness")]
    return train(clips, fast().with_(hidden=16, epochs=40, alpha_start=5, alpha_ramp=20, interval_prior=0.0)).model


def test_generation_locks_to_the_network_s_channels(net):
    from emosim.model.generate import generate

    assert net.encoder.contacts
    clip = generate(net, net.pb[0], 2.0, out_fps=60.0)
    assert clip.contacts is not None and clip.contacts.shape == (clip.n_frames, 4) and clip.fps == 60.0
    assert skate_mps(clip.positions[:, FEET], clip.contacts, clip.fps) < 1e-9
    assert np.allclose(bone_lengths(clip.positions), net.bone_lengths_m[None], atol=1e-9)
    assert (clip.positions[:, FEET, 2] >= net.encoder.contact_floor_m - 1e-9).all()
    off = generate(net, net.pb[0], 2.0, out_fps=60.0, foot_lock=False)  # the path without contacts
    assert off.contacts is None and not np.allclose(off.positions, clip.positions)


def test_generation_can_leave_out_its_start_transient(net):
    """warmup_s: the clip is the tail of a longer one (the same motion, contacts and heights), turned and
    moved to start at the origin facing +X, as long as asked."""
    from emosim.data.skeleton import heading_vectors
    from emosim.model.generate import generate

    whole = generate(net, net.pb[1], 1.5, out_fps=60.0)
    clip = generate(net, net.pb[1], 1.0, out_fps=60.0, warmup_s=0.5)
    tail = whole.frames(30)
    assert clip.n_frames == generate(net, net.pb[1], 1.0, out_fps=60.0).n_frames == tail.n_frames
    assert np.array_equal(clip.contacts, tail.contacts)
    assert np.allclose(clip.positions[..., 2], tail.positions[..., 2])
    assert np.allclose(clip.positions[0, JOINT_INDEX["Pelvis"], :2], 0.0, atol=1e-12)
    assert np.allclose(heading_vectors(clip.positions[:1])[0], [1.0, 0.0], atol=1e-9)
    step = lambda p: np.linalg.norm(np.diff(p[..., :2], axis=0), axis=-1)  # noqa: E731 (rigid in the plane)
    assert np.allclose(step(clip.positions), step(tail.positions))
    assert not np.allclose(clip.positions[0], whole.positions[0])
    with pytest.raises(ConfigError, match="warmup_s=-1"):
        generate(net, net.pb[1], 1.0, warmup_s=-1.0)


@pytest.mark.slow
def test_foot_trace_plot(tmp_path, walk):
    from emosim.plots import plot_foot_traces

    locked = walk.replace(contacts=stance_contacts(walk))
    path = plot_foot_traces({"generated": locked, "source": walk}, tmp_path / "feet.png", title="joy walk")
    png = (tmp_path / "feet.png").read_bytes()
    assert path is None and png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_round_trip_recognises_what_was_generated(net):
    """Generated from a trained PB and recognised: that PB comes back. The report's own sums agree with its rows."""
    from emosim.model.roundtrip import round_trip_report

    r = round_trip_report(net, seconds=2.0, warmup_s=0.5)
    assert set(r["trained"]) == {"joy", "sadness"} and r["midpoints_total"] == 1
    assert r["trained_correct_frac"] == 1.0
    for name, t in r["trained"].items():
        others = [np.linalg.norm(np.array(t["pb_recognised"]) - c) for n, c in zip(*net.centroids()) if n != name]
        assert t["pb_distance"] < min(others)
    mid = r["midpoints"]["joy+sadness"]
    assert mid["nearer_midpoint"] == (mid["distance_to_midpoint"] < min(mid["distance_to_parents"].values()))
    assert r["midpoints_nearer"] == int(mid["nearer_midpoint"])


@pytest.mark.slow
def test_contact_study_scores_both_paths_and_writes_its_report(net, tmp_path):
    """Each trained PB retargeted with the contact path on and off; summaries are the means of the rows; bad input named."""
    import json

    from retarget import RetargetConfig

    from emosim.cli.main import main
    from emosim.model.contact_study import KEYS, OVERSHOOT, plausibility_study
    from emosim.model.generate import generate, pb_targets

    out = tmp_path / "plaus.json"
    rep = plausibility_study(net, points=("trained",), seconds=1.0, fps=30.0, retarget_config=RetargetConfig.fast(), out=out)
    assert set(rep["runs"]) == {"on", "off"} and json.loads(out.read_text()) == json.loads(json.dumps(rep))
    for run in rep["runs"].values():
        assert set(run["clips"]) == {"joy", "sadness"} and all(set(KEYS) <= set(r) for r in run["clips"].values())
        s = run["summary"]["trained"]
        assert s["n"] == 2 and "midpoints" not in run["summary"]
        skates = [r["foot_skate_cm_s_mean"] for r in run["clips"].values()]
        assert s["foot_skate_cm_s_mean:mean"] == pytest.approx(np.mean(skates)) and s["foot_skate_cm_s_mean:max"] == max(skates)
    over = {n: r[OVERSHOOT] for n, r in rep["runs"]["on"]["clips"].items()}  # the lock's lift-off against the free swing
    assert rep["runs"]["on"]["summary"]["trained"][f"{OVERSHOOT}:max"] == max(over.values())
    for name, pb in pb_targets(net, "trained"):
        on, off = (generate(net, pb, 1.0, out_fps=30.0, foot_lock=lock) for lock in (True, False))
        assert over[name] == pytest.approx(100 * swing_overshoot_m(on.positions, off.positions, on.contacts,
                                                                   net.encoder.contact_floor_m))
    assert not any(OVERSHOOT in r for r in rep["runs"]["off"]["clips"].values())
    with pytest.raises(ConfigError, match="points"):
        plausibility_study(net, points=("everything",))
    assert main(["experiment", "contacts", "--model", str(tmp_path / "missing.pt"), "--out", str(out)]) == 2


@pytest.mark.slow
def test_demo_contact_section_sets_both_paths_side_by_side(net, tmp_path):
    """The demo's section: the 'on' figures are the demo's own reports, 'off' a fresh retarget without contacts."""
    import json

    from retarget import RetargetConfig, retarget

    from emosim.demo import _figure, _html_table
    from emosim.demo_contacts import CONTACT_KEYS, contact_section
    from emosim.evaluate import ReportConfig, evaluate_reference
    from emosim.model.generate import generate, pb_targets

    rcfg = RetargetConfig.fast()
    generated = {n: generate(net, pb, 1.0, out_fps=30.0) for n, pb in pb_targets(net, "trained")}
    reports = [evaluate_reference(retarget(c, config=rcfg), ReportConfig(modes=(), self_collision=False), name=f"walk {n}")
               for n, c in generated.items()]
    train_clips = [synth_clip(e, "walk", duration_s=2.0, fps=30.0) for e in ("joy", "sadness")]
    page = contact_section(tmp_path, net, 1.0, 30.0, reports, generated, train_clips, rcfg, _html_table, _figure)
    rows = json.loads((tmp_path / "contact_path.json").read_text())
    assert [r["walk"] for r in rows] == list(generated)
    for row, rep in zip(rows, reports):
        for col, key in CONTACT_KEYS:
            assert row[f"{col} (on)"] == rep["reference"][key]
    assert any(r["skate_cm_s (off)"] != r["skate_cm_s (on)"] for r in rows)
    png = (tmp_path / "foot_traces_walk_joy.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and 'src="foot_traces_walk_joy.png"' in page and "skate_cm_s (off)" in page
    assert (tmp_path / "contact_path.md").read_text().count("\n") == 2 + len(rows)
