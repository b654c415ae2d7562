"""The batch table without the optional pyarrow (test_batch.py, which reads results.parquet back, needs it)."""

from __future__ import annotations


def test_without_pyarrow_the_table_is_csv_and_markdown(tmp_path, monkeypatch):
    # The parquet file needs the batch extra; without it the same rows still land in CSV and Markdown.
    import csv

    from emosim.batch import table

    monkeypatch.setattr(table, "has_pyarrow", lambda: False)
    rows = [{"item": "a.npz", "status": "ok", "x": 1.5}, {"item": "b.npz", "status": "failed", "error": "bad file"}]
    written = table.write_table(rows, tmp_path)
    assert sorted(p.name for p in written) == ["results.csv", "results.md"]
    assert not (tmp_path / "results.parquet").exists()
    back = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert [r["item"] for r in back] == ["a.npz", "b.npz"] and back[1]["error"] == "bad file"
