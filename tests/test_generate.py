"""Generation mode: any length, any PB, finite clips through the encoder; Case 1 on synthetic walks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from emosim.constants import EMOTIONS
from emosim.errors import ConfigError, ShapeError
from emosim.model.config import fast
from emosim.model.generate import generate, generate_features, pb_targets
from emosim.model.train import train

from rnnpb_toy import toy_clip


@pytest.fixture(scope="module")
def model():
    clips = [toy_clip(e, "walk", seconds=1.0, fps=30.0) for e in EMOTIONS]
    return train(clips, fast().with_(hidden=10, epochs=30, alpha_start=5, alpha_ramp=20)).model


def test_generates_any_length_at_any_rate(model):
    for seconds in (0.5, 4.0):
        clip = generate(model, model.pb[0], seconds)
        assert clip.n_frames == int(round(seconds * 30)) + 1 and clip.fps == 30.0
        assert clip.positions.shape[1:] == (26, 3) and np.isfinite(clip.positions).all()
        assert clip.behaviour == "walk" and clip.emotion in EMOTIONS
    up = generate(model, model.pb[0], 1.0, out_fps=120.0)
    assert up.fps == 120.0 and up.n_frames == 121


def test_generation_is_deterministic_and_depends_on_pb(model):
    a = generate_features(model, model.pb[0], 20)
    b = generate_features(model, model.pb[0], 20)
    c = generate_features(model, np.array([0.5, 0.5]), 20, init=a[:1])
    assert np.array_equal(a, b)
    assert not np.allclose(a[1:], c[1:])
    assert np.array_equal(c[0], a[0])  # starts from the given frame


def test_default_start_is_the_own_pose_or_the_parents_blend(model):
    from emosim.model.generate import start_features

    names, cents = model.centroids()
    first = {n: model.initial_features[model.emotions.index(n)] for n in names}
    for n, c in zip(names, cents):  # a trained PB starts from its own training start pose
        assert np.allclose(start_features(model, c)[0], first[n])
    for name, pb in pb_targets(model, "midpoints"):  # a midpoint from the blend of its parents'
        a, b = name.split("+")
        assert np.allclose(start_features(model, pb)[0], 0.5 * (first[a] + first[b])), name
    quarter = 0.75 * cents[0] + 0.25 * cents[1]
    assert np.allclose(start_features(model, quarter)[0], 0.75 * first[names[0]] + 0.25 * first[names[1]])
    assert np.allclose(generate_features(model, pb, 3)[0], start_features(model, pb)[0], atol=1e-6)  # float32 net


def test_initial_clip_frames_are_kept(model):
    init = toy_clip("joy", "walk", seconds=0.2, fps=30.0)
    f = generate_features(model, model.pb[0], 15, init=init)
    assert np.allclose(f[: init.n_frames], model.encoder.encode(init))


def test_pb_targets(model):
    trained = pb_targets(model, "trained")
    mids = pb_targets(model, "midpoints")
    assert [n for n, _ in trained] == list(EMOTIONS)
    assert len(mids) == 10
    name, pb = dict(trained)["joy"], dict(trained)["sadness"]
    assert np.allclose(dict(mids)["joy+sadness"], 0.5 * (name + pb))
    assert pb_targets(model, "0.2,0.7")[0][1].tolist() == [0.2, 0.7]
    with pytest.raises(ConfigError, match="expected 2 values"):
        pb_targets(model, "0.2,0.7,0.1")
    with pytest.raises(ConfigError, match="unknown PB spec"):
        pb_targets(model, "joyful")
    with pytest.raises(ShapeError):
        generate_features(model, np.array([0.5]), 5)


@pytest.mark.slow
def test_case1_walks_stay_on_their_attractor():
    """10 s closed-loop walks from each trained PB (synthetic 120 Hz data) stay finite and near training speed."""
    from emosim.data.synth import synth_clip
    from emosim.model.case_studies import closed_loop_report, midpoint_report

    torch.set_num_threads(1)
    clips = [synth_clip(e, "walk", take=k) for e in EMOTIONS for k in (0, 1)]
    model = train(clips, fast()).model
    report = closed_loop_report(model, clips, seconds=10.0)
    for name, r in report.items():
        assert r["finite"], name
        ref = r["training"]["speed_mps"]
        assert abs(r["generated"]["speed_mps"] - ref) < 0.35 * ref, (name, r)
        # a walk is a limit cycle: its limbs still move in the tenth second (measured 0.83-1.01 of training)
        assert len(r["motion_energy_mps"]["generated_by_second"]) == 10
        assert r["energy_last_second_ratio"] > 0.5, (name, r["motion_energy_mps"])
    mids = midpoint_report(model, 5.0, out_fps=120.0)
    # Goal: all 10. The `fast` preset (interval prior on) measured 10 of 10 on each of seeds 0-9;
    # one may flip on another BLAS, so this guards at 9 (without the prior it was 85 of 100).
    assert sum(m["n_between"] >= 2 for m in mids.values()) >= 9


def test_generated_skeletons_are_rigid(model):
    from emosim.data.skeleton import bone_length_cv, bone_lengths

    loose = generate(model, np.array([0.4, 0.6]), 2.0, rigid=False, foot_lock=False)
    rigid = generate(model, np.array([0.4, 0.6]), 2.0, foot_lock=False)
    assert bone_length_cv(rigid.positions) < 1e-9 < bone_length_cv(loose.positions)
    assert np.allclose(bone_lengths(rigid.positions)[0], model.bone_lengths_m)
    assert np.allclose(rigid.positions[:, 0], loose.positions[:, 0])  # the root is kept
    locked = generate(model, np.array([0.4, 0.6]), 2.0, out_fps=60.0)  # the legs solved again: still exact
    assert np.allclose(bone_lengths(locked.positions), model.bone_lengths_m[None], atol=1e-9)


def test_enforce_bone_lengths_upper_view():
    from emosim.data.skeleton import bone_lengths
    from emosim.model.generate import enforce_bone_lengths

    up = toy_clip("joy", "stand", seconds=0.3, view="upper")
    target = bone_lengths(up.positions)[0] * 1.1
    fixed = enforce_bone_lengths(up.positions, target)
    assert np.allclose(bone_lengths(fixed), target[None])
    assert np.allclose(fixed[:, 2], up.positions[:, 2])  # T8, the upper view's root
