"""The sampled-correction search over the balance controller (emosim.sim.search)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from emosim.errors import ConfigError
from emosim.sim import Push, Rollout, TrackConfig, track_arrays
from emosim.sim.balance import balance_model
from emosim.sim.search import CorrectionSearch, SearchConfig


@pytest.fixture(scope="module")
def motor():
    return balance_model()


def _standing(model, frames):
    return np.tile(model.qpos0, (frames, 1))


def _runner(motor, q, search=SearchConfig()):
    from emosim.humanoid import finite_difference_qvel
    from emosim.sim.tracker import _Balance, _Recorder, reference_keypoints

    config = TrackConfig(mode="balance", search=search)
    physics = _Balance(motor, q, finite_difference_qvel(motor, q, 120.0), 120.0, config)
    physics.initial_state()
    return CorrectionSearch(physics, search, reference_keypoints(motor, q)), _Recorder(motor)


def test_search_config_checks_its_values():
    with pytest.raises(ConfigError, match="samples"):
        SearchConfig(samples=0)
    with pytest.raises(ConfigError, match="backtracks_s"):
        SearchConfig(backtracks_s=())
    with pytest.raises(ConfigError, match="backtracks_s"):
        SearchConfig(backtracks_s=(0.5, -1.0))
    with pytest.raises(ConfigError, match="trigger_mm"):
        SearchConfig(trigger_mm=0.0)
    with pytest.raises(ConfigError, match="mode is 'pd'"):
        TrackConfig(mode="pd", search=SearchConfig())
    with pytest.raises(ConfigError, match="search: expected a SearchConfig"):
        TrackConfig(mode="balance", search={"samples": 3})


def test_search_settings_are_balance_config_fields_with_values_it_takes():
    assert SearchConfig(settings=({"w_com": 50.0},)).settings == ((("w_com", 50.0),),)
    assert SearchConfig(settings=()).settings == ()
    with pytest.raises(ConfigError, match=r"settings\[1\]: 'w_comm' is not a BalanceConfig field"):
        SearchConfig(settings=((("w_com", 50.0),), (("w_comm", 50.0),)))
    with pytest.raises(ConfigError, match=r"settings\[0\].*mu"):
        SearchConfig(settings=((("mu", 3.0),),))
    with pytest.raises(ConfigError, match=r"settings\[0\].*pairs"):
        SearchConfig(settings=(5,))
    with pytest.raises(ConfigError, match="accept_mm"):
        SearchConfig(accept_mm=0.0)
    with pytest.raises(ConfigError, match="accept_global_mm"):
        SearchConfig(accept_global_mm=-1.0)


def _waving(model, frames=121, amp=1.0, hz=1.5):
    """A stand that swings both arms (shoulder flexion, +-amp rad at hz)."""
    q = _standing(model, frames)
    t = np.arange(frames) / 120.0
    for name in ("right_shoulder_flexion", "left_shoulder_flexion"):
        q[:, model.jnt_qposadr[model.joint(name).id]] += amp * np.sin(2 * np.pi * hz * t)
    return q


@pytest.mark.slow
def test_a_pass_with_other_settings_runs_where_the_first_tracks_badly_and_is_a_rollout_of_its_own(motor, tmp_path):
    from emosim.sim.balance import BalanceConfig

    q = _waving(motor)
    blurred = BalanceConfig(cutoff_hz=0.5)  # the arms' reference filtered flat: completes, far off it
    search = SearchConfig(settings=((("cutoff_hz", 7.0),),), trigger_mm=None, trigger_com_m=None)
    first = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", balance=blurred))
    assert first.completed and first.error_mm(root_relative=True).mean() > search.accept_mm
    kept = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", balance=blurred, search=search))
    assert kept.completed and kept.search_settings == "cutoff_hz=7"
    assert kept.error_mm(root_relative=True).mean() < 10.0
    # The kept pass is the rollout of those settings from the start, frame for frame.
    plain = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", balance=blurred.replace(cutoff_hz=7.0)))
    np.testing.assert_array_equal(kept.qpos, plain.qpos)
    np.testing.assert_array_equal(kept.keypoints_world_m, plain.keypoints_world_m)
    assert Rollout.load(kept.save(tmp_path / "kept.npz")).search_settings == "cutoff_hz=7"
    # With no accept bounds the first pass that completes is kept, however far off.
    first_only = track_arrays(motor, q, 120.0, config=TrackConfig(
        mode="balance", balance=blurred, search=dataclasses.replace(search, accept_mm=None, accept_global_mm=None)))
    assert first_only.search_settings == "" and first_only.completed
    np.testing.assert_array_equal(first_only.qpos, first.qpos)


def test_the_search_refuses_a_warped_reference_clock(motor):
    from emosim.sim.balance import BalanceConfig

    config = TrackConfig(mode="balance", balance=BalanceConfig(phase_gain=1.0), search=SearchConfig())
    with pytest.raises(ConfigError, match="unwarped"):
        track_arrays(motor, _standing(motor, 10), 120.0, config=config)


def test_a_checkpoint_replays_bit_identically_and_a_correction_changes_the_physics(motor):
    q = _standing(motor, 61)
    runner, record = _runner(motor, q)
    checkpoints = runner.begin(record)
    assert runner.advance(61, checkpoints) is None  # a still stand: no failure
    qpos = np.array(record.rows["qpos"])
    start = 24
    assert start in checkpoints and start % runner.seg_frames == 0
    checkpoints[start].restore(runner)
    assert len(record.rows["qpos"]) == start + 1 and runner.k == start + 1
    assert runner.advance(61, None) is None
    np.testing.assert_array_equal(np.array(record.rows["qpos"]), qpos)  # the whole state came back
    # A correction of the centre-of-mass target after the checkpoint moves the body; before it, nothing.
    checkpoints[start].restore(runner)
    runner.knots = {start // runner.seg_frames + 1: np.array([0.03, 0.0, 0.0, 0.0])}
    runner.advance(61, None)
    moved = np.array(record.rows["qpos"])
    np.testing.assert_array_equal(moved[:start + 1], qpos[:start + 1])
    shift = moved[-1, 0] - qpos[-1, 0]
    assert shift > 0.005, shift  # the pelvis went forward with the target


@pytest.mark.slow
def test_the_search_is_seeded_and_counts_what_it_simulated(motor, tmp_path):
    # A push moves the centre of mass 5 mm; a 3 mm trigger starts a search there, and the budget
    # keeps it to a few candidates.
    q = _standing(motor, 121)
    weight = float(motor.body_subtreemass[0] * 9.81)
    search = SearchConfig(samples=2, backtracks_s=(0.2,), lookahead_s=0.1, trigger_com_m=0.003, budget_s=1.0, seed=3,
                          settings=())  # one pass: the budget is per pass
    config = TrackConfig(mode="balance", search=search, push=Push((0.15 * weight, 0.0, 0.0), 0.2, 0.1))
    a = track_arrays(motor, q, 120.0, config=config)
    b = track_arrays(motor, q, 120.0, config=config)
    assert a.search_candidates >= 2 and a.search_repairs >= 1
    assert 0 < a.search_sim_s <= 1.0 + 0.5  # the budget, plus at most the candidate that crossed it
    np.testing.assert_array_equal(a.qpos, b.qpos)
    other = track_arrays(motor, q, 120.0, config=config.replace(search=dataclasses.replace(search, seed=4)))
    assert not np.array_equal(a.qpos, other.qpos)
    assert a.completed and a.n_frames == 121
    assert a.external_force_bw().max() == pytest.approx(0.15, rel=1e-6)  # the push, and nothing of the search's
    plain = track_arrays(motor, q, 120.0, config=config.replace(search=None))
    assert plain.search_candidates == plain.search_repairs == 0 and plain.search_sim_s == 0.0
    back = Rollout.load(a.save(tmp_path / "searched.npz"))
    assert (back.search_candidates, back.search_repairs, back.search_sim_s) == (a.search_candidates, a.search_repairs,
                                                                                a.search_sim_s)


@pytest.mark.slow
def test_the_search_gets_a_pushed_walk_past_the_fall_that_the_controller_alone_has():
    import torch

    from emosim.data.synth import synth_clip
    from retarget import RetargetConfig, retarget
    from emosim.sim import track

    torch.set_num_threads(1)
    walk = retarget(synth_clip("sadness", "walk", subject="s2", duration_s=2.5, fps=60.0), config=RetargetConfig.fast())
    push = Push((0.0, 600.0, 0.0), 1.0, 0.1)  # sideways, 0.8 body weights for 0.1 s
    alone = track(walk, TrackConfig(mode="balance", push=push))
    assert alone.fell and not alone.completed
    searched = track(walk, TrackConfig(mode="balance", push=push, search=SearchConfig()))
    assert searched.completed, searched.stop_reason
    assert searched.search_repairs >= 1 and searched.search_candidates >= searched.search_repairs
    assert searched.n_frames == walk.n_frames and not searched.fell
    # Only the push acted from outside (for its 0.1 s, as without the search): the corrections move the
    # controller's targets, nothing else.
    assert not searched.residual_wrench.any()
    pushed = np.flatnonzero(searched.push_force_n[:, 1])
    np.testing.assert_array_equal(pushed, np.flatnonzero(alone.push_force_n[:, 1]))
    assert pushed.size == 6 and searched.external_force_bw().max() == pytest.approx(600.0 / searched.body_weight_n)


def test_the_demo_command_searches_unless_told_not_to():
    from emosim.cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args(["demo"]).search is True
    assert parser.parse_args(["demo", "--no-search"]).search is False
    assert parser.parse_args(["demo", "--search"]).search is True


def test_the_demo_and_the_report_run_the_search_in_balance_only():
    from emosim.demo import DemoConfig, _physics_settings
    from emosim.evaluate import ReportConfig

    _, plain = _physics_settings(DemoConfig(quick=True, search=False))
    _, searched = _physics_settings(DemoConfig(quick=True))  # the demo searches unless told not to
    assert plain.track.search is None and isinstance(searched.track.search, SearchConfig)
    assert searched.track.search.budget_s < SearchConfig().budget_s  # a bounded cost per walk
    assert repr(plain) != repr(searched)  # the physics cache tells them apart (MotionJob.key)
    # The report runs every mode with the search set: balance searches, pd (which cannot) runs plain.
    from emosim.evaluate import evaluate_arrays
    from emosim.humanoid import load_model

    model = load_model()
    config = ReportConfig(modes=("balance", "pd"), track=searched.track, feasibility=False, self_collision=False)
    report = evaluate_arrays(model, _standing(model, 31), 120.0, config=config)
    assert report["balance"]["completed"] and report["pd"]["completed"]
    assert report["balance"]["search_candidates"] == report["pd"]["search_candidates"] == 0  # a still stand


@pytest.mark.slow
def test_restarts_search_again_from_the_start_and_keep_a_real_rollout(motor):
    # A shove no correction can answer: every pass falls, and each restart runs its own candidates.
    q = _standing(motor, 121)
    weight = float(motor.body_subtreemass[0] * 9.81)
    push = Push((3.0 * weight, 0.0, 0.0), 0.3, 0.2)
    search = SearchConfig(samples=2, backtracks_s=(0.2,), lookahead_s=0.2, settings=())
    once = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", push=push, search=search))
    twice = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", push=push,
                                                             search=dataclasses.replace(search, restarts=1)))
    assert once.fell and twice.fell and once.search_candidates >= 2
    assert twice.search_candidates > once.search_candidates  # the second pass ran candidates of its own
    # The kept pass is a rollout like any other: its frames run from the start to its fall, in order.
    assert twice.n_frames == int(round(twice.time_to_fall_s * 120.0)) + 1
    np.testing.assert_array_equal(twice.qpos[0], q[0])
    alone = track_arrays(motor, q, 120.0, config=TrackConfig(mode="balance", push=push))
    assert alone.fell
