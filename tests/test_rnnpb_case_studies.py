"""Case-study plumbing: Table 2 formats, figures and reports (tiny networks; accuracy is tested in the slow tests)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from emosim.model.case_studies import (MIDPOINT_FEATURES, case1_generation, case2_recognition, features_between, table_csv,
                                       table_markdown)
from emosim.model.config import fast


def test_table_formats():
    names = ["joy", "sadness"]
    table = np.array([[0.1, 0.9], [0.8, 0.2]])
    csv = table_csv(names, table).splitlines()
    assert csv[0] == "train\\recognised,joy,sadness" and csv[1].startswith("joy,0.100000,")
    md = table_markdown(names, table, "T")
    assert "| joy | **0.1000** | 0.9000 |" in md and "| sadness | 0.8000 | **0.2000** |" in md


@pytest.mark.slow
def test_case2_writes_table_figures_and_report(tmp_path, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    tiny = fast().with_(hidden=8, epochs=5, max_iterations=5, stream_window=10)
    report = case2_recognition(tmp_path, preset=tiny, duration_s=1.0)
    for name in ("table2.csv", "table2.md", "table2.png", "pb_space.png", "case2.json", "case2_stand.pt"):
        assert (tmp_path / name).is_file(), name
    saved = json.loads((tmp_path / "case2.json").read_text())
    assert saved["accuracy"] == report["accuracy"] and len(saved["iterations"]) == 10
    assert np.array(saved["distance_table"]["values"]).shape == (5, 5)
    assert saved["streaming"]["per_frame_ms"] > 0


@pytest.mark.slow
def test_case1_reports_closed_loop_and_midpoints(tmp_path, monkeypatch):
    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    tiny = fast().with_(hidden=8, epochs=3, max_iterations=5)
    report = case1_generation(tmp_path, preset=tiny, behaviours=("walk",), duration_s=1.0, long_seconds=2.0)
    walk = report["behaviours"]["walk"]
    assert len(walk["midpoints"]) == 10 and len(walk["closed_loop"]) == 5
    for name, m in walk["midpoints"].items():
        # "between" is the midpoint's features against its two parents', and n_between counts it
        a, b = name.split("+")
        assert m["between"] == features_between(m["features"], m["parents"][a], m["parents"][b], 0.05), name
        assert m["n_between"] == sum(m["between"].values()) and list(m["features"]) == list(MIDPOINT_FEATURES)
    assert walk["midpoints_failing"] == sorted(n for n, m in walk["midpoints"].items() if m["n_between"] < 2)
    assert walk["midpoints_between_ge2"] == 10 - len(walk["midpoints_failing"])
    # beside each midpoint, the same check on the data's own blend of the two emotions
    assert all(0 <= m["data_interval_takes_between_ge2"] <= 10 for m in walk["midpoints"].values())
    assert walk["data_interval_failing"] == sorted(n for n, m in walk["midpoints"].items()
                                                   if not m["data_interval_expected_ge2"])
    # per take: a pair is on the list if the data's blend fails it on any of its 10 takes
    assert walk["data_interval_failing_takes"] == sorted(n for n, m in walk["midpoints"].items()
                                                         if m["data_interval_takes_between_ge2"] < 10)
    assert walk["midpoints_failing_where_data_passes"] == [n for n in walk["midpoints_failing"]
                                                           if n not in walk["data_interval_failing_takes"]]
    assert len(list((tmp_path / "generated").glob("walk_*.npz"))) == 15
    long = walk["closed_loop_long"]
    assert all(len(r["motion_energy_mps"]["generated_by_second"]) == 2 for r in long.values())
    assert walk["still_by_end_of_long"] == [n for n, r in long.items() if r["energy_last_second_ratio"] < 0.2]
    rt = walk["round_trip"]
    assert len(rt["trained"]) == 5 and rt["midpoints_total"] == 10 and 0 <= rt["midpoints_nearer"] <= 10
    assert walk["unseen_takes"]["takes"] == [2, 3] and len(walk["unseen_takes"]["labels"]) == 10


def test_walk_contents_study_leaves_one_content_out_and_generates_from_one(tmp_path, monkeypatch):
    from emosim.constants import EMOTIONS
    from emosim.data.synth import synth_clip
    from emosim.model.case_studies import walk_contents_study
    from emosim.model.checkpoint import load_checkpoint

    monkeypatch.setenv("EMOSIM_NO_PROGRESS", "1")
    # Two "contents" (synthetic takes standing in for Bandai's walk / walk-back), one clip per emotion each.
    clips = {(content, e): synth_clip(e, "walk", take=k, duration_s=1.0, fps=30.0)
             for k, content in enumerate(("walk", "walk-back")) for e in EMOTIONS}
    tiny = fast().with_(hidden=8, epochs=3, max_iterations=5)
    report = walk_contents_study(clips, tmp_path, preset=tiny, generation_content="walk-back", midpoint_seconds=1.0)
    assert [f["held_out"] for f in report["folds"]] == ["walk", "walk-back"]
    assert report["n_recognised"] == 10 and all(f["truth"] == list(EMOTIONS) for f in report["folds"])
    n_correct = sum(label == truth for f in report["folds"] for label, truth in zip(f["labels"], f["truth"]))
    assert report["accuracy"] == n_correct / 10
    gen = report["generation"]
    assert gen["content"] == "walk-back" and len(gen["midpoints"]) == 10 and len(gen["closed_loop_10s"]) == 5
    assert gen["round_trip"]["midpoints_total"] == 10
    model, _ = load_checkpoint(tmp_path / "walk.pt")
    # the generation net saw only the chosen content: one sequence per emotion, take 1
    assert model.emotions == list(EMOTIONS) and model.takes == [1] * 5
    assert json.loads((tmp_path / "study.json").read_text())["accuracy"] == report["accuracy"]


def test_bandai_walk_study_names_the_folder_without_files(tmp_path):
    from emosim.errors import DataError
    from emosim.model.case_studies import bandai_walk_study

    with pytest.raises(DataError, match=str(tmp_path)):
        bandai_walk_study(tmp_path, tmp_path / "out")


def test_experiment_cli_refuses_a_bad_thread_count(tmp_path, capsys):
    from emosim.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["experiment", "case1", "--out", str(tmp_path), "--threads", "0"])
    assert exc.value.code == 2 and "--threads: 0: expected a positive count" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_experiment_cli_bandai_without_walks_is_a_one_line_error(tmp_path, capsys):
    from emosim.cli.main import main

    assert main(["experiment", "bandai", "--data", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("emosim experiment: error: ") and str(tmp_path) in err[0]


def test_experiment_cli_interval_truth_writes_its_report(tmp_path, capsys, monkeypatch):
    from emosim.cli.main import main
    from emosim.model import case_studies

    calls = []
    real = case_studies.interval_truth_report

    def short(behaviour):
        calls.append(behaviour)
        return real(behaviour, takes=(0,), duration_s=1.0, fps=30.0)

    monkeypatch.setattr(case_studies, "interval_truth_report", short)
    assert main(["experiment", "interval-truth", "--out", str(tmp_path)]) == 0
    saved = json.loads((tmp_path / "interval_truth.json").read_text())
    assert calls == ["stand", "walk"] and sorted(saved) == ["stand", "walk"]
    printed = json.loads(capsys.readouterr().out)
    assert printed["walk"] == {k: saved["walk"][k] for k in ("takes_between_ge2", "takes_total", "expected_ge2")}
    assert saved["walk"]["takes_total"] == 10  # one take of each of the ten pairs


def test_experiment_cli_interval_prior_reaches_the_preset(tmp_path, capsys, monkeypatch):
    from emosim.cli.main import main
    from emosim.model import case_studies

    seen = []

    def fake(out, preset, **kw):
        seen.append(preset.train)
        raise SystemExit(0)  # stop before any training

    monkeypatch.setattr(case_studies, "case2_recognition", fake)
    with pytest.raises(SystemExit):
        main(["experiment", "case2", "--out", str(tmp_path), "--interval-prior", "300", "--seed", "3"])
    assert seen[0].interval_prior == 300.0 and seen[0].seed == 3
    with pytest.raises(SystemExit):
        main(["experiment", "case2", "--out", str(tmp_path)])
    assert seen[1].interval_prior == 100.0  # the fast preset's own
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "case1", "--out", str(tmp_path), "--interval-prior", "-1"])
    assert exc.value.code == 2 and "--interval-prior" in capsys.readouterr().err
