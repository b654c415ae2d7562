"""`emosim track / evaluate / render` on a real retargeted clip."""

from __future__ import annotations

import json

import pytest

from emosim.cli.main import main
from emosim.render import video_info
from emosim.sim.fall import FALL_KEYS


_TRACK_KEYS = ("mode", "frames", "frames_simulated", "stop_reason", "fell", "completed", "mpjpe_mm",
               "mpjpe_root_relative_mm", "external_force_bw_mean", "qp_failures", "realtime_factor")


@pytest.mark.parametrize("mode", ["balance", "pd", "assist", "kinematic"])
def test_track_json_says_the_same_things_in_every_mode(short_reference_path, capsys, mode):
    assert main(["track", str(short_reference_path), "--mode", mode, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert all(key in out for key in _TRACK_KEYS), [k for k in _TRACK_KEYS if k not in out]
    assert out["mode"] == mode and out["stop_reason"] == "completed" and out["completed"] is True
    assert out["frames_simulated"] == out["frames"] == 31
    # A stand needs no help: only assist applies outside force, and only balance solves QPs.
    assert (out["external_force_bw_mean"] > 0) == (mode == "assist")
    assert out["qp_failures"] == 0 and out["realtime_factor"] > 0
    assert out["mpjpe_root_relative_mm"] < 40.0
    # Why it fell, in every mode: present, and null for a stand that did not fall.
    assert all(key in out and out[key] is None for key in FALL_KEYS)


def test_track_search_flag_reports_what_it_searched_and_needs_balance(short_reference_path, capsys):
    assert main(["track", str(short_reference_path), "--search", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] is True and out["mode"] == "balance"
    # A still stand never fails nor trips a trigger: nothing to search.
    assert (out["search_candidates"], out["search_repairs"], out["search_sim_s"], out["search_settings"]) == (0, 0, 0.0, "")
    assert main(["track", str(short_reference_path), "--mode", "pd", "--search"]) == 2
    assert "--search" in capsys.readouterr().err
    assert main(["evaluate", str(short_reference_path), "--modes", "pd", "--search"]) == 2
    assert "--search" in capsys.readouterr().err


def test_balance_settings_reach_the_controller_and_are_checked(short_reference_path, capsys):
    assert main(["track", str(short_reference_path), "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    # Without posture feedback the stand still stands, but tracks its joints otherwise.
    assert main(["track", str(short_reference_path), "--json", "--balance", "joint_kp=0", "--balance", "joint_kd=0"]) == 0
    loose = json.loads(capsys.readouterr().out)
    assert loose["mode"] == "balance" and loose["mpjpe_root_relative_mm"] != default["mpjpe_root_relative_mm"]
    assert main(["track", str(short_reference_path), "--balance", "mux=0.9"]) == 2
    assert "did you mean mu" in capsys.readouterr().err
    assert main(["track", str(short_reference_path), "--mode", "pd", "--balance", "mu=0.9"]) == 2
    assert "--balance" in capsys.readouterr().err
    assert main(["evaluate", str(short_reference_path), "--modes", "pd", "--balance", "mu=0.9"]) == 2
    assert "--balance" in capsys.readouterr().err


def test_evaluate_side_by_side(short_reference_path, tmp_path, capsys):
    clip_path = short_reference_path.parent / "pride_stand.npz"
    args = ["evaluate", str(short_reference_path), str(clip_path), "--modes", "pd", "--no-self-collision",
            "--out", str(tmp_path), "--json"]
    assert main(args) == 0
    reports = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in reports] == ["pride_stand_ref", "pride_stand"]
    for r in reports:
        assert r["frames"] == 31 and "time_to_fall_s" in r["pd"] and "floating_mm_mean" in r["reference"]
    assert (tmp_path / "REPORT.md").read_text().startswith("| measure | pride_stand_ref | pride_stand |")


def test_evaluate_rejects_unknown_mode(short_reference_path, capsys):
    assert main(["evaluate", str(short_reference_path), "--modes", "pd,fly"]) == 2
    assert "unknown fly" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_render_writes_a_decodable_video(short_reference_path, tmp_path, suffix):
    out = tmp_path / f"clip{suffix}"
    assert main(["render", str(short_reference_path), "--out", str(out), "--size", "96x64", "--fps", "15"]) == 0
    info = video_info(out)
    assert (info["frames"], info["width"], info["height"]) == (16, 96, 64)


def test_render_bad_size(short_reference_path, tmp_path, capsys):
    assert main(["render", str(short_reference_path), "--out", str(tmp_path / "x.mp4"), "--size", "big"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
