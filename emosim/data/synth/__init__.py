"""Embedded default data: seeded procedural emotional standing and walking.

Every frame is built by kinematics on a skeleton with fixed bone lengths, so
bone lengths are exactly constant: the legs by analytic two-link IK from the
hip to a planned ankle, the foot as a rigid (ankle, ball) pair that rolls on
the floor (set down almost flat, heel-off about the ball), everything else by
forward kinematics from joint angles. Walking plans footsteps on the floor
from a stride length and a cadence, and the stance foot stays exactly where it
landed. All trajectories are analytic functions of time (sums of sinusoids for
the noise), so a clip at 30 Hz samples the same motion as one at 120 Hz.

Data flow inside the package:
    emotion_style.STYLES[emotion] + body_spec.SUBJECTS[subject]
    -> pose.walk_pose / pose.stand_pose (feet.walk_feet plans the feet)
    -> kinematics.build_positions -> generate.synth_clip -> Clip (T, 26, 3)

The per-emotion parameter table and its sources are in `emotion_style`.
"""

from emosim.data.synth.body_spec import SUBJECTS, BodySpec
from emosim.data.synth.emotion_style import STYLES, SYNTH_EMOTIONS, EmotionStyle
from emosim.data.synth.generate import SynthConfig, synth_blend_clip, synth_clip, synth_dataset, synth_kinect_clip

__all__ = [
    "BodySpec",
    "SUBJECTS",
    "EmotionStyle",
    "STYLES",
    "SYNTH_EMOTIONS",
    "SynthConfig",
    "synth_clip",
    "synth_blend_clip",
    "synth_kinect_clip",
    "synth_dataset",
]
