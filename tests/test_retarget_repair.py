"""The warm start's repair of frames stuck in a poor minimum: it never leaves a frame worse, and
arms raised overhead (the shoulder's hinges near their singularity) stay on one branch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import retarget.solve as solve
from emosim.data import synth_clip
from emosim.data.loaders import load_clip
from emosim.data.skeleton import JOINT_INDEX as J
from emosim.data.skeleton import heading_vectors
from emosim.sim.tracker import reference_keypoints
from retarget import retarget


def _arm_raised_overhead(azimuth_deg: float) -> object:
    """A 3 s synthetic stand at 30 fps whose left arm rises from hanging to overhead (elbow bent 60
    degrees) in the vertical plane `azimuth_deg` from the front toward the left."""
    clip = synth_clip("neutral", "stand", subject="s1", duration_s=3.0, fps=30.0)
    P = clip.positions.copy()
    T = P.shape[0]
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.append(heading_vectors(P[:1])[0], 0.0)
    left = np.cross(up, fwd)
    a = np.radians(azimuth_deg)
    plane = np.cos(a) * fwd + np.sin(a) * left
    s = np.clip((np.arange(T) / clip.fps - 0.5) / 1.0, 0.0, 1.0)
    elev = np.pi * (0.5 - 0.5 * np.cos(np.pi * s))
    arm = np.sin(elev)[:, None] * plane - np.cos(elev)[:, None] * up
    perp = np.cross(arm, np.cross(plane, up))
    perp /= np.linalg.norm(perp, axis=1, keepdims=True)
    fore = np.cos(np.radians(60)) * arm + np.sin(np.radians(60)) * perp
    length = {k: np.linalg.norm(P[0, J[b]] - P[0, J[k]]) for k, b in
              (("LeftUpperArm", "LeftForearm"), ("LeftForearm", "LeftHand"), ("LeftHand", "LeftHandTip"))}
    P[:, J["LeftForearm"]] = P[:, J["LeftUpperArm"]] + length["LeftUpperArm"] * arm
    P[:, J["LeftHand"]] = P[:, J["LeftForearm"]] + length["LeftForearm"] * fore
    P[:, J["LeftHandTip"]] = P[:, J["LeftHand"]] + length["LeftHand"] * fore
    return dataclasses.replace(clip, positions=P)


def test_a_restart_never_leaves_a_frame_worse_than_it_was(monkeypatch):
    rounds = []
    original = solve._Problem.repair

    def repair(self, threshold_m, iterations):
        _, before = self.total_cost(self.root, self.R, self.q, sequence=False, ground=False)
        restarted = original(self, threshold_m, iterations)
        _, after = self.total_cost(self.root, self.R, self.q, sequence=False, ground=False)
        rounds.append((restarted, int((after > before + 1e-9).sum())))
        return restarted

    monkeypatch.setattr(solve._Problem, "repair", repair)
    retarget(_arm_raised_overhead(45.0))
    assert rounds and rounds[0][0] > 0, "the raised arm misses by more than the threshold: frames are restarted"
    # Restarting from a neighbour without keeping the better of the two left 29 of 37 such frames worse.
    assert all(worse == 0 for _, worse in rounds), rounds


@pytest.mark.parametrize("name", ["respond_normal", "bye_proud"])
def test_bandai_gestures_with_an_arm_overhead_keep_one_shoulder_branch(bandai_dir, name):
    ref = retarget(load_clip(bandai_dir / f"dataset-1_{name}_001.bvh"))
    step = np.degrees(np.abs(np.diff(ref.qpos[:, 7:], axis=0))).max()
    miss = np.linalg.norm(reference_keypoints(ref.model(), ref.qpos) - ref.target_positions_m, axis=-1).max()
    # With the repair threshold at 0.06 m: a 115 / 157 degree jump of the shoulder's abduction
    # between two frames, the elbow 15.6 / 14.1 cm off its target; both then fell under balance.
    assert step < 30.0, f"{name}: a hinge moves {step:.0f} degrees in one frame"
    assert miss < 0.05, f"{name}: a keypoint misses by {100 * miss:.1f} cm"


@pytest.mark.slow
def test_a_bandai_gesture_that_fell_under_balance_completes(bandai_dir):
    from emosim.sim import TrackConfig, track

    roll = track(retarget(load_clip(bandai_dir / "dataset-1_respond_normal_001.bvh")), TrackConfig(mode="balance"))
    # It fell forward at 1.9 s on the flipped reference (onset 1.1 s, both feet down throughout).
    assert roll.completed, roll.stop_reason
    assert roll.error_mm(root_relative=True).mean() < 40.0
