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
    assert 0.0 <= rec["accuracy"] <= 1.0 and len(rec["iterations"]) == 6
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


def test_bad_input_is_one_line_error(tmp_path, data_dir, capsys):
    assert main(["train", "--data", str(tmp_path / "nope"), "--behaviour", "walk", "--out", str(tmp_path / "m.pt")]) == 2
    assert "expected 'synth' or a folder" in capsys.readouterr().err
    assert main(["train", "--data", str(data_dir), "--behaviour", "stand", "--out", str(tmp_path / "m.pt")]) == 2
    assert "no clips with behaviour 'stand'" in capsys.readouterr().err
    assert main(["recognize", "--model", str(tmp_path / "missing.pt"), "--data", str(data_dir)]) == 2
    assert "no such checkpoint" in capsys.readouterr().err
