"""Clip measurements: speed, contact and skate, emotion features, inspect summary."""

from __future__ import annotations

import numpy as np
import pytest

from emosim import constants as C
from emosim.data import Clip
from emosim.data.metrics import (
    arm_swing_m,
    emotion_features,
    foot_contacts,
    foot_skate_mps,
    head_pitch_deg,
    inspect,
    mean_speed_mps,
    motion_energy_mps,
    stance_contacts,
)
from tests.test_clip import _standing_pose

J = C.JOINT_INDEX


def _clip(pos, fps=60.0):
    return Clip(pos, fps=fps, emotion="neutral", behaviour="walk", source="test")


def test_mean_speed_of_a_translating_body():
    t = np.arange(181) / 60.0
    pos = _standing_pose()[None] + (1.3 * t)[:, None, None] * np.array([1.0, 0, 0])
    assert mean_speed_mps(_clip(pos)) == pytest.approx(1.3, rel=1e-6)


def test_sway_is_not_counted_as_travel():
    t = np.arange(600) / 120.0
    pos = np.repeat(_standing_pose()[None], len(t), axis=0)
    pos[:, :, 1] += 0.03 * np.sin(2 * np.pi * 1.0 * t)[:, None]  # 3 cm sideways sway at 1 Hz
    assert mean_speed_mps(_clip(pos, fps=120)) < 0.02


def test_motion_energy_counts_limbs_not_travel():
    """One hand oscillating at A sin(2 pi f t) moves at mean speed 4 A f; a frozen pose carried along moves 0."""
    t = np.arange(1201) / 120.0
    travel = (1.3 * t)[:, None, None] * np.array([1.0, 0, 0])
    pos = _standing_pose()[None] + travel
    assert motion_energy_mps(_clip(pos, fps=120)) == pytest.approx(0.0, abs=1e-9)
    pos = pos.copy()
    pos[:, J["RightHand"], 0] += 0.1 * np.sin(2 * np.pi * 0.5 * t)
    expected = 4 * 0.1 * 0.5 / C.NUM_JOINTS
    assert motion_energy_mps(_clip(pos, fps=120)) == pytest.approx(expected, rel=1e-3)
    frozen = pos.copy()
    frozen[600:] = frozen[600] + travel[600:] - travel[600]  # the hand stops half way
    assert motion_energy_mps(_clip(frozen[600:], fps=120)) == pytest.approx(0.0, abs=1e-9)


def test_planted_foot_does_not_skate_and_sliding_foot_does():
    t = np.arange(120) / 60.0
    still = np.repeat(_standing_pose()[None], len(t), axis=0)
    assert foot_skate_mps(_clip(still)) == pytest.approx(0.0, abs=1e-12)
    assert foot_contacts(_clip(still)).all()
    sliding = still.copy()
    for name in ("RightFoot", "RightToe"):
        sliding[:, J[name], 0] += 0.2 * t  # right foot slides forward at 0.2 m/s on the floor
    skate = foot_skate_mps(_clip(sliding))
    assert skate == pytest.approx(0.1, rel=0.05)  # half of the contact points slide at 0.2


def test_lifted_foot_is_not_in_contact():
    pos = np.repeat(_standing_pose()[None], 60, axis=0)
    pos[30:, [J["LeftFoot"], J["LeftToe"]], 2] += 0.10
    contact = foot_contacts(_clip(pos))
    assert contact[:30].all()
    assert not contact[30:, 2:].any() and contact[30:, :2].all()


def test_stance_labels_need_a_slow_foot_for_a_tenth_of_a_second():
    pos = np.repeat(_standing_pose()[None], 60, axis=0)  # 2 s at 30 Hz
    up = [J["LeftFoot"], J["LeftToe"]]
    pos[:, up, 2] += 0.10
    pos[10:12, up, 2] -= 0.10  # down for 2 frames: flicker, not a step
    pos[30:40, up, 2] -= 0.10  # down for 10 frames: a step
    t = np.arange(60) / 30.0
    pos[:, J["RightToe"], 0] += 0.5 * t  # the right ball slides at 0.5 m/s: it bears no weight
    flags = stance_contacts(_clip(pos, fps=30.0))
    assert flags[:, 0].all() and not flags[:, 1].any()
    assert not flags[10:12, 2:].any() and flags[30:40, 2:].all() and flags[:, 2:].sum() == 20
    # the same clip at 120 Hz: still a 0.1 s minimum, not 3 frames
    assert stance_contacts(_clip(pos, fps=30.0).resample(120.0))[40:48, 2:].sum() == 0


def test_head_pitch_sign_and_arm_swing():
    base = np.repeat(_standing_pose()[None], 120, axis=0)
    upright = head_pitch_deg(_clip(base))
    bowed = base.copy()
    bowed[:, J["HeadTop"], 0] += 0.08  # top of the head moves forward: head down
    assert head_pitch_deg(_clip(bowed)) > upright + 10
    swing = base.copy()
    phase = np.sin(2 * np.pi * np.arange(120) / 60.0)
    swing[:, J["RightHand"], 0] += 0.2 * phase
    swing[:, J["LeftHand"], 0] -= 0.2 * phase
    assert arm_swing_m(_clip(swing)) > arm_swing_m(_clip(base)) + 0.3
    feats = emotion_features(_clip(swing))
    assert set(feats) == {"speed_mps", "arm_swing_m", "head_pitch_deg", "trunk_pitch_deg"}


def test_inspect_summary_fields():
    pos = np.repeat(_standing_pose()[None], 30, axis=0)
    out = inspect(Clip(pos, fps=30, emotion="fear", behaviour="stand", source="x"))
    for key in ("frames", "fps", "duration_s", "joints", "emotion", "behaviour", "bone_length_cv",
                "mean_speed_mps", "foot_skate_mps_mean"):
        assert key in out
    assert out["frames"] == 30 and out["joints"] == 26 and out["bone_length_cv"] < 1e-12
    assert out["height_m"] == pytest.approx(1.75)
    upper = inspect(Clip(pos, fps=30).upper())
    assert upper["joints"] == 9 and upper["foot_skate_mps_mean"] is None
