"""Clip -> retarget -> PD tracking, end to end, on synthetic clips (issue 5's done-when).

A standing performer is physically easy: retargeted with flat stance feet, it must
stand in `pd` (no help) for the whole clip. A walk needs balance control that plain
PD tracking lacks: tests/test_balance.py walks one in `balance` and shows `pd` falling
and `assist` losing track of it.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.data.synth import synth_clip
from emosim.sim import TrackConfig, track
from retarget import RetargetConfig, retarget

torch.set_num_threads(1)

_FPS = 60.0
_SECONDS = 3.0


def _reference(emotion: str, behaviour: str, subject: str = "s2"):
    clip = synth_clip(emotion, behaviour, subject=subject, duration_s=_SECONDS, fps=_FPS)
    return retarget(clip, config=RetargetConfig.fast())


@pytest.mark.slow
@pytest.mark.parametrize(("emotion", "subject"), [("sadness", "s3"), ("fear", "s2")])
def test_synthetic_stand_stays_up_in_pd(emotion, subject):
    # Sadness leans forward the most; s3 is the heaviest synthetic subject.
    ref = _reference(emotion, "stand", subject)
    roll = track(ref, TrackConfig(mode="pd"))
    assert roll.stop_reason == "completed" and not roll.fell and roll.time_to_fall_s is None
    assert roll.n_frames == ref.n_frames
    # Standing, not crouching or leaning on the fall thresholds: the pelvis keeps its height
    # and the feet carry the body weight.
    assert np.abs(roll.qpos[:, 2] - roll.qpos_ref[:, 2]).max() < 0.05
    assert roll.foot_touch_n[-1].sum() == pytest.approx(roll.body_weight_n, rel=0.1)
