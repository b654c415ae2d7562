"""The embedded synthetic data: API, physical sanity, determinism, literature directions."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emosim.constants import BONES, JOINT_INDEX, KINECT_FPS, LABELS, NUM_JOINTS
from emosim.data.clip import Clip
from emosim.data.metrics import emotion_features, foot_contacts, foot_skate_mps
from emosim.data.skeleton import bone_length_cv, bone_lengths, heading_angles, heading_vectors
from emosim.data.synth import (
    STYLES,
    SUBJECTS,
    SYNTH_EMOTIONS,
    BodySpec,
    SynthConfig,
    synth_clip,
    synth_dataset,
    synth_kinect_clip,
)
from emosim.errors import EmosimError

_J = JOINT_INDEX
TAKES = (0, 1, 2)
FEET = [_J[n] for n in ("RightFoot", "RightToe", "LeftFoot", "LeftToe")]


# ----------------------------------------------------------------------------- helpers
def elbow_flexion_deg(clip: Clip) -> float:
    """Mean elbow flexion over both arms and all frames (0 = straight arm), degrees."""
    pos = clip.positions
    out = []
    for side in ("Right", "Left"):
        upper = pos[:, _J[f"{side}UpperArm"]] - pos[:, _J[f"{side}Forearm"]]
        fore = pos[:, _J[f"{side}Hand"]] - pos[:, _J[f"{side}Forearm"]]
        cos = (upper * fore).sum(-1) / np.linalg.norm(upper, axis=-1) / np.linalg.norm(fore, axis=-1)
        out.append(180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return float(np.mean(out))


def cadence_spm(clip: Clip) -> float:
    """Steps per minute from the toe contacts: two steps per stride, stride = time between touch-downs."""
    contact = foot_contacts(clip)[:, [1, 3]]  # RightToe, LeftToe
    strides = []
    for k in range(2):
        onsets = np.flatnonzero(contact[1:, k] & ~contact[:-1, k]) + 1
        if len(onsets) >= 2:
            strides.append(np.diff(onsets).mean() / clip.fps)
    return float(120.0 / np.mean(strides)) if strides else 0.0


def features(clip: Clip) -> dict[str, float]:
    out = emotion_features(clip)
    out["elbow_flex_deg"] = elbow_flexion_deg(clip)
    if clip.behaviour == "walk":
        out["cadence_spm"] = cadence_spm(clip)
    return out


@functools.lru_cache(maxsize=None)
def mean_features(emotion: str, behaviour: str) -> dict[str, float]:
    """Features averaged over the default takes of the middle subject."""
    rows = [features(synth_clip(emotion, behaviour, subject="s2", take=k)) for k in TAKES]
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


# ----------------------------------------------------------------------------- API
def test_subjects_are_bodyspecs_with_distinct_statures():
    assert [s.name for s in SUBJECTS] == ["s1", "s2", "s3"]
    heights = [s.height_m for s in SUBJECTS]
    assert heights == sorted(heights) and len(set(heights)) == 3
    for s in SUBJECTS:
        assert isinstance(s, BodySpec)
        with pytest.raises(dataclasses.FrozenInstanceError):
            s.height_m = 2.0  # type: ignore[misc]
        # the vertical chain adds up to the stature
        chain = (s.ankle_height_m + s.shank_m + s.thigh_m + s.pelvis_above_hip_m + sum(s.spine_m)
                 + s.t8_neck_m + s.neck_head_m + s.head_top_m)
        assert chain == pytest.approx(s.height_m, abs=1e-9)


def test_styles_cover_every_label_but_tired():
    assert set(STYLES) == set(LABELS) - {"tired"} == set(SYNTH_EMOTIONS)


@pytest.mark.parametrize("behaviour", ["stand", "walk"])
def test_clip_shape_labels_and_canonical_frame(behaviour):
    clip = synth_clip("joy", behaviour, subject="s1", take=2, duration_s=2.0, fps=60.0)
    assert clip.positions.shape == (121, NUM_JOINTS, 3)
    assert (clip.fps, clip.emotion, clip.behaviour, clip.subject, clip.take, clip.source) == (60.0, "joy", behaviour, "s1", 2, "synth")
    assert np.allclose(clip.positions[0, _J["Pelvis"], :2], 0.0, atol=1e-9)
    assert heading_vectors(clip.positions[:1])[0] == pytest.approx([1.0, 0.0], abs=1e-9)
    # upright: head top well above the pelvis, about the stature above the floor
    top = clip.positions[:, _J["HeadTop"], 2]
    assert np.all(top > 0.88 * SUBJECTS[0].height_m) and np.all(top < 1.01 * SUBJECTS[0].height_m)


def test_walk_goes_forward_along_x():
    clip = synth_clip("neutral", "walk")
    travel = clip.positions[-1, _J["Pelvis"], :2] - clip.positions[0, _J["Pelvis"], :2]
    assert travel[0] > 4.0
    # facing +X at frame 0 is also walking along +X (within ~1 degree)
    assert abs(travel[1]) < 0.02 * travel[0]


@pytest.mark.parametrize("bad, match", [
    (dict(emotion="happy"), "happy"),
    (dict(emotion="tired"), "tired"),
    (dict(behaviour="run"), "run"),
    (dict(subject="s9"), "s9"),
    (dict(duration_s=0.0), "duration"),
    (dict(fps=-1.0), "fps"),
])
def test_bad_arguments_raise_clear_errors(bad, match):
    kwargs = dict(emotion="joy", behaviour="walk") | bad
    with pytest.raises(EmosimError, match=match):
        synth_clip(**kwargs)


def test_determinism_and_take_variation():
    a = synth_clip("anger", "walk", take=1, seed=3)
    b = synth_clip("anger", "walk", take=1, seed=3)
    assert np.array_equal(a.positions, b.positions)
    assert not np.allclose(a.positions, synth_clip("anger", "walk", take=2, seed=3).positions)
    assert not np.allclose(a.positions, synth_clip("anger", "walk", take=1, seed=4).positions)
    stand = synth_clip("anger", "stand", take=1, seed=3)
    assert not np.allclose(stand.positions, synth_clip("anger", "stand", take=0, seed=3).positions)


def test_frame_rate_samples_the_same_motion():
    hi = synth_clip("pride", "walk", duration_s=2.0, fps=120.0)
    lo = synth_clip("pride", "walk", duration_s=2.0, fps=30.0)
    assert np.allclose(hi.positions[::4], lo.positions, atol=1e-9)


# ----------------------------------------------------------------------------- physics
@pytest.mark.parametrize("behaviour", ["stand", "walk"])
@pytest.mark.parametrize("emotion", SYNTH_EMOTIONS)
def test_physically_sane(emotion, behaviour):
    clip = synth_clip(emotion, behaviour, subject="s3", take=1)
    pos = clip.positions
    assert bone_length_cv(pos) < 1e-9
    assert foot_skate_mps(clip) < 0.02
    feet_z = pos[:, FEET, 2]
    assert feet_z.min() >= -1e-3
    # some foot point is on the floor in every frame (no flight phase in walking)
    assert np.all(feet_z.min(axis=1) < 0.02)
    # stance toe exactly on the floor
    toe_z = pos[:, [_J["RightToe"], _J["LeftToe"]], 2]
    assert np.all(toe_z.min(axis=0) < 1e-6)
    # knees bend forward: the knee is ahead of the hip-ankle line in the walking direction
    for side in ("Right", "Left"):
        hip, knee, ankle = (pos[:, _J[f"{side}{n}"]] for n in ("UpperLeg", "LowerLeg", "Foot"))
        mid = (hip + ankle) / 2.0
        assert np.mean(knee[:, 0] - mid[:, 0] >= -1e-6) > 0.99


def test_public_names_import():
    import emosim.data.synth as synth

    for name in synth.__all__:
        assert getattr(synth, name) is not None


def test_stance_foot_is_planted_exactly():
    """While the ball of a foot is on the floor it does not move at all."""
    clip = synth_clip("joy", "walk", subject="s1", take=1)
    for name in ("RightToe", "LeftToe"):
        toe = clip.positions[:, _J[name]]
        down = toe[:, 2] < 1e-9
        starts = np.flatnonzero(down & ~np.r_[False, down[:-1]])
        assert len(starts) >= 3  # several footsteps in 5 s
        for a in starts:
            b = a + np.argmax(~down[a:]) if (~down[a:]).any() else len(down)
            assert b - a > 10
            assert np.abs(toe[a:b, :2] - toe[a, :2]).max() < 1e-9


@pytest.mark.parametrize("behaviour", ["stand", "walk"])
def test_looks_like_a_person(behaviour):
    """Head on top, hands below the shoulders, feet under the body, knees above the feet."""
    for emotion in SYNTH_EMOTIONS:
        pos = synth_clip(emotion, behaviour, subject="s2", take=0, duration_s=2.0).positions
        z = pos[:, :, 2]
        assert np.all(z.argmax(axis=1) == _J["HeadTop"])
        # legs never cross: left knee and ankle stay left of the right ones
        for joint in ("LowerLeg", "Foot"):
            assert np.all(pos[:, _J[f"Left{joint}"], 1] - pos[:, _J[f"Right{joint}"], 1] > 0.04)
        for side in ("Right", "Left"):
            assert np.all(z[:, _J[f"{side}Hand"]] < z[:, _J[f"{side}UpperArm"]])
            # the shank never swings up past ~66 degrees from vertical
            assert np.all(z[:, _J[f"{side}LowerLeg"]] - z[:, _J[f"{side}Foot"]] > 0.4 * SUBJECTS[1].shank_m)
            lateral = np.abs(pos[:, _J[f"{side}Foot"], 1] - pos[:, _J["Pelvis"], 1])
            assert lateral.max() < 0.25
            # toes turned out a little, never in
            foot = pos[:, _J[f"{side}Toe"], :2] - pos[:, _J[f"{side}Foot"], :2]
            toe_yaw = np.degrees(np.arctan2(foot[:, 1], foot[:, 0]) - heading_angles(pos))  # relative to the body
            assert 0.0 < (1.0 if side == "Left" else -1.0) * np.median(toe_yaw) < 20.0
            # the right joints are on the right (-Y in the body frame, which faces +X)
            sign = -1.0 if side == "Right" else 1.0
            offset = pos[:, _J[f"{side}UpperLeg"], 1] - pos[:, _J["Pelvis"], 1]
            assert np.all(sign * offset > 0.0)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(emotion=st.sampled_from(SYNTH_EMOTIONS), behaviour=st.sampled_from(["stand", "walk"]),
       subject=st.sampled_from(["s1", "s2", "s3"]), take=st.integers(-5, 1000), seed=st.integers(0, 2**31),
       duration_s=st.floats(0.01, 3.0), fps=st.sampled_from([24.0, 30.0, 60.0, 100.0, 120.0]))
def test_invariants_hold_for_any_arguments(emotion, behaviour, subject, take, seed, duration_s, fps):
    clip = synth_clip(emotion, behaviour, subject=subject, take=take, seed=seed, duration_s=duration_s, fps=fps)
    pos = clip.positions
    assert pos.shape == (int(np.floor(duration_s * fps + 1e-9)) + 1, NUM_JOINTS, 3)
    assert np.isfinite(pos).all()
    assert bone_length_cv(pos) < 1e-9
    assert pos[:, FEET, 2].min() >= -1e-6
    assert np.allclose(pos[0, _J["Pelvis"], :2], 0.0, atol=1e-9)


def test_bone_lengths_are_the_subject_spec():
    body = SUBJECTS[1]
    lengths = bone_lengths(synth_clip("fear", "walk", subject="s2").positions)[0]
    bone = {(p, c): L for (p, c), L in zip(BONES, lengths)}
    assert bone[(_J["RightUpperLeg"], _J["RightLowerLeg"])] == pytest.approx(body.thigh_m)
    assert bone[(_J["LeftLowerLeg"], _J["LeftFoot"])] == pytest.approx(body.shank_m)
    assert bone[(_J["RightUpperArm"], _J["RightForearm"])] == pytest.approx(body.upper_arm_m)


@pytest.mark.parametrize("emotion", SYNTH_EMOTIONS)
def test_walking_speed_is_human(emotion):
    for subject in ("s1", "s3"):
        speed = emotion_features(synth_clip(emotion, "walk", subject=subject, take=2))["speed_mps"]
        assert 0.6 <= speed <= 1.8


def test_standing_stays_put():
    for emotion in SYNTH_EMOTIONS:
        clip = synth_clip(emotion, "stand")
        drift = np.linalg.norm(clip.positions[:, _J["Pelvis"], :2], axis=1).max()
        assert drift < 0.12


# ----------------------------------------------------------------------------- literature directions
@pytest.mark.slow
def test_speed_order():
    s = {e: mean_features(e, "walk")["speed_mps"] for e in SYNTH_EMOTIONS}
    assert s["sadness"] < s["fear"] < s["neutral"] < min(s["joy"], s["anger"])


def test_arm_swing_order():
    a = {e: mean_features(e, "walk")["arm_swing_m"] for e in SYNTH_EMOTIONS}
    assert a["joy"] > a["neutral"] > a["sadness"]
    assert a["fear"] < a["neutral"]


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", ["stand", "walk"])
def test_head_pitch_order(behaviour):
    h = {e: mean_features(e, behaviour)["head_pitch_deg"] for e in SYNTH_EMOTIONS}
    assert h["sadness"] > h["neutral"] > h["pride"]
    t = {e: mean_features(e, behaviour)["trunk_pitch_deg"] for e in SYNTH_EMOTIONS}
    assert t["sadness"] > t["neutral"] > t["pride"]


@pytest.mark.parametrize("behaviour", ["stand", "walk"])
def test_fear_flexes_the_elbows(behaviour):
    e = {k: mean_features(k, behaviour)["elbow_flex_deg"] for k in SYNTH_EMOTIONS}
    assert e["fear"] > e["neutral"] + 20.0
    assert e["anger"] > e["neutral"]


def test_cadence_order():
    c = {e: mean_features(e, "walk")["cadence_spm"] for e in SYNTH_EMOTIONS}
    assert c["anger"] > c["neutral"] > c["sadness"]
    assert c["fear"] > c["neutral"]
    # measured cadence is the planned one within a few percent
    assert c["neutral"] == pytest.approx(STYLES["neutral"].cadence_spm, rel=0.06)


def test_standing_movement_differs():
    """Joy and anger move more than sadness and fear when standing."""
    swing = {e: mean_features(e, "stand")["arm_swing_m"] for e in SYNTH_EMOTIONS}
    assert min(swing["joy"], swing["anger"]) > 2.0 * max(swing["sadness"], swing["fear"])


# ----------------------------------------------------------------------------- the data carry the emotion
def _vector(clip: Clip) -> np.ndarray:
    f = features(clip)
    keys = ["speed_mps", "arm_swing_m", "head_pitch_deg", "trunk_pitch_deg", "elbow_flex_deg"]
    return np.array([f[k] for k in keys])


@pytest.mark.slow
@pytest.mark.parametrize("behaviour", ["walk", "stand"])
def test_nearest_centroid_recognises_emotions_on_new_takes(behaviour):
    emotions = SYNTH_EMOTIONS
    train = {e: np.array([_vector(synth_clip(e, behaviour, subject=s, take=k))
                          for s in ("s1", "s2") for k in (0, 1)]) for e in emotions}
    scale = np.concatenate(list(train.values())).std(axis=0) + 1e-9
    centroids = {e: v.mean(axis=0) / scale for e, v in train.items()}
    correct = total = 0
    for e in emotions:
        for s in ("s1", "s3"):
            x = _vector(synth_clip(e, behaviour, subject=s, take=5)) / scale
            guess = min(centroids, key=lambda c: np.linalg.norm(x - centroids[c]))
            correct += guess == e
            total += 1
    assert correct / total >= 0.8


# ----------------------------------------------------------------------------- kinect and dataset
def test_kinect_clip_is_noisy_upper_body():
    k = synth_kinect_clip("sadness", "walk", take=1, duration_s=3.0)
    assert k.positions.shape == (91, 9, 3) and k.fps == KINECT_FPS and k.view == "upper"
    assert np.isfinite(k.positions).all()
    clean = synth_clip("sadness", "walk", take=1, duration_s=3.0, fps=KINECT_FPS).upper()
    err = np.linalg.norm(k.positions - clean.positions, axis=-1)
    assert 0.004 < np.median(err) < 0.03
    # sensor noise makes the bone lengths wobble far more than the clean clip's
    # (whose 9-joint bones are not all rigid: Neck->shoulder spans the clavicle)
    assert bone_length_cv(k.positions) > 2.0 * bone_length_cv(clean.positions)
    # the hands are the noisiest joints (occasional bursts of larger jitter)
    assert err[:, [5, 8]].max() > err[:, [0, 1, 2]].max()
    again = synth_kinect_clip("sadness", "walk", take=1, duration_s=3.0)
    assert np.array_equal(k.positions, again.positions)


def test_dataset_defaults_and_config():
    cfg = SynthConfig()
    assert (len(cfg.emotions), len(cfg.behaviours), len(cfg.subjects), len(cfg.takes)) == (6, 2, 3, 3)
    assert (cfg.duration_s, cfg.fps) == (5.0, 120.0)
    small = SynthConfig(emotions=("joy", "fear"), behaviours=("walk",), subjects=("s2",), takes=2, duration_s=1.0)
    clips = synth_dataset(small)
    assert [(c.emotion, c.take) for c in clips] == [("joy", 0), ("joy", 1), ("fear", 0), ("fear", 1)]
    assert all(c.n_frames == 121 for c in clips)
    with pytest.raises(EmosimError, match="happy"):
        SynthConfig(emotions=("happy",))


@pytest.mark.slow
def test_full_default_dataset():
    clips = synth_dataset()
    assert len(clips) == 6 * 2 * 3 * 3
    assert len({c.name for c in clips}) == len(clips)
    assert all(np.isfinite(c.positions).all() for c in clips)


def test_blend_styles_interpolates_every_parameter():
    import dataclasses

    from emosim.data.synth.emotion_style import STYLES, blend_styles

    assert blend_styles("joy", "sadness", 0.0) == STYLES["joy"]
    assert blend_styles("joy", "sadness", 1.0) == STYLES["sadness"]
    half = blend_styles("joy", "sadness", 0.5)
    for f in dataclasses.fields(half):  # ints in the table (head_pitch_deg=1) blend too
        assert getattr(half, f.name) == pytest.approx(0.5 * (getattr(STYLES["joy"], f.name) + getattr(STYLES["sadness"], f.name)))
    with pytest.raises(EmosimError, match="blend weight 1.5"):
        blend_styles("joy", "sadness", 1.5)


def test_interval_clip_lies_between_its_parents_in_posture():
    from emosim.data.metrics import head_pitch_deg
    from emosim.data.skeleton import bone_length_cv
    from emosim.data.synth import synth_blend_clip

    mid = synth_blend_clip("joy", "sadness", "walk", duration_s=2.0, fps=30.0)
    assert mid.emotion is None and mid.source == "synth-blend:joy+sadness@0.5"
    assert bone_length_cv(mid.positions) < 1e-9
    lo, hi = head_pitch_deg(synth_clip("joy", "walk", duration_s=2.0, fps=30.0)), head_pitch_deg(
        synth_clip("sadness", "walk", duration_s=2.0, fps=30.0))
    assert lo + 0.3 * (hi - lo) < head_pitch_deg(mid) < hi - 0.3 * (hi - lo)


def test_interval_truth_report_counts_pairs():
    from emosim.model.case_studies import interval_truth_report

    rep = interval_truth_report("walk", takes=(0,), duration_s=2.0, fps=30.0)
    assert len(rep["pairs"]) == 10 and rep["takes_total"] == 10
    assert 0 <= rep["expected_ge2"] <= 10
    assert rep["takes_between_ge2"] == sum(p["takes_between_ge2"] for p in rep["pairs"].values())
    # one take: "expected" is that take, so the two counts agree
    assert rep["takes_between_ge2"] == rep["expected_ge2"]
