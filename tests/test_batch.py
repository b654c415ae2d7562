"""emosim.batch: the same table on the local pool and on Ray, crashes retried once, reruns resume, failures kept.

Most tests run a tiny item function (a few arithmetic operations on a shared array), so the
scheduling is what they test; the pipeline item (retarget -> track -> report) runs in the
slow tests on 1 s synthetic clips.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from emosim.batch import BatchItem, item_key, read_parquet_rows, run_batch
from emosim.errors import ConfigError

pytest.importorskip("pyarrow", reason="the batch table is read back from results.parquet: pip install 'emosim[batch]' (in [dev])")

N_ITEMS = 12


def toy_item(item: BatchItem, shared) -> dict:
    """A deterministic row from the item's number and the shared array; logs each call; crashes or fails on demand."""
    p = item.payload
    if p.get("log"):
        with open(p["log"], "a") as fh:
            fh.write(item.name + "\n")
    if p.get("crash_always") or (p.get("crash_marker") and not os.path.exists(p["crash_marker"])):
        if p.get("crash_marker"):
            Path(p["crash_marker"]).touch()
        os._exit(3)  # the worker process dies mid-item, once
    if p.get("fail"):
        raise ValueError(f"item {item.name}: cannot be read")
    x = shared["array"]
    return {"emotion": ("joy", "sadness", "fear")[p["i"] % 3], "value": float(x[p["i"]::N_ITEMS].sum()),
            "completed": p["i"] % 4 != 0, "frames": int(x.shape[0]) + p["i"]}


def shared_view_item(item: BatchItem, shared) -> dict:
    """Where the shared array came from: which process and object, and whether it is writeable."""
    x = shared["array"]
    return {"pid": os.getpid(), "object": id(x), "writeable": bool(x.flags.writeable)}


def toy_items(tmp_path: Path, **extra) -> list[BatchItem]:
    items = []
    for i in range(N_ITEMS):
        payload = {"i": i, **{k: (v(i) if callable(v) else v) for k, v in extra.items()}}
        payload = {k: v for k, v in payload.items() if v is not None}
        items.append(BatchItem(f"clip_{i:02d}.npz", item_key(f"input {i}", {"toy": 1}), payload))
    return items


@pytest.fixture(scope="module")
def shared():
    return {"array": np.arange(240_000, dtype=np.float64) / 7.0}  # 1.9 MB: crosses once, not per task


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="the Ray backend is the optional extra: pip install 'emosim[ray]' (in [dev])")
    from emosim.batch import init_ray

    init_ray(num_cpus=2)
    yield ray
    ray.shutdown()


def table_without_timing(out: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "seconds"} for row in read_parquet_rows(out / "results.parquet")]


