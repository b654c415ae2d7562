"""Per-frame joint angles and root motion for standing and walking, from an `EmotionStyle`."""

from __future__ import annotations

import numpy as np

from emosim.data.synth._maths import deg, smooth_noise
from emosim.data.synth.body_spec import BodySpec
from emosim.data.synth.emotion_style import EmotionStyle
from emosim.data.synth.feet import Feet, foot_vectors, reach_limited_height, walk_feet
from emosim.data.synth.kinematics import Pose
from emosim.geometry import axis_rotation, rotate

__all__ = ["walk_pose", "stand_pose"]


def posture(style: EmotionStyle, subj: np.ndarray) -> dict[str, float]:
    """Static posture angles (radians) of an emotion, nudged by the subject's own habits `subj` (8,)."""
    return {
        "trunk": deg(style.trunk_pitch_deg + 1.0 * subj[0]),
        "chest": deg(style.chest_out_deg + 1.0 * subj[1]),
        "head": deg(style.head_pitch_deg + 1.5 * subj[2]),
        "raise": deg(style.shoulder_raise_deg + 1.0 * subj[3]),
        "protract": deg(style.shoulder_protract_deg + 1.5 * subj[4]),
        "arm_flex": deg(style.arm_flex_deg),
        "abduction": deg(style.arm_abduction_deg + 1.0 * subj[5]),
        "elbow": deg(style.elbow_flex_deg),
    }


def spine_angles(trunk: np.ndarray, chest: np.ndarray) -> np.ndarray:
    """Local flexion (T, 4) of L5, L3, T12, T8 for a trunk lean and a chest-out extension (radians)."""
    lean = np.array([0.20, 0.25, 0.25, 0.30])
    # chest out: the lumbar spine arches a little and the thoracic spine extends more
    chest_w = np.array([0.25, 0.10, -0.45, -0.55])
    return trunk[:, None] * lean[None] + chest[:, None] * chest_w[None]


def _soft_floor(x: np.ndarray, floor: float, width: float = np.radians(3.0)) -> np.ndarray:
    """max(x, floor) with a rounded corner (softplus), so a clamped angle stays smooth."""
    return floor + width * np.logaddexp(0.0, (x - floor) / width)


def arm_angles(post: dict[str, float], flex: np.ndarray, abd: np.ndarray, elbow: np.ndarray) -> dict[str, np.ndarray]:
    """Pose arm fields (T, 2) from the posture plus movement terms (radians), angles kept above small floors."""
    elbow = _soft_floor(elbow, deg(3.0))
    return {
        "arm_flex": post["arm_flex"] + flex,
        "arm_abduction": _soft_floor(post["abduction"] + abd, deg(1.0)),
        # a flexed elbow turns the forearm in front of the body rather than straight ahead
        "arm_twist": deg(5.0) + 0.25 * elbow,
        "elbow_flex": elbow,
    }


def _landing_dip(phase: np.ndarray, width: float = 0.09) -> np.ndarray:
    """A smooth 0..1 bump (T,) just after each heel strike (phases 0 and 0.5 of the cycle)."""
    u = np.mod(phase, 0.5) / width  # time since the last touch-down, in widths
    return np.where(u < 1.0, np.sin(np.pi * u) ** 2, 0.0)


