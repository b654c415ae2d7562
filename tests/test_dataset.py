"""Dataset: sequence protocol, label sets, filters, take splits, unique names, save / from_dir."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.data import Clip
from emosim.data.dataset import SUMMARY_COLUMNS, Dataset
from emosim.data.kinect import write_kinect_csv
from emosim.data.mvnx import write_mvnx
from emosim.errors import DataError
from fk_clips import fk_clip


def _clips() -> list[Clip]:
    clips = []
    seed = 0
    for subject in ("s2", "s1"):
        for emotion in ("sadness", "joy"):
            for behaviour in ("walk", "stand"):
                for take in (0, 1, 2):
                    seed += 1
                    clips.append(fk_clip(seed=seed, n_frames=6, fps=60, emotion=emotion, behaviour=behaviour,
                                         subject=subject, take=take))
    return clips


@pytest.fixture(scope="module")
def ds() -> Dataset:
    return Dataset(_clips())


def test_sequence_protocol(ds):
    clips = _clips()
    assert len(ds) == len(clips) == 24
    assert [c.name for c in ds] == [c.name for c in clips]
    np.testing.assert_array_equal(ds[5].positions, clips[5].positions)
    part = ds[2:5]
    assert isinstance(part, Dataset) and [c.name for c in part] == [c.name for c in clips[2:5]]
    assert ds["s1_joy_stand_01"].subject == "s1"
    with pytest.raises(KeyError, match="no clip named 'nobody'"):
        ds["nobody"]
    with pytest.raises(DataError, match="Dataset item 1: expected a Clip, got str"):
        Dataset([clips[0], "x"])


def test_label_sets_are_sorted_and_unique(ds):
    assert ds.emotions == ("joy", "sadness")
    assert ds.behaviours == ("stand", "walk")
    assert ds.subjects == ("s1", "s2")
    assert ds.takes == (0, 1, 2)
    assert Dataset().emotions == () and len(Dataset()) == 0


def test_select_by_value_and_collection(ds):
    joy = ds.select(emotion="joy")
    assert len(joy) == 12 and joy.emotions == ("joy",)
    sub = ds.select(emotion=["joy", "sadness"], behaviour="walk", subject={"s1"}, take=(0, 2))
    assert len(sub) == 4
    assert all(c.behaviour == "walk" and c.subject == "s1" and c.take in (0, 2) for c in sub)
    assert len(ds.select(emotion="anger")) == 0  # valid label, absent from the data
    assert len(ds.select()) == len(ds)


def test_select_view(ds):
    mixed = Dataset(list(ds)[:3] + [c.upper() for c in list(ds)[3:5]])
    assert len(mixed.select(view="upper")) == 2 and len(mixed.select(view="full")) == 3
    assert len(mixed.select(view=("full", "upper"))) == 5


@pytest.mark.parametrize("kwargs, message", [
    ({"emotion": "happy"}, "unknown emotion 'happy'; expected one of joy, sadness, fear, anger, pride"),
    ({"emotion": ["joy", "angry"]}, "unknown emotion 'angry'"),
    ({"behaviour": "run"}, "unknown behaviour 'run'; expected one of stand, walk"),
    ({"view": "side"}, "unknown view 'side'; expected one of full, upper"),
])
def test_select_unknown_labels(ds, kwargs, message):
    with pytest.raises(DataError, match=message):
        ds.select(**kwargs)


def test_split_by_take(ds):
    train, test = ds.split(2)
    assert test.takes == (2,) and train.takes == (0, 1)
    assert len(train) + len(test) == len(ds)
    assert sorted(train.names + test.names) == sorted(ds.names)
    train, test = ds.split([0, 1])
    assert test.takes == (0, 1) and train.takes == (2,)
    with pytest.raises(DataError, match=r"take\(s\) 7 not in the dataset; takes are 0, 1, 2"):
        ds.split(7)


def test_duplicate_ids_are_kept_with_unique_names(tmp_path):
    a = fk_clip(seed=1, n_frames=4, emotion="joy", behaviour="walk", subject="s1", take=0)
    b = fk_clip(seed=2, n_frames=4, emotion="joy", behaviour="walk", subject="s1", take=0)
    c = fk_clip(seed=3, n_frames=4, emotion="joy", behaviour="walk", subject="s1", take=0)
    dup = Dataset([a, b, c])
    assert len(dup) == 3 and len(set(dup.names)) == 3
    assert dup.names[0] == a.name and dup.names[1:] == (f"{a.name}-2", f"{a.name}-3")
    paths = dup.save(tmp_path)
    assert len({p.name for p in paths}) == 3
    back = Dataset.from_dir(tmp_path)
    assert len(back) == 3
    got = sorted(float(c.positions.sum()) for c in back)
    assert got == sorted(float(c.positions.sum()) for c in (a, b, c))


def test_save_then_from_dir_round_trip(tmp_path, ds):
    paths = ds.save(tmp_path / "out")
    assert sorted(p.name for p in paths) == sorted(f"{n}.npz" for n in ds.names)
    assert not list((tmp_path / "out").glob(".*"))  # no temporary files left behind
    back = Dataset.from_dir(tmp_path / "out")
    assert sorted(back.names) == sorted(ds.names)
    for name in ds.names:
        np.testing.assert_array_equal(back[name].positions, ds[name].positions)
        assert back[name].fps == ds[name].fps and back[name].take == ds[name].take
    assert len(Dataset.from_dir(tmp_path / "out", pattern="s1_*")) == 12


def test_from_dir_reads_mvnx_and_csv_with_labels_from_names(tmp_path):
    clip = fk_clip(seed=4, n_frames=8, fps=30, emotion="pride", behaviour="stand", subject="s3", take=4)
    write_mvnx(tmp_path / f"{clip.name}.mvnx", clip)
    write_kinect_csv(tmp_path / "s3_fear_walk_01.csv", clip)
    (tmp_path / "notes.txt").write_text("ignored: not a clip suffix")
    ds = Dataset.from_dir(tmp_path)
    assert len(ds) == 2
    full, upper = ds.select(view="full")[0], ds.select(view="upper")[0]
    assert (full.emotion, full.behaviour, full.subject, full.take) == ("pride", "stand", "s3", 4)
    np.testing.assert_allclose(full.positions, clip.positions, atol=1e-5)
    assert (upper.emotion, upper.behaviour, upper.take) == ("fear", "walk", 1) and upper.n_frames == 8


def test_from_dir_errors(tmp_path):
    (tmp_path / "readme.txt").write_text("no clips here")
    with pytest.raises(DataError, match=f"{tmp_path}: no clip files matching '\\*'; supported suffixes are .npz, .bvh, .mvnx, .csv"):
        Dataset.from_dir(tmp_path)
    with pytest.raises(DataError, match="not a folder"):
        Dataset.from_dir(tmp_path / "readme.txt")
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError, match="broken.npz"):
        Dataset.from_dir(tmp_path)


def test_summary_rows(ds):
    rows = ds.summary()
    assert len(rows) == len(ds) and len(SUMMARY_COLUMNS) == 6
    assert rows[0] == (ds[0].emotion, ds[0].behaviour, ds[0].subject, ds[0].take, 6, 60.0)
    unlabelled = Dataset([fk_clip(n_frames=3)]).summary()[0]
    assert unlabelled[:2] == ("", "")


def test_synthetic_dataset():
    from emosim.data import synth

    config = synth.SynthConfig(emotions=("joy", "sadness"), behaviours=("walk",), subjects=synth.SynthConfig().subjects[:1],
                               takes=(0, 1), duration_s=0.5, fps=30.0, seed=3)
    ds = Dataset.synthetic(config)
    assert len(ds) == 4 and ds.emotions == ("joy", "sadness") and ds.takes == (0, 1)
    again = Dataset.synthetic(config)
    for a, b in zip(ds, again):
        np.testing.assert_array_equal(a.positions, b.positions)
    train, test = ds.split(1)
    assert len(train) == len(test) == 2
