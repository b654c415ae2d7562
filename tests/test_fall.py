"""Why a rollout fell (emosim.sim.fall): the direction, the footing, the onset, in every report."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from emosim.data.skeleton import JOINT_INDEX, NUM_JOINTS
from emosim.evaluate import rollout_summary
from emosim.evaluate.plausibility import PhysicsSummary
from emosim.sim import Push, Rollout, TrackConfig, track_arrays
from emosim.sim.fall import DIVERGENCE_M, FALL_KEYS, analyse_fall, capture_points, fall_summary


@pytest.fixture(scope="module")
def model():
    from emosim.humanoid import load_model

    return load_model()


def _keypoints(K: int, forward_deg: float) -> np.ndarray:
    """(K, 26, 3) keypoints whose hips and shoulders face `forward_deg` (0: +X, 90: +Y)."""
    a = np.radians(forward_deg)
    left = np.array([-np.sin(a), np.cos(a), 0.0])
    kp = np.zeros((K, NUM_JOINTS, 3))
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        kp[:, JOINT_INDEX[f"{side}UpperLeg"]] = sign * 0.1 * left + [0, 0, 0.9]
        kp[:, JOINT_INDEX[f"{side}UpperArm"]] = sign * 0.2 * left + [0, 0, 1.4]
    return kp


def _boxes(K: int) -> np.ndarray:
    """(K, 4, 8, 3): four flat boxes on the floor covering x in [-0.1, 0.1], y in [-0.15, 0.15]."""
    corners = np.zeros((4, 8, 3))
    for b, (y0, y1) in enumerate([(-0.15, -0.05), (-0.15, -0.05), (0.05, 0.15), (0.05, 0.15)]):
        xs = (-0.1, 0.05) if b % 2 == 0 else (0.05, 0.1)
        pts = [(x, y, z) for x in xs for y in (y0, y1) for z in (0.0, 0.03)]
        corners[b] = pts
    return np.repeat(corners[None], K, axis=0)


def test_the_analysis_reads_the_capture_point_against_the_support_and_the_reference():
    fps, K = 100.0, 120
    t = np.arange(K) / fps
    # The centre of mass accelerates along +Y from over the feet; the reference stays put.
    com = np.column_stack([np.zeros(K), 0.5 * 2.0 * t**2, np.full(K, 0.9)])
    ref = np.column_stack([np.zeros(K), np.zeros(K), np.full(K, 0.9)])
    fall = analyse_fall(com, _boxes(K), _keypoints(K, 0.0), fps, com_ref_m=ref)
    # Independently: the capture point is y + v / w, and the support's edge is at y = 0.15.
    w = np.sqrt(9.81 / 0.9)
    y = com[:, 1] + np.gradient(com[:, 1], 1 / fps) / w
    far = np.abs(y - capture_points(ref, fps)[:, 1]) > DIVERGENCE_M
    assert fall.onset_frame == int(np.flatnonzero(~far)[-1]) + 1 and 0 < fall.onset_frame < K - 1
    assert fall.capture_point_outside_m == pytest.approx(y[-1] - 0.15, abs=1e-9)
    assert fall.direction == "left" and fall.direction_deg == pytest.approx(90.0, abs=0.1)
    assert fall.support_at_onset == "right foot, right toe, left foot, left toe"
    # The same motion for a body facing +Y is forward; facing -X, +Y is its right.
    assert analyse_fall(com, _boxes(K), _keypoints(K, 90.0), fps).direction == "forward"
    assert analyse_fall(com, _boxes(K), _keypoints(K, 180.0), fps).direction == "right"
    # Without the reference's centre of mass there is no onset; with the reference doing the same, none either.
    assert analyse_fall(com, _boxes(K), _keypoints(K, 0.0), fps).onset_frame is None
    assert analyse_fall(com, _boxes(K), _keypoints(K, 0.0), fps, com_ref_m=com).onset_frame is None
    # Lifted feet touch nothing: the direction comes from the last frame that had a support.
    lifted = _boxes(K)
    lifted[60:, :, :, 2] += 0.2
    early = analyse_fall(com, lifted, _keypoints(K, 0.0), fps)
    assert early.capture_point_outside_m == pytest.approx(max(y[59] - 0.15, 0.0), abs=1e-9)


@pytest.mark.parametrize(("push", "facing", "expected"), [
    ((1.0, 0.0, 0.0), 0.0, "forward"), ((-1.0, 0.0, 0.0), 0.0, "backward"),
    ((0.0, 1.0, 0.0), 0.0, "left"), ((1.0, 0.0, 0.0), 90.0, "right"),
])
def test_a_pushed_stand_falls_the_way_it_was_pushed(model, push, facing, expected):
    weight = float(model.body_subtreemass[0] * 9.81)
    q = np.tile(model.qpos0, (300, 1))
    half = np.radians(facing) / 2
    q[:, 3:7] = [np.cos(half), 0.0, 0.0, np.sin(half)]  # the standing body turned to face `facing`
    roll = track_arrays(model, q, 120.0, config=TrackConfig(mode="pd", push=Push(tuple(weight * np.array(push)), 1.0, 0.1)))
    assert roll.fell
    summary = rollout_summary(roll)
    assert summary["fall_direction"] == expected, summary
    assert 1.0 <= summary["fall_onset_s"] <= 1.2, "it left the reference's capture point when it was pushed"
    assert summary["fall_onset_s"] < roll.time_to_fall_s
    assert summary["fall_support_at_onset"] == "right foot, right toe, left foot, left toe"
    assert summary["fall_capture_point_outside_m"] > 0.2
    section = PhysicsSummary.from_dict({**summary, **{f.name: 0.0 for f in dataclasses.fields(PhysicsSummary)
                                                       if f.name not in summary}})
    assert section.outcome == f"fell {expected} at {roll.time_to_fall_s:.1f} s"
    assert section.to_dict()["fall_direction"] == expected


def test_a_rollout_that_stands_has_no_fall_and_keeps_the_reference_centre_of_mass(model, tmp_path):
    q = np.tile(model.qpos0, (60, 1))
    roll = track_arrays(model, q, 120.0, config=TrackConfig(mode="pd"))
    assert roll.completed
    summary = rollout_summary(roll)
    assert all(summary[k] is None for k in FALL_KEYS)
    assert all(k not in PhysicsSummary.from_dict({**summary, **{f.name: 0.0 for f in dataclasses.fields(PhysicsSummary)
                                                                 if f.name not in summary}}).to_dict() for k in FALL_KEYS)
    assert roll.com_ref_world_m.shape == (60, 3)
    np.testing.assert_allclose(roll.com_ref_world_m, np.tile(roll.com_ref_world_m[0], (60, 1)), atol=1e-12)
    assert abs(roll.com_ref_world_m[0, 2] - roll.com_world_m[0, 2]) < 0.01
    back = Rollout.load(roll.save(tmp_path / "stand.npz"))
    np.testing.assert_array_equal(back.com_ref_world_m, roll.com_ref_world_m)
    # A rollout saved before the reference's centre of mass was kept loads without it: no onset then.
    older = dataclasses.replace(roll, com_ref_world_m=None, fell=True, time_to_fall_s=0.4)
    assert Rollout.load(older.save(tmp_path / "older.npz")).com_ref_world_m is None
    assert fall_summary(older)["fall_onset_s"] is None and fall_summary(older)["fall_direction"] is not None
