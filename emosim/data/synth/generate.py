"""The public generators: `synth_clip`, `synth_kinect_clip`, `synth_dataset` and `SynthConfig`."""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.constants import BEHAVIOURS, KINECT_FPS, UPPER_BODY_JOINTS
from emosim.data.clip import Clip
from emosim.data.synth._maths import keyed_rng, smooth_noise
from emosim.data.synth.body_spec import SUBJECTS, subject_spec
from emosim.data.synth.emotion_style import SYNTH_EMOTIONS, EmotionStyle, blend_styles, style_for
from emosim.data.synth.feet import GRID_FPS
from emosim.data.synth.kinematics import build_positions, slice_pose
from emosim.data.synth.pose import stand_pose, walk_pose
from emosim.errors import ConfigError, DataError
from emosim.limits import check_fps, check_limit

__all__ = ["SynthConfig", "synth_clip", "synth_blend_clip", "synth_kinect_clip", "synth_dataset"]


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    """Which clips `synth_dataset` makes: the product emotions x behaviours x subjects x takes.

    Attributes:
        emotions: labels from `SYNTH_EMOTIONS` (every label but "tired").
        behaviours: "stand" and/or "walk".
        subjects: `SUBJECTS` names.
        takes: take ids (an int n is read as takes 0..n-1).
        duration_s: seconds per clip.
        fps: frame rate in Hz.
        seed: base seed of every clip.
    """

    emotions: tuple[str, ...] = SYNTH_EMOTIONS
    behaviours: tuple[str, ...] = BEHAVIOURS
    subjects: tuple[str, ...] = tuple(s.name for s in SUBJECTS)
    takes: tuple[int, ...] = (0, 1, 2)
    duration_s: float = 5.0
    fps: float = 120.0
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.takes, (int, np.integer)):  # a count is accepted for convenience
            object.__setattr__(self, "takes", tuple(range(int(self.takes))))
        for field in ("emotions", "behaviours", "subjects", "takes"):
            object.__setattr__(self, field, tuple(getattr(self, field)))
        for e in self.emotions:
            style_for(e)
        for b in self.behaviours:
            _check_behaviour(b)
        for s in self.subjects:
            subject_spec(s)
        _check_timing(self.duration_s, self.fps)


def _check_behaviour(behaviour: str) -> str:
    if behaviour not in BEHAVIOURS:
        raise DataError(f"unknown behaviour {behaviour!r}; expected one of {', '.join(BEHAVIOURS)}")
    return behaviour


def _check_timing(duration_s: float, fps: float) -> None:
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"duration_s {duration_s!r}: expected a positive number of seconds")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps {fps!r}: expected a positive frame rate")
    check_limit("max_seconds", float(duration_s), "synthetic clip: seconds")
    check_fps(float(fps), "synthetic clip: fps")
    check_limit("max_frames", int(duration_s * fps) + 1, f"synthetic clip: frames ({duration_s:g} s at {fps:g} fps)")


def synth_clip(emotion: str, behaviour: str, subject: str = "s2", take: int = 0, seed: int = 0,
               duration_s: float = 5.0, fps: float = 120.0) -> Clip:
    """One synthetic take on the 26-joint skeleton, canonical (facing +X, floor z = 0).

    Args:
        emotion: one of joy, sadness, fear, anger, pride, neutral.
        behaviour: "stand" or "walk".
        subject: a `SUBJECTS` name ("s1", "s2", "s3").
        take: take id; a new take changes tempo, phase and noise, not the emotion's character.
        seed: base seed; the same arguments always give the same arrays.
        duration_s: clip length in seconds (frames = floor(duration_s * fps) + 1).
        fps: frame rate in Hz.
    Returns:
        A Clip with positions (T, 26, 3) in metres and source "synth".
    """
    return _make_clip(style_for(emotion), emotion, behaviour, subject, take, seed, duration_s, fps,
                      rng_key=(emotion,), source="synth")


