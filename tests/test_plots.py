"""The figures are PNGs drawn from the data they are given, written atomically (a crash leaves the old file)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from emosim.model.calibration import calibration
from emosim.plots import plot_distance_table, plot_posterior_stream, plot_reliability


def _png(path) -> tuple[int, int]:
    with Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


def test_reliability_diagram_with_a_baseline_and_empty_bins(tmp_path):
    post = np.array([[0.9, 0.1], [0.6, 0.4], [0.95, 0.05]])
    bins = calibration(post, np.array([0, 1, 0])).bins
    base = calibration(np.full((3, 2), 0.5), np.array([0, 1, 0])).bins
    plot_reliability(bins, tmp_path / "rel.png", title="t", baseline=base)
    assert _png(tmp_path / "rel.png") == (420, 420)
    assert [p.name for p in tmp_path.iterdir()] == ["rel.png"]  # no temporary file left behind


def test_posterior_stream_figure_has_a_panel_for_the_pb_lag_only_when_given(tmp_path):
    t = np.arange(60) / 30.0
    post = np.tile([0.7, 0.2, 0.1], (60, 1))
    plot_posterior_stream(t, post, ["a", "b", "c"], tmp_path / "one.png", switch_s=1.0)
    plot_posterior_stream(t, post, ["a", "b", "c"], tmp_path / "two.png", switch_s=1.0,
                          pb_confidence=np.linspace(0, 1, 60), pb_labels=["a"] * 30 + ["b"] * 30)
    (w1, h1), (w2, h2) = _png(tmp_path / "one.png"), _png(tmp_path / "two.png")
    assert w1 == w2 and h2 > 1.8 * h1


def test_distance_heatmap_is_written_atomically(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    path = tmp_path / "t.png"
    path.write_bytes(b"the previous figure")
    real_savefig = Figure.savefig

    def crash(self, fname, *args, **kwargs):
        with open(fname, "wb") as f:
            f.write(b"half a PNG")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", crash)
    with pytest.raises(OSError, match="disk full"):
        plot_distance_table(["a", "b"], np.array([[0.0, 1.0], [1.0, 0.0]]), path)
    # a crash mid-write leaves the old file whole and no temporary beside it
    assert path.read_bytes() == b"the previous figure" and [p.name for p in tmp_path.iterdir()] == ["t.png"]
    monkeypatch.setattr(Figure, "savefig", real_savefig)
    plot_distance_table(["a", "b"], np.array([[0.0, 1.0], [1.0, 0.0]]), path)
    assert _png(path) == (480, 400) and [p.name for p in tmp_path.iterdir()] == ["t.png"]
