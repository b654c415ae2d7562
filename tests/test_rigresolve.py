"""Rig resolution: shipped maps win, zero-length bones collapse in every map, the rig report and rig files,
unmappable skeletons, and the `emosim data` options that show and save the map."""

from __future__ import annotations

import json

import numpy as np
import pytest

from emosim.cli.main import main
from emosim.constants import JOINT_INDEX, JOINT_NAMES
from emosim.data.bvh import read_bvh, write_bvh, write_clip_bvh
from emosim.data.loaders import RIGS, bvh_to_clip, load_bvh_with_rig, load_clip
from emosim.data.rigmap import RIGS_DIR, JointRule, RigMap, load_rig, load_rig_file, save_rig_file
from emosim.data.rigresolve import collapse_zero_bones, resolve_rig
from emosim.data.rigtree import RigTree
from emosim.data.skeleton import bone_lengths
from emosim.errors import DataError, RigError
from rig_specs import CONVENTIONS, from_named_ends, lafan1, spec_bvh
from test_bvh import rigid_clip
from test_rigmap import XSENS_SPEC

I = JOINT_INDEX


def _cmu(tmp_path, n_frames: int = 20):
    """The CMU database's hierarchy (zero offsets at LHipJoint, LowerBack, Neck, LeftShoulder), cmu units."""
    return write_bvh(tmp_path / "cmu.bvh", spec_bvh(CONVENTIONS["cmu"][0](), "cmu", seed=4, n_frames=n_frames))


# ------------------------------------------------------------ which map
def test_shipped_maps_win_and_infer_is_asked_for_by_name(tmp_path):
    path = write_bvh(tmp_path / "x.bvh", spec_bvh(from_named_ends(XSENS_SPEC), "cm"))
    assert resolve_rig(read_bvh(path)).origin == "detected" and resolve_rig(read_bvh(path)).rig.name == "xsens"
    inferred = resolve_rig(read_bvh(path), "infer")
    assert inferred.origin == "inferred" and inferred.rig.name == "inferred"
    emosim_file = write_clip_bvh(tmp_path / "e.bvh", rigid_clip(seed=2))
    assert resolve_rig(read_bvh(emosim_file)).rig.name == "emosim"


# ---------------------------------------------------- zero-length bones
def test_cmu_map_collapses_zero_length_bones(tmp_path):
    bvh = read_bvh(_cmu(tmp_path))
    tree = RigTree.from_bvh(bvh)
    raw = load_rig("cmu").apply(tree.sample_pos, tree.sample_rot, bvh.names, 1.0, rest_positions=tree.rest_world)
    for joint in ("Neck", "LeftShoulder", "RightShoulder"):  # the shipped rules alone put these on T8
        assert np.abs(raw[:, I[joint]] - raw[:, I["T8"]]).max() < 1e-9
    resolved = resolve_rig(bvh, "cmu")
    assert resolved.rig.rules[I["Neck"]].sources == ("Neck1",)
    assert resolved.rig.rules[I["LeftShoulder"]].kind == "along"
    assert resolved.rig.rules[I["LeftShoulder"]].sources == ("Spine1", "LeftArm")
    assert all(resolved.how[I[j]].startswith("collapsed") for j in ("Neck", "LeftShoulder", "RightShoulder"))
    assert sum(h.startswith("collapsed") for h in resolved.how) == 3
    clip, _, _ = bvh_to_clip(bvh, "cmu")
    lengths = bone_lengths(clip.positions)
    assert lengths.min() > 0.05 and (lengths.std(axis=0) / lengths.mean(axis=0)).max() < 1e-6


def test_cmu_clip_passes_the_retargeters_bone_check(tmp_path):
    from retarget.calibrate import calibrate

    clip = load_clip(_cmu(tmp_path), rig="cmu")
    scales = calibrate(clip).bone_scales  # raised "bone T8->Neck is 0x the model's" before the collapse
    assert np.all((scales > 0.2) & (scales < 4.0))


def test_zero_length_end_points_are_extended(tmp_path):
    spec = [(n, p, (0.0, 0.0, 0.0) if n in ("Head_End", "LeftToe") else o) for n, p, o in XSENS_SPEC]
    bvh = read_bvh(write_bvh(tmp_path / "x.bvh", spec_bvh(from_named_ends(spec), "cm", seed=1)))
    resolved = resolve_rig(bvh, "xsens")
    head_top, toe = resolved.rig.rules[I["HeadTop"]], resolved.rig.rules[I["LeftToe"]]
    assert head_top.kind == "local" and head_top.sources == ("Head",)
    assert np.linalg.norm(head_top.offset_m) == pytest.approx(0.2)
    assert toe.kind == "local" and toe.sources == ("LeftAnkle",)
    clip = bvh_to_clip(bvh, "xsens")[0].canonicalise()
    p = clip.positions[0]  # the rest pose, facing +X: the head top above the head, the toe ahead of the ankle
    assert p[I["HeadTop"], 2] - p[I["Head"], 2] == pytest.approx(0.2, abs=1e-6)
    assert 0.1 < p[I["LeftToe"], 0] - p[I["LeftFoot"], 0] < 0.16 and p[I["LeftToe"], 2] < p[I["LeftFoot"], 2]