def test_local_batch_writes_one_row_per_item_in_order(tmp_path, shared):
    res = run_batch(toy_items(tmp_path), tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert [r["item"] for r in rows] == [f"clip_{i:02d}.npz" for i in range(N_ITEMS)]
    assert all(r["status"] == "ok" and r["error"] is None for r in rows)
    assert rows[5]["value"] == pytest.approx(float(shared["array"][5::N_ITEMS].sum()))
    assert res.computed == N_ITEMS and res.skipped == 0 and res.failed == 0
    csv_lines = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("item,status,error,seconds,emotion,value") and len(csv_lines) == N_ITEMS + 1
    assert (tmp_path / "out" / "results.md").read_text().count("\n| clip_") == N_ITEMS
    records = sorted((tmp_path / "out" / "items").glob("*.json"))
    assert len(records) == N_ITEMS and json.loads(records[0].read_text())["status"] == "ok"


def test_local_pool_sends_the_shared_object_once_per_worker(tmp_path, shared):
    res = run_batch(toy_items(tmp_path), tmp_path / "out", shared_view_item, shared, workers=2)
    by_pid: dict[int, set[int]] = {}
    for row in res.rows:
        by_pid.setdefault(row["pid"], set()).add(row["object"])
    assert all(len(objects) == 1 for objects in by_pid.values()), by_pid  # one unpickled copy per process


def test_a_failing_item_is_recorded_and_the_rest_complete(tmp_path, shared):
    items = toy_items(tmp_path, fail=lambda i: True if i == 7 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert [r["status"] for r in rows].count("ok") == N_ITEMS - 1
    assert rows[7]["status"] == "failed" and "ValueError: item clip_07.npz: cannot be read" in rows[7]["error"]
    assert res.failed == 1
    # a rerun keeps the failure unless asked to try it again
    assert run_batch(items, tmp_path / "out", toy_item, shared).computed == 0
    assert run_batch(items, tmp_path / "out", toy_item, shared, retry_failed=True).computed == 1


def test_a_killed_worker_is_retried_and_its_item_appears_once(tmp_path, shared):
    items = toy_items(tmp_path, crash_marker=lambda i: str(tmp_path / "crashed") if i == 4 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=2)
    rows = table_without_timing(tmp_path / "out")
    assert (tmp_path / "crashed").exists()  # the crash did happen
    assert sorted(r["item"] for r in rows) == sorted({i.name for i in items}) and len(rows) == N_ITEMS
    assert all(r["status"] == "ok" for r in rows)
    assert res.retried >= 1


def test_an_item_that_always_kills_its_worker_fails_after_the_retries(tmp_path, shared):
    items = toy_items(tmp_path)[:3]
    items[1] = BatchItem(items[1].name, items[1].key, {**items[1].payload, "crash_always": True})
    res = run_batch(items, tmp_path / "out", toy_item, shared, workers=1, max_retries=1)
    assert [r["status"] for r in res.rows] == ["ok", "failed", "ok"]
    assert "died on each of 2 attempts" in res.rows[1]["error"]


@pytest.mark.parametrize("backend", ["local", pytest.param("ray", marks=pytest.mark.slow)])
def test_a_rerun_after_an_interruption_computes_only_the_unfinished_items(tmp_path, shared, backend, request):
    if backend == "ray":
        request.getfixturevalue("ray_cluster")
    log = tmp_path / "calls.log"
    items = toy_items(tmp_path, log=str(log))
    seen = []

    def stop_after_five(item, record):
        seen.append(item.name)
        if len(seen) == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(items, tmp_path / "out", toy_item, shared, backend, workers=2, on_result=stop_after_five)
    finished = len(list((tmp_path / "out" / "items").glob("*.json")))
    assert finished == 5
    log.write_text("")
    res = run_batch(items, tmp_path / "out", toy_item, shared, backend, workers=2)
    recomputed = log.read_text().split()
    assert res.skipped == 5 and res.computed == N_ITEMS - 5
    assert len(recomputed) == N_ITEMS - 5 and not set(recomputed) & set(seen)
    assert len(res.rows) == N_ITEMS and all(r["status"] == "ok" for r in res.rows)


def test_a_changed_config_is_computed_again(tmp_path, shared):
    items = toy_items(tmp_path)
    run_batch(items, tmp_path / "out", toy_item, shared, workers=1)
    changed = [BatchItem(i.name, item_key(f"input {i.payload['i']}", {"toy": 2}), i.payload) for i in items]
    assert run_batch(changed, tmp_path / "out", toy_item, shared, workers=1).computed == N_ITEMS


def test_bad_batch_settings_are_refused(tmp_path, shared):
    items = toy_items(tmp_path)
    with pytest.raises(ConfigError, match="backend 'dask'"):
        run_batch(items, tmp_path, toy_item, shared, backend="dask")
    with pytest.raises(ConfigError, match="workers=0"):
        run_batch(items, tmp_path, toy_item, shared, workers=0)
    with pytest.raises(ConfigError, match="same name: clip_00.npz"):
        run_batch(items + items[:1], tmp_path, toy_item, shared)


def test_the_ray_backend_without_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    import sys

    from emosim.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    (tmp_path / "clips").mkdir()
    assert main(["batch", str(tmp_path / "clips"), "--out", str(tmp_path / "out"), "--backend", "ray"]) == 2
    assert "pip install 'emosim[ray]'" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_gives_the_same_table_as_the_local_pool(tmp_path, shared, ray_cluster):
    items = toy_items(tmp_path)
    run_batch(items, tmp_path / "local", toy_item, shared, backend="local", workers=2)
    res = run_batch(items, tmp_path / "ray", toy_item, shared, backend="ray")
    assert res.computed == N_ITEMS
    assert table_without_timing(tmp_path / "ray") == table_without_timing(tmp_path / "local")


@pytest.mark.slow
def test_ray_tasks_read_the_shared_array_from_the_object_store(tmp_path, shared, ray_cluster):
    res = run_batch(toy_items(tmp_path)[:4], tmp_path / "out", shared_view_item, shared, backend="ray")
    assert not any(r["writeable"] for r in res.rows)  # zero-copy views of one put, not per-task copies


@pytest.mark.slow
def test_ray_retries_a_killed_worker_and_its_item_appears_once(tmp_path, shared, ray_cluster):
    items = toy_items(tmp_path, crash_marker=lambda i: str(tmp_path / "crashed") if i == 4 else None)
    res = run_batch(items, tmp_path / "out", toy_item, shared, backend="ray")
    rows = table_without_timing(tmp_path / "out")
    assert (tmp_path / "crashed").exists()
    assert [r["item"] for r in rows] == [i.name for i in items]
    assert all(r["status"] == "ok" for r in rows)
    assert res.retried == 1
    local = run_batch(toy_items(tmp_path), tmp_path / "local", toy_item, shared, workers=2)
    assert rows == [{k: v for k, v in r.items() if k != "seconds"} for r in local.rows]


# ---- the evaluation item and the command ----------------------------------------------------------------------

FAST_PIPELINE = ["--modes", "balance", "--no-feasibility", "--no-self-collision", "--retarget", "fast"]


@pytest.mark.slow
def test_batch_command_reports_every_clip_of_a_folder_and_a_broken_file(tmp_path, capsys):
    from emosim.cli import main
    from emosim.data.synth import synth_clip

    clips = tmp_path / "clips"
    for emotion in ("joy", "sadness"):
        synth_clip(emotion, "walk", duration_s=1.0, fps=30.0).save(clips / f"{emotion}_walk.npz")
    (clips / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n")
    out = tmp_path / "out"
    assert main(["batch", str(clips), "--out", str(out), "--workers", "2", "--json", *FAST_PIPELINE]) == 0
    counts = json.loads(capsys.readouterr().out)
    assert counts["items"] == 3 and counts["computed"] == 3 and counts["failed"] == 1
    rows = {r["item"]: r for r in read_parquet_rows(out / "results.parquet")}
    assert rows["broken.bvh"]["status"] == "failed" and "broken.bvh:2" in rows["broken.bvh"]["error"]
    for emotion in ("joy", "sadness"):
        row = rows[f"{emotion}_walk.npz"]
        assert row["status"] == "ok" and row["emotion"] == emotion and row["behaviour"] == "walk"
        assert isinstance(row["balance.completed"], bool) and row["frames"] == 31
        assert row["reference.foot_skate_cm_s_mean"] >= 0 and "pd.completed" not in row
    by_emotion = {r["emotion"]: r for r in read_parquet_rows(out / "by_emotion.parquet")}
    assert set(by_emotion) == {"joy", "sadness"}
    assert by_emotion["joy"]["balance completed"] == float(rows["joy_walk.npz"]["balance.completed"])
    assert (out / "by_emotion.png").stat().st_size > 0
    assert main(["batch", str(clips), "--out", str(out), "--json", *FAST_PIPELINE]) == 0  # nothing left to do
    assert json.loads(capsys.readouterr().out)["computed"] == 0


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from rnnpb_toy import toy_clip

    from emosim.model import get_preset, train
    from emosim.model.checkpoint import save_checkpoint

    clips = [toy_clip(e, "walk", seconds=0.5, fps=30.0) for e in ("joy", "sadness", "fear")]
    res = train(clips, get_preset("fast").with_(hidden=6, epochs=4, fps=None))
    return save_checkpoint(tmp_path_factory.mktemp("model") / "walk.pt", res.model, res.state)


def test_a_generation_spec_gives_models_x_targets_x_seconds(tmp_path, checkpoint):
    from emosim.batch import generation_items

    spec = tmp_path / "spec.toml"
    spec.write_text(f'models = ["{checkpoint}"]\npb = ["trained", "0.3,0.7"]\nseconds = [0.5, 1]\nfps = 30\n')
    items, shared = generation_items(spec, {"modes": ["balance"]})
    names = [i.name for i in items]
    assert len(items) == (3 + 1) * 2 and "walk/joy/0.5s" in names and "walk/pb_0.30_0.70/1s" in names
    assert len({i.key for i in items}) == len(items)
    assert set(shared["models"]) == {str(Path(checkpoint).resolve())}
    again, _ = generation_items(spec, {"modes": ["balance"]})
    other, _ = generation_items(spec, {"modes": ["pd"]})
    assert [i.key for i in again] == [i.key for i in items] and not {i.key for i in other} & {i.key for i in items}


@pytest.mark.parametrize("text, message", [
    ('models = []', "models=[]"),
    ('models = ["m.pt"]\nseconds = [0]', "seconds=[0]"),
    ('models = ["m.pt"]\nframes = 3', "unknown key(s) frames"),
    ('models = ["m.pt"', "cannot parse"),
])
def test_a_bad_generation_spec_is_refused_with_one_line(tmp_path, text, message):
    from emosim.batch import read_spec

    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_spec(spec)
    assert message in str(err.value) and str(spec) in str(err.value)


@pytest.mark.slow
def test_batch_of_a_generation_spec_runs_each_generated_motion(tmp_path, checkpoint):
    from emosim.batch import PipelineConfig, generation_items

    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"models": [str(checkpoint)], "pb": ["trained"], "seconds": [0.5], "fps": 30}))
    config = PipelineConfig(modes=("balance",), feasibility=False, self_collision=False, retarget="fast")
    items, shared = generation_items(spec, config.to_dict())
    res = run_batch(items, tmp_path / "out", shared=shared, workers=2)
    assert [r["item"] for r in res.rows] == ["walk/joy/0.5s", "walk/sadness/0.5s", "walk/fear/0.5s"]
    assert [r["emotion"] for r in res.rows] == ["joy", "sadness", "fear"]
    assert all(r["status"] == "ok" and r["frames"] == 16 for r in res.rows), [r["error"] for r in res.rows]