def walk_pose(body: BodySpec, style: EmotionStyle, rng: np.random.Generator, subj: np.ndarray,
               t: np.ndarray, n_out: int) -> Pose:
    """A walk along +X: gait phase, footsteps, pelvis path, trunk, head and arm swing.

    Args:
        body: the subject.
        style: the emotion's parameters.
        rng: the take's generator (tempo jitter, phase, noise).
        subj: (8,) the subject's fixed habits, unit-ish normal draws.
        t: (T,) times in seconds: the `n_out` output frames, then the reach grid.
        n_out: number of output frames at the start of `t`.
    """
    T = t.shape[0]
    h_scale = body.height_m / 1.75
    post = posture(style, subj)
    # tempo: Froude-like scaling with stature, per-take jitter on speed and cadence
    speed = style.speed_mps * np.sqrt(h_scale) * (1.0 + 0.025 * rng.standard_normal() + 0.02 * subj[6])
    cadence_hz = style.cadence_spm / 60.0 / np.sqrt(h_scale) * (1.0 + 0.025 * rng.standard_normal())
    stride = 2.0 * speed / cadence_hz
    duty = float(np.clip(0.64 - 0.045 * (speed - 0.8) / 0.8, 0.57, 0.65))
    f0 = cadence_hz / 2.0
    warp = t + 0.03 / (2.0 * np.pi * 0.3) * smooth_noise(rng, t, 0.3)[:, 0]
    phase = rng.uniform(0.0, 1.0) + f0 * warp
    ms = phase - duty / 2.0  # 0 at right mid-stance

    n0 = int(np.floor(phase.min())) - 2
    n_steps = int(np.floor(phase.max())) - n0 + 4
    jitter = np.stack([rng.normal(0.0, 0.012 * h_scale, (2, n_steps)),
                       rng.normal(0.0, 0.007, (2, n_steps)),
                       rng.normal(0.0, 0.03, (2, n_steps))], axis=-1)
    width = (0.10 + 0.01 * subj[7]) * h_scale
    feet = walk_feet(body, style, phase, stride, width, duty, jitter, n0, toe_out=deg(6.0))

    noise = lambda f, n=1: smooth_noise(rng, t, f, n)  # noqa: E731
    yaw_amp = deg(style.pelvis_yaw_deg)
    pelvis_yaw = yaw_amp * np.cos(2.0 * np.pi * phase) + deg(1.0) * noise(0.3)[:, 0]
    pelvis_roll = -deg(3.5) * np.cos(2.0 * np.pi * ms)
    pelvis_pitch = 0.3 * post["trunk"] + deg(1.0) + deg(1.5) * np.cos(4.0 * np.pi * ms)
    x = stride * phase - 0.007 * h_scale * np.sin(4.0 * np.pi * ms)
    y = -style.sway_m * h_scale * np.cos(2.0 * np.pi * ms) + 0.005 * noise(0.2)[:, 0]
    z_nom = (body.ankle_height_m + 0.985 * body.leg_m + body.pelvis_above_hip_m - style.crouch_m
             + style.bounce_m * np.cos(4.0 * np.pi * ms)
             - style.heavy_m * _landing_dip(phase))
    r_pelvis = axis_rotation(2, pelvis_yaw) @ axis_rotation(1, pelvis_pitch) @ axis_rotation(0, pelvis_roll)
    hip_offsets = [rotate(r_pelvis, (0.0, s * body.hip_half_width_m, -body.pelvis_above_hip_m)) for s in (-1.0, 1.0)]
    z = reach_limited_height(body, hip_offsets, np.stack([x, y], -1), z_nom, feet, t, n_out, 0.997)

    lean_speed = deg(2.5) * (speed - 1.3)  # faster walkers lean a little more
    trunk = post["trunk"] * 0.7 + lean_speed + deg(1.0) * np.cos(4.0 * np.pi * ms) + deg(0.8) * noise(0.25)[:, 0]
    chest = post["chest"] + deg(0.5) * noise(0.25)[:, 0]
    spine_pitch = spine_angles(trunk, chest)
    # the thorax counter-rotates against the pelvis (a third as much) and cancels its list;
    # with the small scapular protraction below, the hips-and-shoulders heading barely
    # oscillates, so facing +X at frame 0 is also walking along +X
    spine_yaw = np.repeat((-1.35 * pelvis_yaw / 4.0)[:, None], 4, axis=1)
    spine_roll = np.repeat((-pelvis_roll / 4.0)[:, None], 4, axis=1)
    thorax_yaw = pelvis_yaw + spine_yaw.sum(axis=1)
    head_pitch = post["head"] + deg(1.5) * noise(0.3)[:, 0] + deg(1.0) * np.cos(4.0 * np.pi * ms)
    head_yaw = -thorax_yaw + deg(3.0) * noise(0.2)[:, 0]

    # arms swing against the legs: the right arm is back when the right heel strikes
    lag = 0.04
    swing = np.stack([-np.cos(2.0 * np.pi * (phase - lag)), np.cos(2.0 * np.pi * (phase - lag))], axis=-1)
    amp = deg(style.arm_swing_deg) * (1.0 + 0.08 * rng.standard_normal(2))
    # the shoulder extends further back than it flexes forward (and the elbow adds reach forward)
    flex = amp * (swing - 0.35) + deg(1.5) * noise(0.4, 2)
    elbow = (post["elbow"] + deg(style.elbow_swing_deg) * (1.0 + swing) / 2.0 + deg(2.0) * noise(0.4, 2))
    abd = deg(1.5) * np.cos(4.0 * np.pi * ms)[:, None] + deg(1.0) * noise(0.3, 2)
    arms = arm_angles(post, flex, abd, elbow)
    ones = np.ones((T, 2))
    return Pose(
        pelvis=np.stack([x, y, z], axis=-1), pelvis_yaw=pelvis_yaw, pelvis_pitch=pelvis_pitch, pelvis_roll=pelvis_roll,
        spine_pitch=spine_pitch, spine_yaw=spine_yaw, spine_roll=spine_roll,
        head_pitch_world=head_pitch, head_yaw=head_yaw,
        shoulder_raise=post["raise"] * ones + deg(1.0) * noise(0.3, 2),
        shoulder_protract=post["protract"] * ones + 0.05 * flex,
        wrist_flex=deg(8.0) * ones + deg(3.0) * noise(0.5, 2), feet=feet, **arms,
    )


