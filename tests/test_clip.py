"""Clip validation, views, resampling, canonicalisation and .npz round trip."""

from __future__ import annotations

import numpy as np
import pytest

from emosim import constants as C
from emosim.data import Clip
from emosim.data.skeleton import bone_length_cv, heading_angles, rotation_z
from emosim.errors import DataError, ShapeError


def _standing_pose() -> np.ndarray:
    """A crude standing person facing +X (left = +Y), metres, toes on z = 0."""
    p = {
        "Pelvis": (0, 0, 0.95), "L5": (0, 0, 1.02), "L3": (0, 0, 1.1), "T12": (0, 0, 1.18), "T8": (0, 0, 1.28),
        "Neck": (0, 0, 1.48), "Head": (0, 0, 1.56), "HeadTop": (0, 0, 1.75),
        "RightShoulder": (0, -0.05, 1.42), "RightUpperArm": (0, -0.18, 1.42), "RightForearm": (0, -0.2, 1.12),
        "RightHand": (0.02, -0.2, 0.86), "RightHandTip": (0.03, -0.2, 0.7),
        "LeftShoulder": (0, 0.05, 1.42), "LeftUpperArm": (0, 0.18, 1.42), "LeftForearm": (0, 0.2, 1.12),
        "LeftHand": (0.02, 0.2, 0.86), "LeftHandTip": (0.03, 0.2, 0.7),
        "RightUpperLeg": (0, -0.09, 0.92), "RightLowerLeg": (0.01, -0.1, 0.5), "RightFoot": (0, -0.1, 0.08),
        "RightToe": (0.14, -0.1, 0.0),
        "LeftUpperLeg": (0, 0.09, 0.92), "LeftLowerLeg": (0.01, 0.1, 0.5), "LeftFoot": (0, 0.1, 0.08),
        "LeftToe": (0.14, 0.1, 0.0),
    }
    return np.array([p[n] for n in C.JOINT_NAMES], dtype=float)


@pytest.fixture
def walk_clip() -> Clip:
    """A rigid standing pose translated along +X at 1 m/s for 2 s at 60 fps."""
    t = np.arange(121) / 60.0
    pos = _standing_pose()[None] + np.stack([t, 0 * t, 0 * t], axis=1)[:, None, :]
    return Clip(pos, fps=60, emotion="joy", behaviour="walk", subject="s1", take=2, source="test")


def test_shape_and_label_errors():
    with pytest.raises(ShapeError, match=r"expected shape \(T, 26, 3\) or \(T, 9, 3\), got \(5, 25, 3\)"):
        Clip(np.zeros((5, 25, 3)), fps=30)
    with pytest.raises(DataError, match="unknown emotion 'happy'; expected one of joy, sadness"):
        Clip(np.zeros((2, 26, 3)), fps=30, emotion="happy")
    with pytest.raises(DataError, match="behaviour"):
        Clip(np.zeros((2, 26, 3)), fps=30, behaviour="run")
    with pytest.raises(DataError, match="fps"):
        Clip(np.zeros((2, 26, 3)), fps=0)


def test_nan_is_refused():
    pos = np.zeros((3, 26, 3))
    pos[1, 4, 2] = np.nan
    with pytest.raises(DataError, match="frame 1, joint 4"):
        Clip(pos, fps=30)


def test_positions_are_read_only(walk_clip):
    with pytest.raises(ValueError):
        walk_clip.positions[0, 0, 0] = 1.0


def test_views(walk_clip):
    assert walk_clip.flat.shape == (121, 78)
    up = walk_clip.upper()
    assert up.view == "upper" and up.positions.shape == (121, 9, 3)
    np.testing.assert_array_equal(up.positions[:, 2], walk_clip.positions[:, C.joint_index("T8")])
    assert walk_clip.duration_s == pytest.approx(2.0)


def test_save_load_round_trip(tmp_path, walk_clip):
    path = walk_clip.save(tmp_path / "sub" / "clip.npz")
    back = Clip.load(path)
    np.testing.assert_array_equal(back.positions, walk_clip.positions)
    assert (back.fps, back.emotion, back.behaviour, back.subject, back.take) == (60.0, "joy", "walk", "s1", 2)
    assert not list(path.parent.glob(".*")), "no temporary files left behind"