# ---- sweeps ---------------------------------------------------------------------------------------------------

def test_seeds_and_settings_parse_into_a_grid():
    from emosim.batch.sweep import parse_seeds, parse_settings

    assert parse_seeds("0-3,7,2") == [0, 1, 2, 3, 7]
    assert parse_settings(["epochs=5", "hidden=8,16"]) == [{"epochs": 5, "hidden": 8}, {"epochs": 5, "hidden": 16}]
    assert parse_settings([]) == [{}]
    for bad in ("3-1", "a", "-2", "0-5000"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)
    for bad in (["epochs"], ["seed=3"], ["epochs=1", "epochs=2"]):
        with pytest.raises(ConfigError, match="--set"):
            parse_settings(bad)


def test_sweep_items_are_checked_before_any_run(tmp_path):
    from emosim.batch.sweep import sweep_items

    items = sweep_items("case2", [0, 1], [{"hidden": 8}, {"hidden": 16}], tmp_path)
    assert [i.name for i in items] == ["case2/seed=0/hidden=8", "case2/seed=1/hidden=8", "case2/seed=0/hidden=16",
                                       "case2/seed=1/hidden=16"]
    assert len({i.key for i in items}) == 4 and len({i.payload["out"] for i in items}) == 4
    with pytest.raises(ConfigError, match="unknown setting 'hiden'"):
        sweep_items("case2", [0], [{"hiden": 8}], tmp_path)
    with pytest.raises(ConfigError, match="needs --data"):
        sweep_items("bandai", [0], [{}], tmp_path)