def stand_pose(body: BodySpec, style: EmotionStyle, rng: np.random.Generator, subj: np.ndarray,
                t: np.ndarray, n_out: int) -> Pose:
    """Standing on planted feet: weight shifts, sway, breathing, bounce and arm movement.

    Arguments as `walk_pose`.
    """
    T = t.shape[0]
    h_scale = body.height_m / 1.75
    post = posture(style, subj)
    noise = lambda f, n=1: smooth_noise(rng, t, f, n)  # noqa: E731

    # feet planted for the whole clip: stance width and a little stagger vary per take
    half_w = body.hip_half_width_m + (0.015 + 0.012 * rng.standard_normal()) * h_scale
    stagger = 0.03 * rng.standard_normal() * h_scale
    toe_out = deg(9.0 + 2.0 * np.clip(rng.standard_normal(), -2.0, 2.0))
    ankles, toes, yaws = [], [], []
    for side, sign in ((0, -1.0), (1, 1.0)):
        yaw = np.full(T, sign * toe_out)  # toes turned out: the left foot points left of +X
        ankle = np.tile([-0.01 * body.height_m + sign * stagger / 2.0, sign * half_w, body.ankle_height_m], (T, 1))
        toe_vec, _ = foot_vectors(body, yaw, np.zeros(T))
        ankles.append(ankle)
        toes.append(ankle + toe_vec)
        yaws.append(yaw)
    feet = Feet(tuple(ankles), tuple(toes), tuple(yaws), (np.zeros(T), np.zeros(T)))

    # weight shift: a smoothed square wave, so the body rests on one leg, then moves over
    shift_phase = 2.0 * np.pi * style.stand_shift_hz * (1.0 + 0.1 * rng.standard_normal()) * t + rng.uniform(0, 2 * np.pi)
    shift = np.tanh(2.5 * np.sin(shift_phase)) / np.tanh(2.5)
    sway = style.stand_sway_m * h_scale * noise(style.stand_sway_hz, 2)
    x = 0.6 * sway[:, 0]
    y = sway[:, 1] + style.stand_shift_m * h_scale * shift
    bounce_env = 0.5 * (1.0 + np.tanh(2.0 * (noise(0.15)[:, 0] + 0.3)))  # bouts of bouncing
    bounce = style.stand_bounce_m * bounce_env * (0.5 + 0.5 * np.cos(2.0 * np.pi * 2.0 * t + rng.uniform(0, 2 * np.pi)))
    z_nom = body.ankle_height_m + 0.999 * body.leg_m + body.pelvis_above_hip_m - style.crouch_m - bounce
    pelvis_yaw = deg(2.0) * noise(0.1)[:, 0]
    pelvis_roll = -deg(2.5) * shift * (style.stand_shift_m / 0.02) ** 0.5 + deg(0.5) * noise(0.2)[:, 0]
    pelvis_pitch = 0.3 * post["trunk"] + deg(1.0) + deg(0.5) * noise(0.2)[:, 0]
    r_pelvis = axis_rotation(2, pelvis_yaw) @ axis_rotation(1, pelvis_pitch) @ axis_rotation(0, pelvis_roll)
    hip_offsets = [rotate(r_pelvis, (0.0, s * body.hip_half_width_m, -body.pelvis_above_hip_m)) for s in (-1.0, 1.0)]
    z = reach_limited_height(body, hip_offsets, np.stack([x, y], -1), z_nom, feet, t, n_out, 0.9995)

    breath = np.sin(2.0 * np.pi * style.stand_breath_hz * t + rng.uniform(0, 2 * np.pi))
    trunk = 0.7 * post["trunk"] + deg(1.0) * noise(0.15)[:, 0]
    chest = post["chest"] + deg(1.0) * breath
    spine_pitch = spine_angles(trunk, chest)
    spine_yaw = np.repeat((deg(1.5) * noise(0.15)[:, 0] / 4.0)[:, None], 4, axis=1)
    spine_roll = np.repeat((-0.8 * pelvis_roll / 4.0)[:, None], 4, axis=1)
    head_pitch = post["head"] + deg(2.0) * noise(0.2)[:, 0]
    head_yaw = deg(style.stand_scan_deg) * noise(0.25 + 0.3 * style.stand_fidget_hz)[:, 0]

    fid = deg(style.stand_fidget_deg)
    hz = style.stand_fidget_hz
    flex = fid * noise(hz, 2) + deg(style.stand_tremor_deg) * noise(5.0, 2)
    abd = 0.3 * fid * noise(hz, 2)
    elbow = post["elbow"] + 1.2 * fid * noise(hz, 2)
    arms = arm_angles(post, flex, abd, elbow)
    ones = np.ones((T, 2))
    return Pose(
        pelvis=np.stack([x, y, z], axis=-1), pelvis_yaw=pelvis_yaw, pelvis_pitch=pelvis_pitch, pelvis_roll=pelvis_roll,
        spine_pitch=spine_pitch, spine_yaw=spine_yaw, spine_roll=spine_roll,
        head_pitch_world=head_pitch, head_yaw=head_yaw,
        shoulder_raise=post["raise"] * ones + deg(1.0) * breath[:, None],
        shoulder_protract=post["protract"] * ones + deg(1.0) * noise(0.2, 2),
        wrist_flex=deg(8.0) * ones + deg(4.0) * noise(0.4, 2), feet=feet, **arms,
    )