def synth_blend_clip(emotion_a: str, emotion_b: str, behaviour: str, weight: float = 0.5, subject: str = "s2",
                     take: int = 0, seed: int = 0, duration_s: float = 5.0, fps: float = 120.0) -> Clip:
    """A take of the "interval" emotion between two: every style parameter blended (`blend_styles`).

    The ground truth the RNNPB's PB midpoints can be held against: what the
    generator itself makes of, say, half joy and half sadness. The take's
    noise is drawn for the blend (not reused from either parent).

    Args:
        emotion_a, emotion_b: the two emotions.
        weight: 0 gives emotion_a's style, 1 emotion_b's.
        Others as `synth_clip`.
    Returns:
        A Clip with no emotion label and source "synth-blend:{a}+{b}@{weight}".
    """
    style = blend_styles(emotion_a, emotion_b, float(weight))
    tag = f"{emotion_a}+{emotion_b}@{float(weight):g}"
    return _make_clip(style, None, behaviour, subject, take, seed, duration_s, fps,
                      rng_key=("blend", tag), source=f"synth-blend:{tag}")


def _make_clip(style: EmotionStyle, emotion: str | None, behaviour: str, subject: str, take: int, seed: int,
               duration_s: float, fps: float, rng_key: tuple, source: str) -> Clip:
    _check_behaviour(behaviour)
    body = subject_spec(subject)
    _check_timing(duration_s, fps)
    t_out = np.arange(int(np.floor(duration_s * fps + 1e-9)) + 1) / float(fps)
    t_grid = np.arange(int(np.ceil(t_out[-1] * GRID_FPS - 1e-9)) + 1) / GRID_FPS
    t = np.concatenate([t_out, t_grid])
    # the subject's own habits are fixed across takes and emotions; the take's noise is not
    subj = keyed_rng(seed, "subject", subject).standard_normal(8) * 0.5
    rng = keyed_rng(seed, "take", *rng_key, behaviour, subject, int(take))
    make = walk_pose if behaviour == "walk" else stand_pose
    pose = make(body, style, rng, subj, t, len(t_out))
    positions = build_positions(body, slice_pose(pose, len(t_out)))
    clip = Clip(positions=positions, fps=float(fps), emotion=emotion, behaviour=behaviour,
                subject=subject, take=int(take), source=source)
    return clip.canonicalise(floor_percentile=0.0)


def synth_kinect_clip(emotion: str, behaviour: str, subject: str = "s2", take: int = 0, seed: int = 0,
                      duration_s: float = 5.0) -> Clip:
    """The same take as `synth_clip`, seen by a Kinect-like sensor: 30 Hz, 9 joints, noisy.

    Noise: white jitter (5 mm per axis), a slow whole-body and per-joint drift
    (~6 mm), and now and then (at least once per take, then ~0.3 per second per
    hand) a 2-5 frame burst of larger jitter on a hand (3 cm per axis). Always
    finite. Arguments as `synth_clip`.
    Returns:
        A Clip with positions (T, 9, 3) in metres, fps 30, source "synth-kinect".
    """
    clip = synth_clip(emotion, behaviour, subject=subject, take=take, seed=seed, duration_s=duration_s, fps=KINECT_FPS)
    pos = np.array(clip.upper().positions)
    T = pos.shape[0]
    t = np.arange(T) / KINECT_FPS
    rng = keyed_rng(seed, "kinect", emotion, behaviour, subject, int(take))
    pos += rng.normal(0.0, 0.005, pos.shape)
    drift = 0.005 * smooth_noise(rng, t, 0.08, 3)[:, None, :] + 0.003 * smooth_noise(rng, t, 0.15, 27).reshape(T, 9, 3)
    pos += drift
    for hand in (UPPER_BODY_JOINTS.index("RightHand"), UPPER_BODY_JOINTS.index("LeftHand")):
        n_bursts = 1 + rng.poisson(0.3 * t[-1])  # at least one per take, about one every 3 s
        for start in rng.integers(0, T, n_bursts):
            length = int(rng.integers(2, 6))
            stop = min(T, start + length)
            pos[start:stop, hand] += rng.normal(0.0, 0.03, (stop - start, 3))
    return clip.upper().replace(positions=pos, source="synth-kinect")


def synth_dataset(config: SynthConfig = SynthConfig()) -> list[Clip]:
    """Every clip of `config`: emotions x behaviours x subjects x takes, in that nesting order."""
    return [
        synth_clip(e, b, subject=s, take=k, seed=config.seed, duration_s=config.duration_s, fps=config.fps)
        for e in config.emotions for b in config.behaviours for s in config.subjects for k in config.takes
    ]
