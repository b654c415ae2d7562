"""Hostile input, made at test time: every case fails with one line and no traceback, or succeeds with valid output.

Each case runs the CLI in-process (`emosim.cli.main.main`): an exception that
escapes it is what a user would see as a traceback. Families: BVH structure
and degenerate numbers, clip / reference / checkpoint files with bad dtypes,
keys, values and sizes, bad CLI numbers, strict --json. Limits are lowered
through their EMOSIM_MAX_* environment variables where a real-size input
would be slow to make. Hypothesis fuzzing of references, checkpoints and CLI
numbers is in tests/test_hostile_fuzz.py.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from emosim.cli.main import main
from emosim.data.bvh import stress_hierarchy_bvh

from rnnpb_toy import toy_clip

MAX_LINE = 600  # the CLI cuts error lines to 500 characters; a little room for the prefix


def run_cli(argv: list[str], env: dict[str, str] | None = None) -> tuple[int, str, str, BaseException | None]:
    """(exit code, stdout, stderr, escaped exception) of one in-process CLI run."""
    out, err = io.StringIO(), io.StringIO()
    saved = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    escaped, code = None, 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException as exc:  # noqa: BLE001 - this is the traceback a user would see
        escaped, code = exc, 1
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return code, out.getvalue(), err.getvalue(), escaped


def assert_one_line_failure(result, *needles: str) -> str:
    """Non-zero exit, exactly one short stderr line without a traceback, containing each needle."""
    code, _, err, escaped = result
    assert escaped is None, f"escaped {type(escaped).__name__}: {str(escaped)[:300]}"
    assert code != 0, f"exit 0 on hostile input; stderr {err[:300]!r}"
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, f"{len(lines)} stderr lines: {err[:1000]!r}"
    assert "Traceback" not in err
    assert len(lines[0]) <= MAX_LINE, f"error line of {len(lines[0])} characters"
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    return lines[0]


def strict_json(text: str):
    """json.loads that refuses NaN and Infinity (what JSON parsers other than Python's do)."""
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A folder with a valid clip, BVH, reference and checkpoint to mutate."""
    from emosim.data.bvh import write_clip_bvh
    from emosim.model.checkpoint import save_checkpoint
    from emosim.model.config import fast
    from emosim.model.train import train

    folder = tmp_path_factory.mktemp("hostile")
    clip = toy_clip("joy", "walk", seconds=0.5, fps=30.0)
    clip.save(folder / "clip.npz")
    write_clip_bvh(folder / "clip.bvh", clip)
    clips = [toy_clip(e, "walk", seconds=0.5, fps=30.0) for e in ("joy", "sadness")]
    res = train(clips, fast().with_(hidden=4, epochs=1, fps=None))
    save_checkpoint(folder / "model.pt", res.model, res.state, write_config=False)
    return folder


@pytest.fixture(scope="module")
def reference(short_reference_path, files):
    path = files / "ref.npz"
    path.write_bytes(Path(short_reference_path).read_bytes())
    return path


def npz_dict(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def save_npz(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


# ------------------------------------------------------------------ BVH
def test_deep_hierarchy_parses_without_recursion(monkeypatch):
    """A 10,000-deep chain (limit raised): parsed with an explicit stack, no RecursionError."""
    from emosim.data.bvh import parse_bvh

    monkeypatch.setenv("EMOSIM_MAX_JOINTS", "100000")
    bvh = parse_bvh(stress_hierarchy_bvh("deep", 10_000), "deep.bvh")
    assert len(bvh.joints) == 10_002 and bvh.parents[-1] == 10_000 and bvh.joints[-1].end_site


@pytest.mark.slow
def test_wide_hierarchy_parses_within_a_minute(tmp_path):
    """20,000 sibling joints (limit raised), which took minutes when parsing was quadratic: a child
    process given 60 s (a hang bound, not a speed assertion)."""
    path = tmp_path / "wide.bvh"
    path.write_text(stress_hierarchy_bvh("wide", 20_000))
    code = ("import sys; from emosim.data.bvh import read_bvh; b = read_bvh(sys.argv[1]); "
            "print(len(b.joints), max(b.parents))")
    env = {**os.environ, "EMOSIM_MAX_JOINTS": "100000"}
    try:
        done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60,
                              env=env, cwd=Path(__file__).resolve().parents[1])
    except subprocess.TimeoutExpired:
        pytest.fail("parsing a 20,000-joint hierarchy took over 60 s")
    assert done.returncode == 0, done.stderr[-500:]
    assert done.stdout.split() == ["20001", "0"]


def test_too_many_joints_is_one_line_naming_the_limit(tmp_path):
    path = tmp_path / "wide.bvh"
    path.write_text(stress_hierarchy_bvh("wide", 20_000))
    assert_one_line_failure(run_cli(["data", "inspect", path]), "wide.bvh", "EMOSIM_MAX_JOINTS")


def _bvh_cases() -> dict[str, callable]:
    """name -> function(valid BVH text) -> hostile text."""
    def header(key, value):
        def make(text):
            lines = text.splitlines()
            i = next(k for k, line in enumerate(lines) if line.startswith(key))
            lines[i] = f"{key} {value}"
            return "\n".join(lines) + "\n"
        return make

    def offset(value):
        def make(text):  # the first joint below the root (the root's offset is replaced by its channels)
            lines = text.splitlines()
            k = [i for i, line in enumerate(lines) if line.strip().startswith("OFFSET")][1]
            lines[k] = lines[k][: len(lines[k]) - len(lines[k].lstrip())] + f"OFFSET {value} 0 0"
            return "\n".join(lines) + "\n"
        return make

    return {
        "frame_time_denormal": header("Frame Time:", "4e-324"),
        "frame_time_zero": header("Frame Time:", "0"),
        "frame_time_negative": header("Frame Time:", "-0.01"),
        "frame_time_nan": header("Frame Time:", "nan"),
        "frame_time_huge_token": header("Frame Time:", "9" * 100_000),
        "frame_time_1e308": header("Frame Time:", "1e308"),
        "frames_huge": header("Frames:", "1" + "0" * 30),
        "frames_5000_digits": header("Frames:", "7" * 5000),
        "frames_mismatch": header("Frames:", "3"),
        "offset_1e306": offset("1e306"),
        "offset_overflow": offset("1e999"),
        "joint_name_megabyte": lambda text: text.replace("JOINT ", "JOINT " + "A" * 1_000_000, 1),
        "unknown_keyword_megabyte": lambda text: text.replace("CHANNELS", "X" * 1_000_000 + " CHANNELS", 1),
        "no_motion": lambda text: text.split("MOTION")[0],
        "empty": lambda text: "",
        "binary": lambda text: bytes(range(256)).decode("latin-1") * 100,
        "frame_values_nan": lambda text: text.rstrip("\n").rsplit("\n", 1)[0] + "\n" + " ".join(
            ["nan"] * len(text.rstrip("\n").rsplit("\n", 1)[1].split())) + "\n",
    }


#: Cases that are valid input, however odd: they must succeed or fail in one line.
_MAY_SUCCEED = {"joint_name_megabyte"}


@pytest.mark.parametrize("case", sorted(_bvh_cases()))
def test_hostile_bvh(files, tmp_path, case):
    path = tmp_path / f"{case}.bvh"
    path.write_text(_bvh_cases()[case]((files / "clip.bvh").read_text()), encoding="latin-1")
    result = run_cli(["data", "inspect", path, "--json"])
    if case in _MAY_SUCCEED and result[0] == 0 and result[3] is None:
        assert strict_json(result[1])["frames"] > 0
        return
    assert_one_line_failure(result, f"{case}.bvh")


# ----------------------------------------------------------------- clip .npz
def _clip_cases(valid: dict[str, np.ndarray]) -> dict[str, dict | bytes]:
    pos = valid["positions"]
    return {
        "positions_complex": {**valid, "positions": pos.astype(complex)},
        "positions_bool": {**valid, "positions": pos > 0},
        "positions_text": {**valid, "positions": pos.astype(str)},
        "positions_nan": {**valid, "positions": np.where(np.arange(pos.size).reshape(pos.shape) == 7, np.nan, pos)},
        "positions_1e306": {**valid, "positions": pos * 1e306},
        "positions_wrong_shape": {**valid, "positions": pos[:, :5]},
        "fps_zero": {**valid, "fps": np.float64(0.0)},
        "fps_nan": {**valid, "fps": np.float64(np.nan)},
        "fps_1e9": {**valid, "fps": np.float64(1e9)},
        "fps_1e-300": {**valid, "fps": np.float64(1e-300)},
        "fps_vector": {**valid, "fps": np.array([30.0, 60.0])},
        "fps_text": {**valid, "fps": np.str_("thirty")},
        "take_float": {**valid, "take": np.float64(1.5e300)},
        "emotion_unknown": {**valid, "emotion": np.str_("x" * 100_000)},
        "contacts_float": {**valid, "contacts": np.full((pos.shape[0], 4), 0.5)},
        "version_99": {**valid, "format_version": np.int64(99)},
        "version_text": {**valid, "format_version": np.str_("one")},
        "missing_positions": {k: v for k, v in valid.items() if k != "positions"},
        "not_a_zip": b"this is not a zip file",
        "empty_file": b"",
        "truncated": None,  # filled below from the valid file's bytes
    }


@pytest.mark.parametrize("case", sorted(_clip_cases({"positions": np.zeros((2, 26, 3))})))
def test_hostile_clip_npz(files, tmp_path, case):
    valid_path = files / "clip.npz"
    spec = _clip_cases(npz_dict(valid_path))[case]
    path = tmp_path / f"{case}.npz"
    if case == "truncated":
        path.write_bytes(valid_path.read_bytes()[: valid_path.stat().st_size // 2])
    elif isinstance(spec, bytes):
        path.write_bytes(spec)
    else:
        save_npz(path, **spec)
    assert_one_line_failure(run_cli(["data", "inspect", path]), f"{case}.npz")


def test_decompression_bomb_is_refused_before_inflating(tmp_path):
    """A .npz of 40 MB of zeros (tens of KB on disk) against a 10 MB limit: refused from the zip headers."""
    path = tmp_path / "bomb.npz"
    np.savez_compressed(path, positions=np.zeros((5_000_000 // 78 + 1, 26, 3)), fps=np.float64(30.0))
    assert path.stat().st_size < 1_000_000
    assert_one_line_failure(run_cli(["data", "inspect", path], env={"EMOSIM_MAX_NPZ_BYTES": "10000000"}),
                            "bomb.npz", "EMOSIM_MAX_NPZ_BYTES")


def test_npy_header_claiming_gigabytes_is_refused(tmp_path):
    """A member whose header says (10**9, 26, 3) but holds a few bytes: refused before numpy allocates it."""
    path = tmp_path / "liar.npz"
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 26, 3)})
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("positions.npy", b"\x93NUMPY\x01\x00" + header.getvalue()[8:] + b"\0" * 64)
        buf = io.BytesIO()
        np.save(buf, np.float64(30.0))
        zf.writestr("fps.npy", buf.getvalue())
    assert_one_line_failure(run_cli(["data", "inspect", path]), "liar.npz")


def test_pickled_object_array_is_refused(tmp_path):
    path = tmp_path / "pickle.npz"
    np.savez(path, positions=np.array([object()] * 3, dtype=object), fps=np.float64(30.0))
    assert_one_line_failure(run_cli(["data", "inspect", path]), "pickle.npz")


def test_a_directory_named_like_a_clip(tmp_path):
    (tmp_path / "dir.npz").mkdir()
    assert_one_line_failure(run_cli(["data", "inspect", tmp_path / "dir.npz"]), "dir.npz")


# ------------------------------------------------------------- references
def _reference_cases(valid: dict[str, np.ndarray]) -> dict[str, dict]:
    qpos = valid["qpos"]
    return {
        "fps_zero": {**valid, "fps": np.float64(0.0)},
        "fps_negative": {**valid, "fps": np.float64(-30.0)},
        "fps_inf": {**valid, "fps": np.float64(np.inf)},
        "fps_1e9": {**valid, "fps": np.float64(1e9)},
        "fps_1e-300": {**valid, "fps": np.float64(1e-300)},
        "qpos_nan": {**valid, "qpos": np.full_like(qpos, np.nan)},
        "qpos_complex": {**valid, "qpos": qpos.astype(complex)},
        "qpos_text": {**valid, "qpos": qpos.astype(str)},
        "qpos_one_dim": {**valid, "qpos": qpos[:, 0]},
        "qvel_inf": {**valid, "qvel": np.full_like(valid["qvel"], np.inf)},
        "view_bogus": {**valid, "view": np.str_("sideways")},
        "config_not_json": {**valid, "config_json": np.str_("{not json")},
        "config_a_list": {**valid, "config_json": np.str_("[1, 2]")},
        "version_missing": {k: v for k, v in valid.items() if k != "format_version"},
        "version_99": {**valid, "format_version": np.int64(99)},
        "bone_scales_missing": {k: v for k, v in valid.items() if k != "bone_scales"},
    }


@pytest.mark.parametrize("case", sorted(_reference_cases({"qpos": np.zeros((2, 3)), "qvel": np.zeros((2, 3))})))
def test_hostile_reference_track(reference, tmp_path, case):
    path = save_npz(tmp_path / f"{case}.npz", **_reference_cases(npz_dict(reference))[case])
    assert_one_line_failure(run_cli(["track", path, "--mode", "kinematic"]), f"{case}.npz")


@pytest.mark.parametrize("command", ["render", "evaluate"])
def test_zero_fps_reference_render_and_evaluate(reference, tmp_path, command):
    path = save_npz(tmp_path / "fps0.npz", **{**npz_dict(reference), "fps": np.float64(0.0)})
    argv = ["render", path, "--out", tmp_path / "v.mp4", "--mode", "kinematic"] if command == "render" else \
        ["evaluate", path, "--modes", "pd", "--no-feasibility", "--no-self-collision"]
    assert_one_line_failure(run_cli(argv), "fps0.npz")
    assert not (tmp_path / "v.mp4").exists()


def test_nan_qpos_renders_nothing(reference, tmp_path):
    data = npz_dict(reference)
    qpos = data["qpos"].copy()
    qpos[3, 9] = np.nan
    path = save_npz(tmp_path / "nanq.npz", **{**data, "qpos": qpos})
    assert_one_line_failure(run_cli(["render", path, "--out", tmp_path / "v.mp4", "--mode", "kinematic"]), "nanq.npz")
    assert not (tmp_path / "v.mp4").exists()


def test_valid_reference_track_json_is_strict(reference):
    code, out, err, escaped = run_cli(["track", reference, "--mode", "kinematic", "--json"])
    assert escaped is None and code == 0, err[-500:]
    summary = strict_json(out)
    assert summary["motion"] == str(reference)


# ------------------------------------------------------------- checkpoints
def _checkpoint_cases(valid: dict) -> dict[str, object]:
    weights = valid["weights"]
    first = sorted(weights)[0]
    return {
        "missing_version": {k: v for k, v in valid.items() if k != "version"},
        "missing_weights": {k: v for k, v in valid.items() if k != "weights"},
        "missing_config": {k: v for k, v in valid.items() if k != "config"},
        "version_text": {**valid, "version": "one"},
        "version_99": {**valid, "version": 99},
        "weights_nan": {**valid, "weights": {**weights, first: torch.full_like(weights[first], float("nan"))}},
        "weights_inf": {**valid, "weights": {**weights, first: torch.full_like(weights[first], float("inf"))}},
        "weights_wrong_shape": {**valid, "weights": {**weights, first: torch.zeros(3)}},
        "weights_a_list": {**valid, "weights": [1, 2, 3]},
        "weights_dropped": {**valid, "weights": {k: v for k, v in weights.items() if k != first}},
        "rho_nan": {**valid, "rho": torch.full_like(valid["rho"], float("nan"))},
        "encoder_empty": {**valid, "encoder": {}},
        "emotions_a_number": {**valid, "emotions": 5},
        "config_garbage": {**valid, "config": {"nonsense": 1}},
        "a_list": [1, 2, 3],
    }


@pytest.mark.parametrize("case", sorted(_checkpoint_cases({"weights": {"w": torch.zeros(1)}, "rho": torch.zeros(1)})))
def test_hostile_checkpoint(files, tmp_path, case):
    valid = torch.load(files / "model.pt", weights_only=True)
    path = tmp_path / f"{case}.pt"
    torch.save(_checkpoint_cases(valid)[case], path)
    assert_one_line_failure(run_cli(["generate", "--model", path, "--out", tmp_path / "gen"]), f"{case}.pt")
    assert not (tmp_path / "gen").exists()


@pytest.mark.parametrize("case", ["not_torch", "truncated", "pickled_object"])
def test_unreadable_checkpoint(files, tmp_path, case):
    path = tmp_path / f"{case}.pt"
    if case == "not_torch":
        path.write_bytes(b"\x00" * 100)
    elif case == "truncated":
        path.write_bytes((files / "model.pt").read_bytes()[:300])
    else:
        torch.save({"format": "emosim-rnnpb", "payload": Path("/")}, path)
    assert_one_line_failure(run_cli(["recognize", "--model", path, "--data", "synth"]), f"{case}.pt")


def test_generate_json_is_strict(files, tmp_path):
    code, out, err, escaped = run_cli(["generate", "--model", files / "model.pt", "--out", tmp_path / "g",
                                       "--seconds", "0.5", "--pb", "0.5,0.5"])
    assert escaped is None and code == 0, err[-500:]
    written = strict_json(out)["written"]
    assert written and all(Path(p).is_file() for p in written)


# ------------------------------------------------------------- CLI numbers
_BAD_NUMBERS = ("nan", "inf", "-inf", "-5", "0", "1e9", "abc", "1e999", "9" * 5000, "")
_NUMBER_OPTIONS = {
    # option -> argv before it (the rest is valid); values the option refuses: all of _BAD_NUMBERS but the noted ones
    "--fps": (["generate", "--model", "m.pt", "--out", "o"], ()),
    "--seconds": (["generate", "--model", "m.pt", "--out", "o"], ()),
    "--duration": (["data", "synth", "--out", "o"], ()),
    "--takes": (["data", "synth", "--out", "o"], ()),
    "--epochs": (["train", "--data", "synth", "--behaviour", "walk", "--out", "o.pt"], ("0",)),
    "--iterations": (["retarget", "c.npz", "--out", "o.npz"], ()),
    "--switch-rate": (["recognize", "--model", "m.pt", "--data", "synth"], ()),
    "--interval-prior": (["train", "--data", "synth", "--behaviour", "walk", "--out", "o.pt"], ("0", "1e9")),
    "--seed": (["data", "synth", "--out", "o"], ("0",)),
}
_RENDER_FPS = ["render", "r.npz", "--out", "o.mp4"]


@pytest.mark.parametrize("option,value", [(o, v) for o in sorted(_NUMBER_OPTIONS) for v in _BAD_NUMBERS
                                          if v not in _NUMBER_OPTIONS[o][1]])
def test_bad_cli_numbers(tmp_path, option, value):
    argv, _ = _NUMBER_OPTIONS[option]
    argv = [str(tmp_path / a) if a.endswith((".pt", ".npz")) or a == "o" else a for a in argv]
    assert_one_line_failure(run_cli(argv + [f"{option}={value}"]), option)
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.pt").exists()


@pytest.mark.parametrize("option,value", [(o, v) for o in sorted(_NUMBER_OPTIONS) for v in _NUMBER_OPTIONS[o][1]])
def test_valid_edge_numbers_pass_parsing(option, value):
    # The values of _BAD_NUMBERS an option takes (--epochs 0: initialise only; --seed 0; --interval-prior
    # 0 and 1e9): the parser accepts them as numbers, so the refusals above are the option's own.
    from emosim.cli.main import build_parser

    argv, _ = _NUMBER_OPTIONS[option]
    args = build_parser().parse_args(argv + [f"{option}={value}"])
    assert getattr(args, option.lstrip("-").replace("-", "_")) == float(value)


@pytest.mark.parametrize("value", ["0", "nan", "1e9", "-30"])
def test_bad_render_fps(tmp_path, value):
    assert_one_line_failure(run_cli(_RENDER_FPS[:1] + [str(tmp_path / "r.npz"), "--out", str(tmp_path / "o.mp4"),
                                                       f"--fps={value}"]), "--fps")


@pytest.mark.parametrize("size", ["0x0", "99999x99999", "axb", "1" * 100_000 + "x2"])
def test_bad_render_size(reference, tmp_path, size):
    line = assert_one_line_failure(run_cli(["render", reference, "--out", tmp_path / "o.mp4", "--size", size]), "size")
    assert len(line) < 300


def test_limit_raised_by_its_environment_variable(tmp_path):
    """The --seconds that the default limit refuses passes parsing once EMOSIM_MAX_SECONDS is raised."""
    argv = ["generate", "--model", tmp_path / "missing.pt", "--out", tmp_path / "o", "--seconds", "7200"]
    assert_one_line_failure(run_cli(argv), "EMOSIM_MAX_SECONDS")
    line = assert_one_line_failure(run_cli(argv, env={"EMOSIM_MAX_SECONDS": "10000"}), "missing.pt")
    assert "no such checkpoint" in line


def test_missing_and_unreadable_paths(tmp_path):
    assert_one_line_failure(run_cli(["data", "inspect", tmp_path / "nope.bvh"]), "nope.bvh")
    (tmp_path / "folder.bvh").mkdir()
    assert_one_line_failure(run_cli(["data", "inspect", tmp_path / "folder.bvh"]), "folder.bvh")
    assert_one_line_failure(run_cli(["track", tmp_path / "nope.npz"]), "nope.npz")


def test_inspect_json_is_strict(files):
    code, out, err, escaped = run_cli(["data", "inspect", files / "clip.npz", "--json"])
    assert escaped is None and code == 0, err[-500:]
    summary = strict_json(out)
    assert summary and all(not isinstance(v, float) or math.isfinite(v) for v in summary.values())


def test_train_zero_epochs_prints_strict_json_with_the_loss_null(tmp_path):
    """--epochs 0 initialises and saves: no loss to report, so final_loss is null and says why (not NaN)."""
    data = tmp_path / "clips"
    for e in ("joy", "sadness"):
        toy_clip(e, "walk", seconds=0.5, fps=30.0).save(data / f"{e}.npz")
    code, out, err, escaped = run_cli(["train", "--data", data, "--behaviour", "walk", "--out", tmp_path / "m.pt",
                                       "--epochs", "0"])
    assert escaped is None and code == 0, err[-500:]
    summary = strict_json(out)
    assert summary["epochs"] == 0 and summary["final_loss"] is None
    assert summary["non_finite"]["final_loss"] == "nan"


@pytest.fixture(scope="module")
def toy_folder(files):
    folder = files / "toy_clips"
    for e in ("joy", "sadness"):
        toy_clip(e, "walk", take=2, seconds=0.5, fps=30.0).save(folder / f"{e}.npz")
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("command", ["retarget", "evaluate", "recognize", "calibrate"])
def test_json_of_the_slower_commands_is_strict(files, reference, toy_folder, tmp_path, command):
    """Every --json (or JSON-printing) command's output parses with a strict parser."""
    model = tmp_path / "model.pt"
    model.write_bytes((files / "model.pt").read_bytes())
    argv = {
        "retarget": ["retarget", files / "clip.npz", "--out", tmp_path / "ref.npz", "--fast", "--json"],
        "evaluate": ["evaluate", reference, "--modes", "pd", "--no-feasibility", "--no-self-collision", "--json"],
        "recognize": ["recognize", "--model", model, "--data", toy_folder, "--json"],
        "calibrate": ["calibrate", "--model", model, "--data", toy_folder],
    }[command]
    code, out, err, escaped = run_cli(argv)
    assert escaped is None and code == 0, err[-800:]
    parsed = strict_json(out)
    assert parsed, out[:300]


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc, where no file can be created")
def test_unwritable_output_names_the_users_path_not_the_temp_file(files):
    line = assert_one_line_failure(run_cli(["data", "convert", files / "clip.npz", "--out", "/proc/x.npz"]),
                                   "/proc/x.npz")
    assert "/proc/.x.npz." not in line


@pytest.mark.parametrize("argv", [
    ["generate", "--model", "m.pt", "--out", "g", "--seconds=--"],
    ["data", "synth", "--out", "d", "--duration=--"],
    ["experiment", "case2", "--out", "e", "--seed=--"],
])
def test_an_option_given_the_end_of_options_marker_is_refused(tmp_path, argv):
    # argparse reads `--seconds=--` as an empty list without calling the option's type.
    result = run_cli([a if not a.endswith((".pt",)) and a not in ("g", "d", "e") else str(tmp_path / a) for a in argv])
    line = assert_one_line_failure(result, "expected one value")
    assert argv[-1].split("=")[0] in line
