"""The posterior's figures are written (atomically, as PNG) from the data they are given."""

from __future__ import annotations

import numpy as np
from PIL import Image

from emosim.model.calibration import calibration
from emosim.plots import plot_posterior_stream, plot_reliability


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
