"""`EmotionStyle`: the per-emotion parameters of the generator, and where they come from.

Speed/cadence (tempo) and posture are separate columns, so the two vary
independently (a fast slumped walk is one parameter change away). The
directions follow the body-emotion literature; the magnitudes are ours,
chosen inside the ranges those studies report and checked with
`emosim.data.metrics` (tests/test_synth.py). Angles in degrees; positive
trunk/head pitch = flexed (leaning forward / head down), as in the metrics.

=======  =====  ========  =====  =====  =====  =====  =====  ===============================================
emotion  speed  cadence   arm    elbow  trunk  head   chest  character (sources)
         m/s    steps/min swing  flex   pitch  pitch  out
=======  =====  ========  =====  =====  =====  =====  =====  ===============================================
neutral  1.30   110       15     18     3      7      0      self-selected pace, relaxed arms
joy      1.55   118       26     28     1      1      3      faster, longer strides, bouncy, large arm swing
                                                             [R09, G12, M87]
sadness  0.85   92        6      10     12     26     -8     slow, short strides, little arm swing, head and
                                                             trunk flexed, shoulders rounded [R09, G12, M87]
anger    1.58   123       21     42     7      8      2      fast, heavy, high cadence, long strides, active
                                                             arms with flexed elbows [R09, G12, M87]
fear     1.10   124       7      70     7      12     -2     short quick steps, arms held close with elbows
                                                             flexed, shoulders raised, knees bent [R09, H18]
pride    1.30   106       17     16     -2     -6     9      upright, chest out, head slightly back, long
                                                             strides, expanded arms [M87, TR04]
=======  =====  ========  =====  =====  =====  =====  =====  ===============================================

Standing uses the same posture columns plus the `stand_*` terms: joy moves
most and bounces, anger has large quick tense arm movements and quick weight
shifts, fear a small quick sway (with a tremor) and a scanning head, sadness a
slow small sway with still arms, pride little movement. Walking speeds scale
with sqrt(stature / 1.75 m) (Froude-like), cadence with its inverse.

[R09] Roether, Omlor, Christensen & Giese (2009). Critical features for the
      perception of emotion from gait. J. Vision 9(6):15.
[G12] Gross, Crane & Fredrickson (2012). Effort-Shape and kinematic assessment
      of bodily expression of emotion during gait. Hum. Mov. Sci. 31:202-221.
[H18] Halovic & Kroos (2018). Not all is noticed: kinematic cues of
      emotion-specific gait. Hum. Mov. Sci. 57:478-488.
[M87] Montepare, Goldstein & Clausen (1987). The identification of emotions
      from gait information. J. Nonverbal Behav. 11:33-42.
[TR04] Tracy & Robins (2004). Show your pride: evidence for a discrete emotion
      expression. Psychol. Sci. 15:194-197.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.constants import LABELS
from emosim.errors import DataError

__all__ = ["EmotionStyle", "STYLES", "SYNTH_EMOTIONS", "style_for", "blend_styles"]

#: The labels the generator knows: every label but Bandai's "tired".
SYNTH_EMOTIONS: tuple[str, ...] = tuple(e for e in LABELS if e != "tired")


@dataclasses.dataclass(frozen=True)
class EmotionStyle:
    """Per-emotion parameters (see the module table). Angles in degrees, lengths in metres."""

    # walking tempo (independent of posture)
    speed_mps: float
    cadence_spm: float  # steps per minute
    bounce_m: float  # vertical pelvis amplitude, twice per stride (before the legs' reach limits it)
    heavy_m: float  # extra pelvis drop just after each foot lands (a heavy, stamping gait)
    sway_m: float  # lateral pelvis amplitude
    clearance_m: float  # swing-foot lift of the ankle
    pelvis_yaw_deg: float
    heel_strike_deg: float  # toe-up angle late in the swing; the foot then touches down almost flat
    toe_off_deg: float  # heel-up angle at toe-off
    crouch_m: float  # extra hip lowering (knee flexion)
    arm_swing_deg: float  # shoulder flexion amplitude
    elbow_swing_deg: float  # extra elbow flexion on the forward swing
    # posture (shared by stand and walk)
    trunk_pitch_deg: float
    chest_out_deg: float
    head_pitch_deg: float
    shoulder_raise_deg: float
    shoulder_protract_deg: float
    arm_flex_deg: float  # mean shoulder flexion (hands forward)
    arm_abduction_deg: float
    elbow_flex_deg: float
    # standing
    stand_sway_m: float
    stand_sway_hz: float
    stand_fidget_deg: float
    stand_fidget_hz: float
    stand_bounce_m: float
    stand_shift_m: float  # weight shift from foot to foot
    stand_shift_hz: float
    stand_breath_hz: float  # breathing rate (chest and shoulders)
    stand_scan_deg: float  # head yaw looking around
    stand_tremor_deg: float  # fast (~5 Hz) small arm tremor


STYLES: dict[str, EmotionStyle] = {
    "neutral": EmotionStyle(
        speed_mps=1.3, cadence_spm=110, bounce_m=0.02, heavy_m=0.003, sway_m=0.025, pelvis_yaw_deg=5,
        clearance_m=0.045, heel_strike_deg=4, toe_off_deg=48, crouch_m=0.0, arm_swing_deg=15, elbow_swing_deg=7,
        trunk_pitch_deg=3, chest_out_deg=0, head_pitch_deg=7, shoulder_raise_deg=0, shoulder_protract_deg=0,
        arm_flex_deg=2, arm_abduction_deg=5, elbow_flex_deg=18,
        stand_sway_m=0.007, stand_sway_hz=0.25, stand_fidget_deg=3.0, stand_fidget_hz=0.3, stand_bounce_m=0.0,
        stand_shift_m=0.02, stand_shift_hz=0.1, stand_breath_hz=0.25, stand_scan_deg=3, stand_tremor_deg=0.0,
    ),
    "joy": EmotionStyle(
        speed_mps=1.55, cadence_spm=118, bounce_m=0.032, heavy_m=0.002, sway_m=0.022, pelvis_yaw_deg=8,
        clearance_m=0.06, heel_strike_deg=5, toe_off_deg=55, crouch_m=0.0, arm_swing_deg=26, elbow_swing_deg=12,
        trunk_pitch_deg=1, chest_out_deg=3, head_pitch_deg=1, shoulder_raise_deg=0, shoulder_protract_deg=-2,
        arm_flex_deg=3, arm_abduction_deg=8, elbow_flex_deg=28,
        stand_sway_m=0.014, stand_sway_hz=0.4, stand_fidget_deg=10.0, stand_fidget_hz=0.6, stand_bounce_m=0.015,
        stand_shift_m=0.035, stand_shift_hz=0.25, stand_breath_hz=0.3, stand_scan_deg=6, stand_tremor_deg=0.0,
    ),
    "sadness": EmotionStyle(
        speed_mps=0.85, cadence_spm=92, bounce_m=0.01, heavy_m=0.004, sway_m=0.03, pelvis_yaw_deg=3,
        clearance_m=0.03, heel_strike_deg=2, toe_off_deg=38, crouch_m=0.004, arm_swing_deg=6, elbow_swing_deg=3,
        trunk_pitch_deg=12, chest_out_deg=-8, head_pitch_deg=26, shoulder_raise_deg=-3, shoulder_protract_deg=10,
        arm_flex_deg=4, arm_abduction_deg=3, elbow_flex_deg=10,
        stand_sway_m=0.006, stand_sway_hz=0.15, stand_fidget_deg=1.5, stand_fidget_hz=0.15, stand_bounce_m=0.0,
        stand_shift_m=0.015, stand_shift_hz=0.06, stand_breath_hz=0.2, stand_scan_deg=2, stand_tremor_deg=0.0,
    ),
    "anger": EmotionStyle(
        speed_mps=1.58, cadence_spm=123, bounce_m=0.026, heavy_m=0.012, sway_m=0.02, pelvis_yaw_deg=7,
        clearance_m=0.055, heel_strike_deg=5, toe_off_deg=52, crouch_m=0.002, arm_swing_deg=21, elbow_swing_deg=10,
        trunk_pitch_deg=7, chest_out_deg=2, head_pitch_deg=8, shoulder_raise_deg=5, shoulder_protract_deg=4,
        arm_flex_deg=4, arm_abduction_deg=10, elbow_flex_deg=42,
        stand_sway_m=0.01, stand_sway_hz=0.45, stand_fidget_deg=11.0, stand_fidget_hz=0.8, stand_bounce_m=0.0,
        stand_shift_m=0.03, stand_shift_hz=0.3, stand_breath_hz=0.4, stand_scan_deg=5, stand_tremor_deg=0.0,
    ),
    "fear": EmotionStyle(
        speed_mps=1.1, cadence_spm=124, bounce_m=0.012, heavy_m=0.002, sway_m=0.018, pelvis_yaw_deg=3,
        clearance_m=0.035, heel_strike_deg=3, toe_off_deg=42, crouch_m=0.01, arm_swing_deg=7, elbow_swing_deg=3,
        trunk_pitch_deg=7, chest_out_deg=-2, head_pitch_deg=12, shoulder_raise_deg=11, shoulder_protract_deg=6,
        arm_flex_deg=-4, arm_abduction_deg=2, elbow_flex_deg=70,
        stand_sway_m=0.004, stand_sway_hz=0.7, stand_fidget_deg=2.5, stand_fidget_hz=1.2, stand_bounce_m=0.0,
        stand_shift_m=0.01, stand_shift_hz=0.2, stand_breath_hz=0.45, stand_scan_deg=8, stand_tremor_deg=0.5,
    ),
    "pride": EmotionStyle(
        speed_mps=1.3, cadence_spm=106, bounce_m=0.022, heavy_m=0.003, sway_m=0.026, pelvis_yaw_deg=6,
        clearance_m=0.05, heel_strike_deg=4, toe_off_deg=52, crouch_m=0.0, arm_swing_deg=17, elbow_swing_deg=6,
        trunk_pitch_deg=-2, chest_out_deg=9, head_pitch_deg=-6, shoulder_raise_deg=-1, shoulder_protract_deg=-8,
        arm_flex_deg=-2, arm_abduction_deg=9, elbow_flex_deg=16,
        stand_sway_m=0.006, stand_sway_hz=0.2, stand_fidget_deg=2.5, stand_fidget_hz=0.25, stand_bounce_m=0.0,
        stand_shift_m=0.02, stand_shift_hz=0.08, stand_breath_hz=0.22, stand_scan_deg=3, stand_tremor_deg=0.0,
    ),
}


def blend_styles(a: str, b: str, weight: float) -> EmotionStyle:
    """The style (1 - weight) * STYLES[a] + weight * STYLES[b], field by field: a true "interval" emotion."""
    if not (np.isfinite(weight) and 0.0 <= weight <= 1.0):
        raise DataError(f"blend weight {weight!r}: expected a number in [0, 1]")
    sa, sb = style_for(a), style_for(b)
    return EmotionStyle(**{f.name: (1.0 - weight) * getattr(sa, f.name) + weight * getattr(sb, f.name)
                           for f in dataclasses.fields(EmotionStyle)})


def style_for(emotion: str) -> EmotionStyle:
    if emotion not in STYLES:
        raise DataError(f"unknown emotion {emotion!r} for synthetic data; expected one of {', '.join(SYNTH_EMOTIONS)}")
    return STYLES[emotion]
