"""Atomic writes: the old file or the new one, never a partial file; open()'s modes; no temporaries left behind."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from emosim.io import (STALE_AGE_S, atomic_path, atomic_save_npz, atomic_write_json, atomic_write_text,
                       new_file_mode, remove_stale_temps)
from emosim.io import _HOST  # the host tag of our temporaries' names

REPO_ROOT = Path(__file__).resolve().parents[1]


def test_atomic_write_replaces(tmp_path):
    path = tmp_path / "a" / "out.txt"
    atomic_write_text(path, "one")
    atomic_write_text(path, "two")
    assert path.read_text() == "two"
    atomic_write_json(tmp_path / "x.json", {"k": [1, 2]})
    assert '"k"' in (tmp_path / "x.json").read_text()


def test_failed_write_keeps_old_content_and_no_temp(tmp_path):
    path = tmp_path / "out.txt"
    path.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


# ---- file modes, stale temporaries, signals


@pytest.fixture()
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path) -> int:
    return os.stat(path).st_mode & 0o777


def test_new_files_follow_the_umask_and_overwrites_keep_the_mode(tmp_path):
    old = os.umask(0o027)
    try:
        assert new_file_mode() == 0o640
        atomic_write_text(tmp_path / "a.txt", "x")
        assert _mode(tmp_path / "a.txt") == 0o640
        os.umask(0o022)
        atomic_save_npz(tmp_path / "b.npz", x=np.zeros(3))
        assert _mode(tmp_path / "b.npz") == 0o644
        (tmp_path / "c.json").write_text("{}")
        os.chmod(tmp_path / "c.json", 0o640)
        atomic_write_json(tmp_path / "c.json", {"k": 1})  # the old file's mode, not the umask's 0644
        assert _mode(tmp_path / "c.json") == 0o640 and '"k"' in (tmp_path / "c.json").read_text()
        os.chmod(tmp_path / "a.txt", 0o600)
        atomic_write_text(tmp_path / "a.txt", "y")
        assert _mode(tmp_path / "a.txt") == 0o600
    finally:
        os.umask(old)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporaries_of_the_target_are_removed_on_the_next_write(tmp_path):
    target = tmp_path / "c0.pt"
    dead = tmp_path / f".c0.pt.{_dead_pid()}.{_HOST}.abcd1234.pt"
    alive = tmp_path / f".c0.pt.{os.getppid()}.{_HOST}.efgh5678.pt"  # a writer still running
    legacy_old = tmp_path / ".c0.pt.zz99yy88.pt"  # an older emosim's name: no pid, judged by age
    legacy_new = tmp_path / ".c0.pt.ww77vv66.pt"
    other = tmp_path / f".c1.pt.{_dead_pid()}.{_HOST}.abcd1234.pt"  # another target's: not ours to judge now
    for p in (dead, alive, legacy_old, legacy_new, other):
        p.write_bytes(b"half")
    past = time.time() - STALE_AGE_S - 60
    os.utime(legacy_old, (past, past))
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"whole")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["c0.pt", alive.name, legacy_new.name, other.name])
    assert remove_stale_temps(tmp_path / "c1.pt") == [other]


_SLOW_WRITE = """
import sys, time
from emosim.io import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    with open(tmp, "wb") as fh:
        for i in range(600):
            fh.write(b"x" * 1000)
            fh.flush()
            if i == 2:
                print("writing", flush=True)
            time.sleep(0.05)
"""

_SLOW_VIDEO = """
import sys, time
import numpy as np
from emosim.render.video import VideoWriter
with VideoWriter(sys.argv[1], fps=10, size=(32, 24)) as w:
    for i in range(600):
        w.write(np.full((24, 32, 3), i % 255, np.uint8))
        if i == 5:
            print("writing", flush=True)
        time.sleep(0.05)