def test_aggregate_gives_mean_spread_and_count_per_setting():
    from emosim.batch.sweep import aggregate

    rows = [{"item": f"s{k}", "status": "ok", "seed": k, "settings": "a", "accuracy": acc, "flag": k == 0}
            for k, acc in enumerate((0.5, 0.7, 0.9))]
    rows += [{"item": "b", "status": "ok", "seed": 0, "settings": "b", "accuracy": 0.2, "flag": True},
             {"item": "c", "status": "failed", "seed": 1, "settings": "b", "accuracy": None}]
    summary = {(r["settings"], r["figure"]): r for r in aggregate(rows)}
    a = summary[("a", "accuracy")]
    assert a["n"] == 3 and a["mean"] == pytest.approx(0.7)
    assert a["std"] == pytest.approx(np.std([0.5, 0.7, 0.9], ddof=1))
    assert (a["min"], a["max"]) == (0.5, 0.9) and summary[("a", "flag")]["mean"] == pytest.approx(1 / 3)
    assert summary[("b", "accuracy")]["n"] == 1 and summary[("b", "accuracy")]["std"] == 0.0


@pytest.mark.slow
def test_sweep_command_runs_case2_per_seed_and_aggregates(tmp_path, capsys):
    from emosim.cli import main

    out = tmp_path / "sweep"
    tiny = ["--set", "hidden=6", "--set", "epochs=3", "--set", "max_iterations=3", "--set", "stream_window=10"]
    assert main(["sweep", "case2", "--seeds", "0-1", *tiny, "--out", str(out), "--workers", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["computed"] == 2
    rows = read_parquet_rows(out / "results.parquet")
    assert [r["seed"] for r in rows] == [0, 1] and all(r["status"] == "ok" for r in rows)
    summary = {r["figure"]: r for r in read_parquet_rows(out / "summary.parquet")}
    accuracy = [r["accuracy"] for r in rows]
    assert summary["accuracy"]["n"] == 2 and summary["accuracy"]["mean"] == pytest.approx(np.mean(accuracy))
    for row in rows:  # each run's own outputs, in its own folder
        assert len(list((out / "runs").glob(f"case2_seed={row['seed']}_*/case2.json"))) == 1



def test_pipeline_config_search_runs_in_balance_and_keeps_old_keys():
    from emosim.batch import PipelineConfig
    from emosim.errors import ConfigError
    from emosim.sim.search import SearchConfig

    plain, searched = PipelineConfig(), PipelineConfig(search=True)
    assert "search" not in plain.to_dict()  # items keyed before the option existed keep their keys
    assert searched.to_dict()["search"] is True
    for config in (plain, searched):
        assert PipelineConfig.from_dict(config.to_dict()) == config
    assert plain.report_config().track.search is None
    assert isinstance(searched.report_config().track.search, SearchConfig)
    with pytest.raises(ConfigError, match="search"):
        PipelineConfig(modes=("pd",), search=True)


def test_pipeline_config_balance_settings_reach_the_controller_and_key_the_items():
    from emosim.batch import PipelineConfig
    from emosim.errors import ConfigError

    plain = PipelineConfig()
    tuned = PipelineConfig(balance={"mu": 0.9, "com_plan": False})
    assert "balance" not in plain.to_dict()  # items keyed before the option existed keep their keys
    assert tuned.to_dict()["balance"] == {"com_plan": False, "mu": 0.9}
    assert PipelineConfig.from_dict(tuned.to_dict()) == tuned
    # The same settings in another order are the same items.
    assert PipelineConfig(balance=(("mu", 0.9), ("com_plan", False))) == tuned
    balance = tuned.report_config().track.balance
    assert (balance.mu, balance.com_plan, balance.com_margin_m) == (0.9, False, 0.02)
    assert plain.report_config().track.balance.mu == 0.7
    with pytest.raises(ConfigError, match="modes"):
        PipelineConfig(modes=("pd",), balance={"mu": 0.9})
    with pytest.raises(ConfigError, match="mux"):
        PipelineConfig(balance={"mux": 0.9}).report_config()
