"""Feature encoding: exact round trip, invariance to where the walk happens, errors."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.data.skeleton import rotation_z
from emosim.errors import DataError, ShapeError
from emosim.model.encoding import Encoder, feature_dim, root_start

from rnnpb_toy import toy_clip


@pytest.mark.parametrize("root", ["velocity", "offset"])
@pytest.mark.parametrize("view", ["full", "upper"])
@pytest.mark.parametrize("behaviour", ["walk", "stand"])
def test_round_trip_is_exact(view, behaviour, root):
    clip = toy_clip("joy", behaviour, seconds=1.0, view=view)
    rot = rotation_z(0.7)
    moved = clip.replace(positions=clip.positions @ rot.T + np.array([1.0, -2.0, 0.0]))
    enc = Encoder.fit([moved], root=root)
    f = enc.encode(moved)
    assert f.shape == (moved.n_frames, feature_dim(view))
    back = enc.decode(f, start=root_start(moved))
    assert np.abs(back.positions - moved.positions).max() < 1e-9


@pytest.mark.parametrize("root", ["velocity", "offset"])
def test_features_are_invariant_to_global_position_and_heading(root):
    clip = toy_clip("anger", "walk", seconds=1.0)
    moved = clip.replace(positions=clip.positions @ rotation_z(-1.3).T + np.array([3.0, 4.0, 0.0]))
    enc = Encoder.fit([clip], root=root)
    assert np.allclose(enc.encode(clip), enc.encode(moved), atol=1e-9)


def test_offset_root_does_not_accumulate_errors():
    """A constant error in the root features drifts without bound as velocity, stays put as offset."""
    from emosim.model.encoding import features_to_positions, raw_features

    clip = toy_clip("fear", "stand", seconds=4.0, fps=30.0)
    for root, grows in (("velocity", True), ("offset", False)):
        f = raw_features(clip.positions, clip.fps, root)
        f[:, -3] += 0.05  # 5 cm/s of forward velocity, or 5 cm of forward offset
        err = np.linalg.norm(features_to_positions(f, clip.fps, "full", root_start(clip), root=root)[:, 0, :2]
                             - clip.positions[:, 0, :2], axis=1)
        if grows:
            # ~5 cm/s for 4 s (along the heading, which the stand turns a little)
            assert err[-1] == pytest.approx(0.05 * (clip.n_frames - 1) / clip.fps, rel=0.05) and err[-1] > 10 * err[3]
        else:
            assert np.allclose(err, 0.05)


def test_fit_statistics_normalise_and_state_dict_round_trip():
    clips = [toy_clip(e, "walk", seconds=1.0) for e in ("joy", "sadness")]
    enc = Encoder.fit(clips)
    f = np.concatenate([enc.encode(c) for c in clips])
    varying = enc.std > 1e-3
    assert np.allclose(f.mean(0), 0, atol=1e-9)
    assert np.allclose(f[:, varying].std(0), 1, atol=1e-6)
    enc2 = Encoder.from_state_dict(enc.state_dict())
    assert np.array_equal(enc2.mean, enc.mean) and enc2.view == enc.view and enc2.fps == enc.fps
    assert enc2.root == "velocity"
    assert Encoder.from_state_dict(Encoder.fit(clips, root="offset").state_dict()).root == "offset"
    old = {k: v for k, v in enc.state_dict().items() if k != "root"}  # checkpoints from before the option
    assert Encoder.from_state_dict(old).root == "velocity"


def test_errors_name_the_problem():
    enc = Encoder.fit([toy_clip("joy", "walk", seconds=0.5, view="upper")])
    with pytest.raises(ShapeError, match=r"\(T, 28\)"):
        enc.decode(np.zeros((4, 79)))
    full = Encoder.fit([toy_clip("joy", "walk", seconds=0.5)])
    with pytest.raises(DataError, match="upper"):
        full.encode(toy_clip("joy", "walk", seconds=0.5, view="upper"))
    with pytest.raises(DataError, match="no clips"):
        Encoder.fit([])
    from emosim.errors import ConfigError

    with pytest.raises(ConfigError, match="'position'.*velocity, offset"):
        Encoder.fit([toy_clip("joy", "walk", seconds=0.5)], root="position")


def test_contact_channels_carry_the_stance_labels():
    from emosim.data.metrics import stance_contacts
    from emosim.data.synth import synth_clip
    from emosim.errors import ConfigError

    walk = synth_clip("joy", "walk", duration_s=1.5, fps=30.0)
    labels = stance_contacts(walk)
    assert labels.any() and not labels.all()
    enc = Encoder.fit([walk], contacts=True)
    assert enc.dim == feature_dim("full", contacts=True) == 83 and enc.pose_dim == 79
    f = enc.encode(walk)
    assert np.array_equal(f[:, 79:], np.where(labels, 1.0, -1.0))  # fixed scaling: -1 off, +1 on
    assert np.array_equal(f[:, :79], Encoder.fit([walk]).encode(walk))  # the pose part is as before
    own = ~labels  # a clip's own contacts win over the labels worked out from its positions
    assert np.array_equal(enc.encode(walk.replace(contacts=own))[:, 79:], np.where(own, 1.0, -1.0))
    back = enc.decode(f)
    assert np.array_equal(back.contacts, labels) and np.abs(back.positions - walk.positions).max() < 1e-9
    assert np.allclose(enc.contact_values(f), labels)
    assert np.allclose(enc.contact_floor_m[[0, 2]], walk.positions[:, [20, 24], 2].min(0), atol=0.01)  # the ankles'
    enc2 = Encoder.from_state_dict(enc.state_dict())
    assert enc2.contacts and np.array_equal(enc2.contact_floor_m, enc.contact_floor_m)
    old = {k: v for k, v in Encoder.fit([walk]).state_dict().items() if k != "contacts"}
    assert not Encoder.from_state_dict(old).contacts and Encoder.from_state_dict(old).dim == 79
    with pytest.raises(ConfigError, match="26-joint view"):
        Encoder.fit([walk.upper()], contacts=True)