def _alternating_contacts(n: int) -> np.ndarray:
    """(n, 4) stance flags that change every 10 frames, heel and ball of a foot together."""
    right = (np.arange(n) // 10) % 2 == 0
    return np.stack([right, right, ~right, ~right], axis=1)


def test_contacts_round_trip_resample_and_slice(tmp_path, walk_clip):
    flags = _alternating_contacts(walk_clip.n_frames)
    clip = walk_clip.replace(contacts=flags)
    assert not clip.contacts.flags.writeable
    back = Clip.load(clip.save(tmp_path / "c.npz"))
    np.testing.assert_array_equal(back.contacts, flags)
    up = clip.resample(120)  # each new frame takes the nearest old frame's label
    np.testing.assert_array_equal(up.contacts[::2], flags)
    np.testing.assert_array_equal(clip.resample(30).contacts, flags[::2])
    part = clip.frames(5, 25)
    assert part.n_frames == 20 and np.array_equal(part.contacts, flags[5:25])
    assert clip.upper().contacts is None  # the upper view has no feet
    assert clip.canonicalise().contacts is not None
    with pytest.raises(DataError, match=r"contacts of clip test: got shape \(3, 4\)"):
        walk_clip.replace(contacts=flags[:3])


def test_a_file_without_contacts_loads(tmp_path, walk_clip):
    """Clips saved before `contacts` existed have no such array: they load with contacts None."""
    old = tmp_path / "old.npz"
    np.savez(old, format_version=np.int64(1), positions=walk_clip.positions, fps=np.float64(60.0),
             emotion=np.str_("joy"), behaviour=np.str_("walk"), subject=np.str_("s1"), take=np.int64(2),
             source=np.str_("old"))
    back = Clip.load(old)
    assert back.contacts is None and back.emotion == "joy"
    assert "contacts" not in np.load(walk_clip.save(tmp_path / "none.npz")).files


def test_load_errors(tmp_path):
    with pytest.raises(DataError, match="no such clip file"):
        Clip.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, something=np.zeros(3))
    with pytest.raises(DataError, match="missing fps, positions"):
        Clip.load(bad)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(DataError, match="junk.npz: cannot read clip"):
        Clip.load(junk)


def test_resample_keeps_duration_and_linear_motion(walk_clip):
    r = walk_clip.resample(120)
    assert r.fps == 120 and r.n_frames == 241
    assert r.duration_s == pytest.approx(walk_clip.duration_s)
    pelvis_x = r.positions[:, 0, 0]
    np.testing.assert_allclose(pelvis_x, np.arange(241) / 120.0, atol=1e-12)
    down = walk_clip.resample(30)
    np.testing.assert_allclose(down.positions, walk_clip.positions[::2], atol=1e-12)


def test_canonicalise_faces_x_starts_at_origin_floor_zero(walk_clip):
    rot = rotation_z(np.radians(130))
    moved = walk_clip.positions @ rot.T + np.array([3.0, -2.0, 0.4])
    clip = walk_clip.replace(positions=moved).canonicalise()
    assert heading_angles(clip.positions[:1])[0] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(clip.positions[0, 0, :2], 0.0, atol=1e-12)
    assert clip.positions[:, list(C.FOOT_INDICES), 2].min() == pytest.approx(0.0, abs=1e-9)
    # The walk went along the subject's forward direction, so it now goes along +X.
    assert clip.positions[-1, 0, 0] == pytest.approx(2.0, abs=1e-9)
    np.testing.assert_allclose(clip.positions, walk_clip.positions, atol=1e-9)
    assert bone_length_cv(clip.positions) < 1e-12


def test_mirrored_swaps_sides_across_the_x_z_plane(walk_clip):
    rng = np.random.default_rng(0)
    clip = walk_clip.replace(positions=walk_clip.positions + rng.normal(0, 0.01, walk_clip.positions.shape))
    m = clip.mirrored()
    L, R = C.JOINT_INDEX["LeftHand"], C.JOINT_INDEX["RightHand"]
    assert np.allclose(m.positions[:, L], clip.positions[:, R] * [1, -1, 1])
    assert np.allclose(m.positions[:, C.JOINT_INDEX["Head"]], clip.positions[:, C.JOINT_INDEX["Head"]] * [1, -1, 1])
    assert np.allclose(m.mirrored().positions, clip.positions)  # an involution
    assert np.allclose(heading_angles(m.positions), -heading_angles(clip.positions), atol=1e-9)
    up = clip.upper()
    assert np.allclose(up.mirrored().positions, m.upper().positions)  # the upper view mirrors the same way
    assert (m.emotion, m.take, m.source) == (clip.emotion, clip.take, "mirrored test")