def test_a_zero_length_bone_with_nothing_to_interpolate_from_is_refused(tmp_path):
    bvh = read_bvh(_cmu(tmp_path))
    rig = load_rig("cmu")
    rules = list(rig.rules)
    # Neck and Head on Spine1, neither reading a source joint of its own below T8.
    rules[I["Head"]] = JointRule("along", ("Spine1", "Neck"), t=0.5)
    rules[I["HeadTop"]] = JointRule("extend", ("Spine1", "Neck"), k=1.0)
    broken = RigMap(rig.name, tuple(rules))
    with pytest.raises(RigError, match=r"bone T8->Neck has zero length .* no joint below it reads a source joint"):
        collapse_zero_bones(broken, RigTree.from_bvh(bvh), 0.05644, "y", "cmu.bvh")


def test_a_file_without_frames_is_refused(tmp_path):
    bvh = spec_bvh(lafan1(), "cm", n_frames=0)
    for rig in (None, "infer"):
        with pytest.raises(DataError, match=r"no frames \(Frames: 0\); a clip needs at least one"):
            bvh_to_clip(bvh, rig)


# -------------------------------------------------------- report and files
def test_report_names_every_joint_and_how(tmp_path):
    path = write_bvh(tmp_path / "m.bvh", spec_bvh(CONVENTIONS["mixamo"][0](), "cm"))
    resolved = load_bvh_with_rig(path)[1]
    report = resolved.report()
    assert report["origin"] == "inferred" and report["unit"] == "cm" and report["up"] == "y"
    assert [j["joint"] for j in report["joints"]] == list(JOINT_NAMES)
    hows = {j["joint"]: j["how"] for j in report["joints"]}
    assert hows["LeftHand"] == "name" and hows["L3"] == "interpolated" and hows["LeftHandTip"] == "rigid"
    assert json.loads(json.dumps(report)) == report
    line = next(l for l in resolved.report_lines() if l.startswith("LeftUpperArm "))
    assert "<- mixamorig:LeftArm" in line and line.endswith("(name)")


def test_saved_rig_reads_back_to_the_same_clip_and_can_be_edited(tmp_path):
    path = write_bvh(tmp_path / "t.bvh", spec_bvh(CONVENTIONS["truebones"][0](), "inch", "z", seed=3))
    clip, resolved = load_bvh_with_rig(path)
    rig_path = save_rig_file(resolved.rig, tmp_path / "rig.json")
    again = load_rig_file(rig_path)
    assert again.rules == resolved.rig.rules and (again.unit, again.up) == ("inch", "z")
    np.testing.assert_array_equal(load_clip(path, rig=str(rig_path)).positions, clip.positions)
    data = json.loads(rig_path.read_text())
    data["joints"]["LeftHandTip"] = {"local": "lHand", "offset_m": [0.1, 0.0, 0.0]}
    rig_path.write_text(json.dumps(data))
    edited = load_clip(path, rig=str(rig_path))
    changed = np.abs(edited.positions - clip.positions).max(axis=(0, 2)) > 1e-9
    assert [JOINT_NAMES[k] for k in np.flatnonzero(changed)] == ["LeftHandTip"]
    tip = np.linalg.norm(edited.positions[:, I["LeftHandTip"]] - edited.positions[:, I["LeftHand"]], axis=-1)
    np.testing.assert_allclose(tip, 0.1, atol=1e-9)


def test_the_rig_folder_holds_the_registered_rigs():
    assert {p.stem for p in RIGS_DIR.glob("*.json")} == set(RIGS)


@pytest.mark.parametrize("name", sorted(RIGS))
def test_every_shipped_rig_file_round_trips_through_save(tmp_path, name):
    rig = load_rig(name)
    back = load_rig_file(save_rig_file(rig, tmp_path / f"{name}.json"))
    assert (back.rules, back.detect, back.unit, back.up) == (rig.rules, rig.detect, rig.unit, rig.up)
    assert [p.name for p in tmp_path.iterdir()] == [f"{name}.json"]  # no temporary left beside it


