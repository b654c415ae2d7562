"""`emosim train | recognize | generate` end to end on tiny clips written to a folder."""

from __future__ import annotations

import json

import numpy as np
import torch
import pytest

from emosim.cli.main import main
from emosim.data.clip import Clip

from rnnpb_toy import toy_clip


@pytest.fixture()
def data_dir(tmp_path):
    d = tmp_path / "clips"
    for e in ("joy", "sadness", "fear"):
        for k in (0, 1):
            c = toy_clip(e, "walk", take=k, seconds=0.7, fps=30.0)
            c.save(d / f"{c.name}.npz")
    return d


@pytest.mark.slow
def test_train_recognize_generate(tmp_path, data_dir, capsys, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    model = tmp_path / "walk.pt"
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--preset", "fast",
                 "--out", str(model), "--epochs", "3", "--seed", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["clips"] == 6 and out["epochs"] == 3 and np.isfinite(out["final_loss"])
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(model),
                 "--epochs", "2", "--resume"]) == 0
    assert json.loads(capsys.readouterr().out)["epochs"] == 5

    assert main(["recognize", "--model", str(model), "--data", str(data_dir), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert len(rec["iterations"]) == 6 and len(rec["results"]) == 6
    assert rec["accuracy"] == pytest.approx(np.mean([r["recognised"] == r["truth"] for r in rec["results"]]))
    table = rec["distance_table"]
    assert table["rows_train"] == ["joy", "sadness", "fear"] and np.array(table["values"]).shape == (3, 3)

    # --pb-init reaches the checkpoint's resolved config and moves the initial layout
    other = tmp_path / "walk_circle.pt"
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(other),
                 "--epochs", "0", "--pb-init", "circle"]) == 0
    dyn = json.loads(capsys.readouterr().out)["trained_pb"]
    assert json.loads((tmp_path / "walk_circle.config.json").read_text())["train"]["pb_init"] == "circle"
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(other),
                 "--epochs", "0", "--pb-init", "features"]) == 0
    feat = json.loads(capsys.readouterr().out)["trained_pb"]
    assert not np.allclose(np.array(list(dyn.values())), np.array(list(feat.values())))
    # --interval-prior 0 switches the fast preset's prior off (the paper-faithful ablation)
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(other),
                 "--epochs", "0", "--interval-prior", "0"]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "walk_circle.config.json").read_text())["train"]["interval_prior"] == 0.0

    gen = tmp_path / "gen"
    assert main(["generate", "--model", str(model), "--pb", "midpoints", "--seconds", "1.0", "--out", str(gen)]) == 0
    written = json.loads(capsys.readouterr().out)["written"]
    assert len(written) == 3
    clip = Clip.load(written[0])
    assert clip.fps == 120.0 and clip.n_frames == 121 and np.isfinite(clip.positions).all()