"""


@pytest.mark.parametrize("script,name", [(_SLOW_WRITE, "out.bin"), (_SLOW_VIDEO, "v6.mp4")], ids=["file", "mp4"])
def test_sigterm_mid_write_leaves_no_temporary(tmp_path, script, name):
    target = tmp_path / name
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", script, str(target)], stdout=subprocess.PIPE, text=True,
                            cwd=REPO_ROOT, env=env)
    assert proc.stdout.readline().strip() == "writing"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(f".{name}.")]  # the temporary exists now
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == -signal.SIGTERM  # the default action still happens after the clean-up
    # An encoder child (ffmpeg) may still be closing its output: wait for it (up to 10 s, so a
    # loaded machine does not fail the test), then nothing may be left.
    deadline = time.monotonic() + 10.0
    while list(tmp_path.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_every_main_command_writes_0644_under_umask_022(tmp_path, umask022, capsys, monkeypatch):
    from emosim.cli.main import main

    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    data, out = tmp_path / "synth", tmp_path / "out"
    assert main(["data", "synth", "--out", str(data), "--takes", "1", "--duration", "1"]) == 0
    clip = sorted(data.glob("*stand*.npz"))[0]
    model = out / "stand.pt"
    assert main(["train", "--data", str(data), "--behaviour", "stand", "--out", str(model), "--epochs", "1"]) == 0
    assert main(["generate", "--model", str(model), "--seconds", "0.3", "--out", str(out / "gen")]) == 0
    ref = out / "ref.npz"
    assert main(["retarget", str(clip), "--out", str(ref), "--fast"]) == 0
    assert main(["track", str(ref), "--mode", "kinematic", "--out", str(out / "roll.npz")]) == 0
    for suffix in (".mp4", ".gif"):
        assert main(["render", str(ref), "--mode", "kinematic", "--out", str(out / f"v{suffix}"),
                     "--size", "32x24", "--fps", "5", "--ghost", "none"]) == 0
    assert main(["evaluate", str(ref), "--modes", "pd", "--no-feasibility", "--no-self-collision",
                 "--out", str(out / "eval")]) == 0
    capsys.readouterr()
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    kinds = {p.suffix for p in files}
    assert {".npz", ".pt", ".json", ".mp4", ".gif", ".md"} <= kinds, kinds
    assert {str(p.relative_to(tmp_path)): oct(_mode(p)) for p in files if _mode(p) != 0o644} == {}
    assert [p for p in files if p.name.startswith(".")] == []


def test_every_writer_in_the_package_writes_through_an_atomic_temporary():
    import re

    writer = re.compile(r"torch\.save\(|np\.savez|np\.save\(|\.savefig\(|imwrite\(|write_frames\(|"
                        r"open\([^)]*['\"][wax]b?['\"]|\.write_text\(|\.write_bytes\(")
    raw = []
    for folder in ("emosim", "retarget"):
        for path in sorted((REPO_ROOT / folder).rglob("*.py")):
            if path.name == "io.py" and path.parent.name == "emosim":
                continue
            lines = path.read_text().splitlines()
            for i, line in enumerate(lines):
                if writer.search(line) and not line.lstrip().startswith(('"""', "#")):
                    # the temporary of emosim.io.atomic_path is named on the call's line or the one beside it
                    if "tmp" not in " ".join(lines[max(i - 1, 0):i + 2]):
                        raw.append(f"{path.relative_to(REPO_ROOT)}:{i + 1}: {line.strip()}")
    assert raw == [], "write these through emosim.io (atomic_path or its helpers):\n" + "\n".join(raw)


def test_check_writable_names_the_problem_and_leaves_nothing(tmp_path):
    from emosim.errors import ConfigError
    from emosim.io import check_writable

    assert check_writable(tmp_path / "new" / "deeper" / "x.pt") == tmp_path / "new" / "deeper" / "x.pt"
    assert list(tmp_path.iterdir()) == []  # no folders made, no probe left
    (tmp_path / "file.txt").write_text("x")
    for bad, says in [(tmp_path, "is a folder"), (tmp_path / "file.txt" / "x.pt", "is a file, not a folder"),
                      ("/proc/x.pt", "cannot create files in /proc")]:
        with pytest.raises(ConfigError, match=says):
            check_writable(bad, "--out")
