"""load_clip: dispatch by suffix, rig detection, errors."""

from __future__ import annotations

import numpy as np
import pytest

import emosim.data.kinect
import emosim.data.mvnx
from emosim.data.bvh import read_bvh, write_clip_bvh
from emosim.data.clip import Clip
from emosim.data.loaders import LABELLERS, RIGS, SUFFIXES, detect_rig, load_bvh, load_clip, register_labeller
from emosim.errors import ConfigError, DataError, ParseError
from test_bvh import GOLDEN, rigid_clip


def test_npz_round_trip(tmp_path):
    clip = rigid_clip(seed=5)
    path = clip.save(tmp_path / "c.npz")
    back = load_clip(path)
    np.testing.assert_array_equal(back.positions, clip.positions)
    assert (back.emotion, back.behaviour) == ("joy", "walk")


def test_bvh_written_from_a_clip_is_detected_as_emosim_and_canonical(tmp_path):
    clip = rigid_clip(seed=6).canonicalise()
    path = write_clip_bvh(tmp_path / "c.bvh", clip)
    assert detect_rig(read_bvh(path)).name == "emosim"
    back = load_clip(path)
    assert back.source == str(path) and back.emotion is None  # BVH carries no labels
    assert np.abs(back.positions - clip.positions).max() < 1e-3


def test_a_registered_labeller_labels_the_files_of_its_rig_only(tmp_path, monkeypatch):
    path = write_clip_bvh(tmp_path / "c.bvh", rigid_clip(seed=6).canonicalise())
    seen = []

    def labeller(clip, where):
        seen.append(where)
        return clip.replace(emotion="pride", take=7)

    monkeypatch.delitem(LABELLERS, "emosim", raising=False)  # the registry is restored after the test
    register_labeller("emosim", labeller)
    back = load_clip(path)
    assert (back.emotion, back.take) == ("pride", 7) and seen == [path]
    assert load_clip(path, rig="infer").emotion is None, "an inferred rig is no dataset's: no labeller"
    assert "bandai" in LABELLERS, "emosim.data registers the Bandai labeller on import"
    with pytest.raises(DataError, match="unknown rig 'mixamo'; expected one of bandai, cmu, xsens, emosim"):
        register_labeller("mixamo", labeller)


def test_load_bvh_can_skip_canonicalising(tmp_path):
    clip = rigid_clip(seed=7)  # starts at x = 0 but not canonical (floor, heading)
    path = write_clip_bvh(tmp_path / "c.bvh", clip, unit="m")
    raw = load_bvh(path, canonicalise=False)
    assert np.abs(raw.positions - clip.positions).max() < 1e-3
    assert np.abs(load_bvh(path).positions - clip.canonicalise().positions).max() < 1e-3


def test_unknown_suffix_lists_supported(tmp_path):
    path = tmp_path / "motion.fbx"
    path.write_text("x")
    with pytest.raises(DataError, match=r"unsupported file type '\.fbx'; expected one of \.npz, \.bvh, \.mvnx, \.csv"):
        load_clip(path)
    assert SUFFIXES == (".npz", ".bvh", ".mvnx", ".csv")


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        load_clip(tmp_path / "nope.bvh")


def test_bvh_options_refused_for_other_formats(tmp_path):
    path = rigid_clip().save(tmp_path / "c.npz")
    with pytest.raises(DataError, match="apply to .bvh files only"):
        load_clip(path, rig="cmu")


def test_unknown_rig_name_lists_rigs(tmp_path):
    path = write_clip_bvh(tmp_path / "c.bvh", rigid_clip())
    with pytest.raises(ConfigError, match="unknown rig 'mixamo'; expected one of bandai, cmu, emosim, xsens"):
        load_clip(path, rig="mixamo")
    assert RIGS == ("bandai", "cmu", "xsens", "emosim")


def test_unknown_skeleton_names_the_rigs(tmp_path):
    path = tmp_path / "golden.bvh"
    path.write_text(GOLDEN)
    with pytest.raises(DataError, match="known rigs are bandai, cmu, xsens, emosim"):
        load_clip(path)


def test_malformed_bvh_raises_parse_error_with_path(tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_text(GOLDEN.replace("Frames: 2", "Frames: 5"))
    with pytest.raises(ParseError) as info:
        load_clip(path)
    assert info.value.path == str(path) and info.value.line is not None


@pytest.mark.parametrize("suffix,module,func", [(".mvnx", emosim.data.mvnx, "load_mvnx"),
                                                (".csv", emosim.data.kinect, "load_kinect_csv")])
def test_dispatch_to_mvnx_and_kinect(tmp_path, monkeypatch, suffix, module, func):
    calls = []
    sentinel = rigid_clip(seed=8)

    def fake(path, *args, **kwargs):
        calls.append(path)
        return sentinel

    monkeypatch.setattr(module, func, fake)
    path = tmp_path / f"take{suffix}"
    path.write_text("stub")
    assert load_clip(path) is sentinel
    assert calls == [path]


def test_loaded_clip_is_a_clip(tmp_path):
    path = write_clip_bvh(tmp_path / "c.bvh", rigid_clip(seed=9), unit="inch")
    clip = load_clip(path)
    assert isinstance(clip, Clip) and clip.view == "full" and clip.n_frames == 40
