"""`emosim train | recognize | generate` end to end on tiny clips written to a folder."""

from __future__ import annotations

import json

import numpy as np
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