def test_train_mirror_also_learns_each_clips_mirror_image(tmp_path, data_dir, capsys, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    from emosim.model.checkpoint import load_checkpoint

    out = tmp_path / "m.pt"
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(out), "--epochs", "0",
                 "--mirror"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["clips"] == 12 and summary["mirror"] is True
    model, _ = load_checkpoint(out)
    assert len(model.emotions) == 12 and sorted(model.emotions[6:]) == sorted(model.emotions[:6])


def test_bad_input_is_one_line_error(tmp_path, data_dir, capsys):
    assert main(["train", "--data", str(tmp_path / "nope"), "--behaviour", "walk", "--out", str(tmp_path / "m.pt")]) == 2
    assert "expected 'synth' or a folder" in capsys.readouterr().err
    assert main(["train", "--data", str(data_dir), "--behaviour", "stand", "--out", str(tmp_path / "m.pt")]) == 2
    assert "no clips with behaviour 'stand'" in capsys.readouterr().err
    assert main(["recognize", "--model", str(tmp_path / "missing.pt"), "--data", str(data_dir)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


@pytest.mark.slow
def test_posterior_on_the_command_line(tmp_path, data_dir, capsys, monkeypatch):
    """train --validation, calibrate, recognize --json --prior (Eq. 1), generate --emotion / --context (Eq. 2)."""
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    val = tmp_path / "val"
    for e in ("joy", "sadness", "fear"):
        c = toy_clip(e, "walk", take=7, seconds=0.7, fps=30.0)
        c.save(val / f"{c.name}.npz")
    model = tmp_path / "walk.pt"
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(model), "--epochs", "3",
                 "--validation", str(val)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["calibrated"] and out["validation_clips"] == 3 and out["temperature"] >= 1.0
    assert out["stream_temperature"] >= 1.0

    assert main(["recognize", "--model", str(model), "--data", str(data_dir), "--json", "--prior", "fear:0.9"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["prior"]["fear"] == pytest.approx(0.9) and rec["prior"]["joy"] == pytest.approx(0.05)
    assert len(rec["per_clip"]) == 6 and {k for k in rec} >= {"accuracy", "accuracy_map", "ece", "brier", "nll"}
    for row in rec["per_clip"]:
        assert row["file"].endswith(".npz") and row["truth"] in ("joy", "sadness", "fear")
        assert sum(row["posterior"].values()) == pytest.approx(1.0)
        assert row["label_map"] == max(row["posterior"], key=row["posterior"].get)
        # Bayes, from the printed numbers: posterior ∝ prior x exp(log-likelihood)
        ll = np.array([row["log_likelihood"][e] for e in rec["emotions"]])
        p = np.array([rec["prior"][e] for e in rec["emotions"]]) * np.exp(ll - ll.max())
        assert np.allclose(p / p.sum(), [row["posterior"][e] for e in rec["emotions"]], atol=1e-9)
    truth = [r["truth"] for r in rec["per_clip"]]
    assert rec["accuracy_map"] == pytest.approx(np.mean([r["label_map"] == t for r, t in zip(rec["per_clip"], truth)]))

    assert main(["recognize", "--model", str(model), "--data", str(data_dir), "--json", "--context", "threatened",
                 "--stream", "--plots", str(tmp_path / "plots")]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert max(rec["prior"], key=rec["prior"].get) == "fear"
    assert len(rec["stream"][0]["map_trajectory"]) > 1 and rec["stream"][0]["map_trajectory"][-1] == rec["stream"][0]["final_map"]
    assert rec["stream_accuracy_map"] == pytest.approx(np.mean([s["final_map"] == s["truth"] for s in rec["stream"]]))
    assert (tmp_path / "plots" / "reliability.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "pb_posterior.png").stat().st_size > 1000
    assert main(["recognize", "--model", str(model), "--data", str(data_dir), "--prior", "joy:0.5", "--context", "won"]) == 2
    assert "not both" in capsys.readouterr().err

    assert main(["calibrate", "--model", str(model), "--data", str(val), "--pb-mode", "region"]) == 0
    assert json.loads(capsys.readouterr().out)["pb_mode"] == "region"

    gen = tmp_path / "gen"
    assert main(["generate", "--model", str(model), "--emotion", "joy:0.7,sadness:0.3", "--seconds", "0.5",
                 "--out", str(gen)]) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["state"] == pytest.approx({"joy": 0.7, "sadness": 0.3, "fear": 0.0})
    (name, pb), = g["pb"].items()
    from emosim.model.checkpoint import load_checkpoint

    names, cents = load_checkpoint(model)[0].centroids()
    assert np.allclose(pb, 0.7 * cents[names.index("joy")] + 0.3 * cents[names.index("sadness")])
    assert Clip.load(g["written"][0]).emotion == "joy"
    assert main(["generate", "--model", str(model), "--context", "praised", "--seconds", "0.5", "--out", str(gen)]) == 0
    assert "mix_praised" in json.loads(capsys.readouterr().out)["written"][0]
    assert main(["generate", "--model", str(model), "--emotion", "happy:1", "--out", str(gen)]) == 2
    assert "unknown emotion 'happy'" in capsys.readouterr().err


def test_a_checkpoint_from_before_the_posterior_still_recognises(tmp_path, data_dir, capsys, monkeypatch):
    import dataclasses

    from emosim.model.checkpoint import save_checkpoint
    from emosim.model.config import fast
    from emosim.model.train import train

    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    clips = [toy_clip(e, "walk", take=0, seconds=0.7, fps=30.0) for e in ("joy", "sadness")]
    model = dataclasses.replace(train(clips, fast().with_(hidden=6, epochs=1)).model, likelihood=None)
    old = save_checkpoint(tmp_path / "old.pt", model)
    assert main(["recognize", "--model", str(old), "--data", str(data_dir), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["per_clip"] is None and rec["accuracy_map"] is None and "retrain" in rec["posterior_note"]
    assert len(rec["results"]) == 6 and {r["recognised"] for r in rec["results"]} <= {"joy", "sadness"}
    assert main(["recognize", "--model", str(old), "--data", str(data_dir), "--prior", "joy:0.5"]) == 2
    assert "no likelihood model" in capsys.readouterr().err


# ---- training that survives: --out checked first, periodic checkpoints, kill -9 / SIGTERM then --resume

_EPOCHS = 400  # a tiny walk set: a couple of seconds of training, long enough to be killed in the middle


@pytest.fixture(scope="module")
def train_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("train_clips")
    for e in ("joy", "sadness", "fear"):
        c = toy_clip(e, "walk", take=0, seconds=0.5, fps=30.0)
        c.save(d / f"{c.name}.npz")
    return d


def _train_cmd(data, out, *extra):
    import sys

    return [sys.executable, "-m", "emosim", "train", "--data", str(data), "--behaviour", "walk", "--out", str(out),
            "--seed", "3", "--interval-prior", "0", *extra]


def _run_env():
    import os
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    return {**os.environ, "PYTHONPATH": str(root), "EMOSIM_NO_PROGRESS": "1", "OMP_NUM_THREADS": "1"}, root


@pytest.fixture(scope="module")
def straight_run(train_folder, tmp_path_factory):
    """The uninterrupted run every interrupted one must end equal to."""
    import subprocess

    from emosim.model.checkpoint import load_checkpoint

    out = tmp_path_factory.mktemp("straight") / "walk.pt"
    env, root = _run_env()
    subprocess.run(_train_cmd(train_folder, out, "--epochs", str(_EPOCHS)), check=True, env=env, cwd=root,
                   capture_output=True)
    return load_checkpoint(out)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["kill9", "sigterm"])
def test_a_killed_training_resumes_to_the_uninterrupted_weights(tmp_path, train_folder, straight_run, how):
    import signal
    import subprocess
    import time

    from emosim.model.checkpoint import load_checkpoint
    from emosim.model.rnnpb import PARAM_NAMES

    out = tmp_path / "walk.pt"
    env, root = _run_env()
    proc = subprocess.Popen(_train_cmd(train_folder, out, "--epochs", str(_EPOCHS), "--checkpoint-every", "5"),
                            env=env, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while not out.exists():  # the first periodic checkpoint
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.01)
    time.sleep(np.random.default_rng(17 + len(how)).uniform(0.0, 0.3))  # seeded random moment after it
    proc.send_signal(signal.SIGKILL if how == "kill9" else signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    _, stopped = load_checkpoint(out)
    assert 5 <= stopped.epoch < _EPOCHS  # really interrupted in the middle
    if how == "kill9":
        assert proc.returncode == -signal.SIGKILL
    else:  # the handler saved the epoch it stopped at, then one line and 128 + 15
        assert proc.returncode == 143, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "stopped by SIGTERM" in lines[0] and "--resume" in lines[0], err
        assert f"after epoch {stopped.epoch} of {_EPOCHS}" in lines[0]

    res = subprocess.run(_train_cmd(train_folder, out, "--resume"), env=env, cwd=root, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    model, state = load_checkpoint(out)
    ref_model, ref_state = straight_run
    assert state.epoch == _EPOCHS and state.history == ref_state.history
    assert all(torch.equal(model.net.params[k], ref_model.net.params[k]) for k in PARAM_NAMES)
    assert torch.equal(model.rho, ref_model.rho)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # a temp cut by kill -9 is gone


def test_two_identical_runs_write_identical_checkpoints(tmp_path, data_dir, capsys, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    for name in ("a", "b"):
        assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(tmp_path / name / "walk.pt"),
                     "--epochs", "2", "--seed", "1"]) == 0
    capsys.readouterr()
    assert (tmp_path / "a" / "walk.pt").read_bytes() == (tmp_path / "b" / "walk.pt").read_bytes()
    assert (tmp_path / "a" / "walk.config.json").read_text() == (tmp_path / "b" / "walk.config.json").read_text()


@pytest.mark.parametrize("where", ["proc", "folder", "under_a_file"])
def test_an_unwritable_out_fails_before_training(tmp_path, data_dir, capsys, monkeypatch, where):
    import sys

    import emosim.model.train  # noqa: F401  (the package's `train` attribute is the function, not this module)

    train_module = sys.modules["emosim.model.train"]

    def must_not_train(*args, **kwargs):
        raise AssertionError("training started before --out was checked")

    monkeypatch.setattr(train_module, "train", must_not_train)
    (tmp_path / "file.txt").write_text("x")
    out = {"proc": "/proc/x.pt", "folder": str(tmp_path), "under_a_file": str(tmp_path / "file.txt" / "x.pt")}[where]
    assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("emosim train: error: --out ") and out in err[0], err


@pytest.mark.slow
def test_an_ensemble_file_is_calibrated_and_recognize_reads_it(tmp_path, data_dir, capsys, monkeypatch):
    """emosim ensemble fits its temperatures on validation clips; recognize --ensemble: per clip, the mixture of each
    member's own posterior over the ensemble's temperature; --stream through the ensemble filter."""
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    val = tmp_path / "val"
    for e in ("joy", "sadness", "fear"):
        for k in (7, 8):
            c = toy_clip(e, "walk", take=k, seconds=0.7, fps=30.0)
            c.save(val / f"{c.name}.npz")
    paths = [tmp_path / f"walk_s{s}.pt" for s in (0, 1)]
    for seed, path in zip((0, 1), paths):
        assert main(["train", "--data", str(data_dir), "--behaviour", "walk", "--out", str(path), "--epochs", "3",
                     "--seed", str(seed), "--validation", str(val)]) == 0
        capsys.readouterr()
    single = []
    for path in paths:
        assert main(["recognize", "--model", str(path), "--data", str(data_dir), "--json"]) == 0
        single.append(json.loads(capsys.readouterr().out))
    ens_file = tmp_path / "sub" / "walk_ensemble.json"
    assert main(["ensemble", "--models", *map(str, paths), "--data", str(val), "--out", str(ens_file)]) == 0
    made = json.loads(capsys.readouterr().out)
    t, ts = made["temperature"], made["stream_temperature"]
    assert made["clips"] == 6 and t > 0 and ts > 0 and made["members"] == [str(p) for p in paths]
    saved = json.loads(ens_file.read_text())
    assert saved["format"] == "emosim-ensemble" and saved["members"] == ["../walk_s0.pt", "../walk_s1.pt"]

    assert main(["recognize", "--ensemble", str(ens_file), "--data", str(data_dir), "--json", "--stream"]) == 0
    ens = json.loads(capsys.readouterr().out)
    assert ens["ensemble"]["file"] == str(ens_file) and len(ens["ensemble"]["members"]) == 2
    assert ens["ensemble"]["members_accuracy_map"] == pytest.approx([s["accuracy_map"] for s in single])
    assert ens["accuracy"] == single[0]["accuracy"]  # the PB reading is the first member's
    assert ens["temperature"] == pytest.approx(t) and ens["calibrated"]
    for row, a, b in zip(ens["per_clip"], single[0]["per_clip"], single[1]["per_clip"]):
        assert row["file"] == a["file"] == b["file"]
        mix = np.array([(a["posterior"][e] + b["posterior"][e]) / 2 for e in ens["emotions"]])
        hand = mix ** (1 / t) / (mix ** (1 / t)).sum()  # the mixture over the ensemble's own temperature
        assert np.allclose([row["posterior"][e] for e in ens["emotions"]], hand, atol=1e-9)
    assert len(ens["stream"][0]["map_trajectory"]) > 1 and "stream_accuracy_map" in ens

    assert main(["recognize", "--data", str(data_dir)]) == 2  # neither --model nor --ensemble
    assert "one of them" in capsys.readouterr().err
    other = tmp_path / "two.pt"  # a network of two emotions cannot join
    two = tmp_path / "two_clips"
    two.mkdir()
    for f in data_dir.glob("*.npz"):
        if "fear" not in f.name:
            (two / f.name).write_bytes(f.read_bytes())
    assert main(["train", "--data", str(two), "--behaviour", "walk", "--out", str(other), "--epochs", "3"]) == 0
    capsys.readouterr()
    assert main(["ensemble", "--models", str(paths[0]), str(other), "--data", str(val), "--out",
                 str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert str(other) in err and "expected the first member's" in err and not (tmp_path / "bad.json").exists()
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"format": "emosim-ensemble", "members": []}))
    assert main(["recognize", "--ensemble", str(broken), "--data", str(data_dir)]) == 2
    assert "broken.json" in capsys.readouterr().err