# ---------------------------------------------------------- unmappable
def _without(spec, prefix):
    gone: set[str] = set()
    out = []
    for n, p, o in spec:
        if (n or "").startswith(prefix) or p in gone:
            gone.add(n or p)
            continue
        out.append((n, p, o))
    return out


@pytest.mark.parametrize("spec,words", [
    (_without(lafan1(), "RightUpLeg"), "by the names it lacks a leg"),
    (_without(_without(lafan1(), "RightUpLeg"), "LeftUpLeg"), "by the names it lacks both legs"),
    (_without(lafan1(), "Neck"), "by the names it lacks a head"),
    ([(n, "Hips" if p == "Spine2" else p, o) for n, p, o in lafan1() if n not in ("Spine", "Spine1", "Spine2")],
     "the arms and the legs branch from the same joint (Hips): there is no spine"),
    ([("root", None, (0.0, 0.0, 0.0)), ("a", "root", (0.0, 0.5, 0.0)), (None, "a", (0.0, 0.5, 0.0))],
     "it has 1 limb(s) (ending at a_End); a human skeleton has five"),
], ids=["one leg", "no legs", "no head", "no spine", "a stick"])
def test_unmappable_skeletons_say_what_is_missing(tmp_path, spec, words):
    path = write_bvh(tmp_path / "odd.bvh", spec_bvh(spec, "cm"))
    with pytest.raises(RigError) as info:
        load_clip(path)
    message = str(info.value)
    assert words in message and str(path) in message and "known rigs are bandai, cmu, xsens, emosim" in message
    assert "\n" not in message


# ----------------------------------------------------------------- CLI
def test_inspect_prints_the_rig_report(tmp_path, capsys):
    path = write_bvh(tmp_path / "mb.bvh", spec_bvh(CONVENTIONS["motionbuilder19"][0](), "cm"))
    assert main(["data", "inspect", str(path), "--rig-report"]) == 0
    out = capsys.readouterr().out
    assert "rig inferred (inferred from the skeleton); unit cm, up y" in out
    lines = [l for l in out.splitlines() if " <- " in l]
    assert [l.split()[0] for l in lines] == list(JOINT_NAMES)
    assert any(l.startswith("LeftToe ") and "LeftAnkle_End" in l and l.endswith("(end site)") for l in lines)
    assert main(["data", "inspect", str(path), "--rig-report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["rig"]
    assert report["joints"][I["LeftUpperArm"]] == {"joint": "LeftUpperArm", "rule": "LeftShoulder", "how": "name"}


def test_convert_saves_the_rig_and_reads_it_back(tmp_path, capsys):
    path = write_bvh(tmp_path / "r.bvh", spec_bvh(CONVENTIONS["rokoko"][0](), "m", seed=2))
    rig_path, out = tmp_path / "rig" / "rokoko.json", tmp_path / "a.npz"
    assert main(["data", "convert", str(path), "--out", str(out), "--save-rig", str(rig_path)]) == 0
    assert "rig inferred (inferred)" in capsys.readouterr().out
    assert load_rig_file(rig_path).name == "inferred"
    again = tmp_path / "b.npz"
    assert main(["data", "convert", str(path), "--out", str(again), "--rig", str(rig_path)]) == 0
    np.testing.assert_array_equal(load_clip(again).positions, load_clip(out).positions)


def test_cli_refuses_an_unmappable_skeleton_in_one_line(tmp_path, capsys):
    path = write_bvh(tmp_path / "odd.bvh", spec_bvh(_without(lafan1(), "LeftShoulder"), "cm"))
    out, rig_path = tmp_path / "odd.npz", tmp_path / "odd.json"
    assert main(["data", "convert", str(path), "--out", str(out), "--save-rig", str(rig_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "by the names it lacks an arm" in err[0]
    assert not out.exists() and not rig_path.exists()  # nothing half-mapped written
    npz = rigid_clip().save(tmp_path / "c.npz")
    assert main(["data", "inspect", str(npz), "--rig-report"]) == 2
    assert "apply to .bvh files only" in capsys.readouterr().err


@pytest.mark.slow
def test_cmu_file_converts_with_the_cmu_map_and_retargets(tmp_path, capsys):
    path = _cmu(tmp_path, n_frames=8)
    clip_path, ref_path = tmp_path / "cmu.npz", tmp_path / "ref.npz"
    assert main(["data", "convert", str(path), "--rig", "cmu", "--out", str(clip_path)]) == 0
    capsys.readouterr()
    assert main(["retarget", str(clip_path), "--out", str(ref_path), "--fast", "--json"]) == 0, capsys.readouterr().err
    figures = json.loads(capsys.readouterr().out)
    assert ref_path.is_file() and figures["out"] == str(ref_path)
