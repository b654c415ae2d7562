"""The `emosim` command line: help, exit codes, one-line errors, data commands."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from emosim.cli.main import build_parser, main
from emosim.data import Clip
from tests.test_clip import _standing_pose


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "emosim", *args], capture_output=True, text=True,
                          env={"EMOSIM_NO_PROGRESS": "1", "PATH": "/usr/bin:/bin"}, timeout=300)


def _subcommands(parser):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            return action.choices
    return {}


def test_every_command_has_help(capsys):
    parser = build_parser()
    commands = _subcommands(parser)
    assert {"data", "demo"} <= set(commands)
    for name, sub in commands.items():
        nested = _subcommands(sub)
        for argv in ([name, "--help"], *([name, n, "--help"] for n in nested)):
            with pytest.raises(SystemExit) as exc:
                main(list(argv))
            assert exc.value.code == 0, argv
            assert "usage:" in capsys.readouterr().out


def test_inspect_json_on_a_clip(tmp_path, capsys):
    pos = np.repeat(_standing_pose()[None], 40, axis=0)
    path = Clip(pos, fps=40, emotion="pride", behaviour="stand", source="t").save(tmp_path / "c.npz")
    assert main(["data", "inspect", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 40 and out["joints"] == 26 and out["emotion"] == "pride"
    assert out["duration_s"] == pytest.approx(39 / 40)
    for key in ("fps", "behaviour", "bone_length_cv", "mean_speed_mps", "foot_skate_mps_mean"):
        assert key in out


def test_bad_input_gives_one_line_and_nonzero_exit(tmp_path):
    missing = tmp_path / "nope.npz"
    res = _run("data", "inspect", str(missing), "--json")
    assert res.returncode == 2
    lines = [l for l in res.stderr.strip().splitlines() if l]
    assert len(lines) == 1 and "nope.npz" in lines[0], res.stderr
    junk = tmp_path / "junk.xyz"
    junk.write_text("1 2 3")
    res = _run("data", "convert", str(junk), "--out", str(tmp_path / "o.npz"))
    assert res.returncode == 2 and "junk.xyz" in res.stderr and "Traceback" not in res.stderr


def test_convert_writes_a_clip_with_overridden_labels(tmp_path, capsys):
    pos = np.repeat(_standing_pose()[None], 10, axis=0)
    src = Clip(pos, fps=30, source="t").save(tmp_path / "in.npz")
    assert main(["data", "convert", str(src), "--out", str(tmp_path / "out.npz"), "--emotion", "anger",
                 "--behaviour", "stand"]) == 0
    back = Clip.load(tmp_path / "out.npz")
    assert back.emotion == "anger" and back.behaviour == "stand"
    np.testing.assert_array_equal(back.positions, pos)
    assert main(["data", "convert", str(src), "--out", str(tmp_path / "x.npz"), "--emotion", "happy"]) == 2
    assert "unknown emotion 'happy'" in capsys.readouterr().err
