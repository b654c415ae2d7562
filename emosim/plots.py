"""Static figures (matplotlib, Agg, written atomically): skeleton strips, bar charts, foot traces, PB space, Table 2 and the posterior's figures."""

from __future__ import annotations

import itertools
import os
from typing import Sequence

import numpy as np

from emosim.constants import BONES, FOOT_INDICES, FOOT_JOINTS, UPPER_BODY_BONES
from emosim.data.clip import Clip
from emosim.io import atomic_path

__all__ = ["plot_skeleton_strip", "plot_feature_bars", "plot_foot_traces", "plot_reliability", "plot_posterior_stream",
           "plot_pb_posterior", "plot_distance_table", "plot_pb_space"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_png(plt, fig, path: str | os.PathLike, dpi: int = 100) -> None:
    """Lay the figure out, write it atomically as PNG, close it."""
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)


def plot_skeleton_strip(clips: Sequence[Clip], path: str | os.PathLike, frames_per_clip: int = 6,
                        titles: Sequence[str] | None = None) -> None:
    """Side view (x forward, z up) of each clip as a strip of stick figures, one row per clip.

    Args:
        clips: clips to draw (26-joint or 9-joint view), one row each.
        path: output PNG.
        frames_per_clip: number of evenly spaced frames drawn per row.
        titles: row labels (default: emotion + behaviour).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(len(clips), 1, figsize=(10, 1.9 * len(clips)), squeeze=False)
    for row, clip in enumerate(clips):
        ax = axes[row, 0]
        bones = BONES if clip.view == "full" else UPPER_BODY_BONES
        idx = np.linspace(0, clip.n_frames - 1, frames_per_clip).round().astype(int)
        span = max(clip.positions[:, :, 0].max() - clip.positions[:, :, 0].min(), 0.5)
        for k, t in enumerate(idx):
            pose = clip.positions[t]
            # Stand clips barely move: spread their frames out so they do not overlap.
            dx = 0.0 if span > 2.0 else k * 0.7 - pose[0, 0]
            for a, b in bones:
                ax.plot([pose[a, 0] + dx, pose[b, 0] + dx], [pose[a, 2], pose[b, 2]], "-", color=f"C{k % 10}", lw=1.5)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_aspect("equal")
        ax.set_yticks([])
        ax.set_xticks([])
        label = titles[row] if titles else f"{clip.emotion} {clip.behaviour}"
        ax.set_ylabel(label, rotation=0, ha="right", va="center")
    _save_png(plt, fig, path, dpi=90)


def plot_feature_bars(table: dict[str, dict[str, float]], path: str | os.PathLike, title: str = "") -> None:
    """One bar panel per feature, bars per row label (e.g. emotion -> {feature: value})."""
    plt = _pyplot()
    labels = list(table)
    features = list(next(iter(table.values())))
    fig, axes = plt.subplots(1, len(features), figsize=(3.2 * len(features), 2.8), squeeze=False)
    for ax, feat in zip(axes[0], features):
        ax.bar(labels, [table[l][feat] for l in labels], color=[f"C{i}" for i in range(len(labels))])
        ax.set_title(feat, fontsize=9)
        ax.tick_params(axis="x", labelrotation=45, labelsize=8)
    if title:
        fig.suptitle(title)
    _save_png(plt, fig, path, dpi=90)


def plot_reliability(bins: Sequence[dict], path: str | os.PathLike, title: str = "",
                     baseline: Sequence[dict] | None = None) -> None:
    """Reliability diagram: accuracy against mean MAP confidence per bin (`emosim.model.calibration.reliability`).

    Args:
        bins: the bins ({"lower", "upper", "count", "confidence", "accuracy"}).
        path: output PNG.
        title: figure title.
        baseline: another set of bins drawn beside (e.g. the PB-distance softmax).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    ax.plot([0, 1], [0, 1], ":", color="0.5", lw=1, label="calibrated")
    for rows, name, colour, shift in ((bins, "posterior", "C0", 0.0), (baseline or [], "baseline", "C1", 0.5)):
        full = [b for b in rows if b["count"]]
        if not full:
            continue
        width = (full[0]["upper"] - full[0]["lower"]) * (0.5 if baseline else 0.9)
        ax.bar([b["lower"] + width * (shift + 0.5) for b in full], [b["accuracy"] for b in full], width=width,
               color=colour, alpha=0.6, edgecolor="k", label=f"{name} accuracy")
        ax.plot([b["confidence"] for b in full], [b["accuracy"] for b in full], "o", color=colour, ms=4)
        for b in full:
            ax.text(b["lower"] + width * (shift + 0.5), b["accuracy"] + 0.01, str(b["count"]), ha="center", fontsize=6)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("MAP confidence")
    ax.set_ylabel("accuracy")
    ax.legend(fontsize=7, loc="upper left")
    if title:
        ax.set_title(title, fontsize=9)
    _save_png(plt, fig, path)


def plot_posterior_stream(times_s: np.ndarray, posterior: np.ndarray, emotions: Sequence[str],
                          path: str | os.PathLike, switch_s: float | None = None,
                          pb_confidence: np.ndarray | None = None, pb_labels: Sequence[str] | None = None,
                          title: str = "") -> None:
    """The posterior of every emotion over a stream, with the PB-lag reading beneath it.

    Args:
        times_s: (T,) frame times in seconds.
        posterior: (T, E) the Bayes filter's posterior per frame.
        emotions: the E emotions.
        path: output PNG.
        switch_s: time of the true change of emotion (a vertical line).
        pb_confidence: (T,) the PB-lag confidence 1 - d1/d2 per frame.
        pb_labels: (T,) the PB-nearest emotion per frame (colours the confidence curve).
        title: figure title.
    """
    plt = _pyplot()
    rows = 2 if pb_confidence is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7.5, 2.4 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    colour = {e: f"C{i}" for i, e in enumerate(emotions)}
    for i, e in enumerate(emotions):
        ax.plot(times_s, posterior[:, i], color=colour[e], lw=1.4, label=e)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("P(S | A)")
    ax.legend(fontsize=7, ncol=len(emotions), loc="lower left")
    if pb_confidence is not None:
        bx = axes[1, 0]
        labels = list(pb_labels) if pb_labels is not None else [emotions[0]] * len(times_s)
        bx.scatter(times_s, pb_confidence, c=[colour.get(l, "k") for l in labels], s=4)
        bx.set_ylim(-0.02, 1.02)
        bx.set_ylabel("PB lag: 1 - d1/d2")
    for a in axes[:, 0]:
        if switch_s is not None:
            a.axvline(switch_s, color="k", ls="--", lw=0.8)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        ax.set_title(title, fontsize=9)
    _save_png(plt, fig, path)


def plot_pb_posterior(model, path: str | os.PathLike, pb: np.ndarray, posterior: np.ndarray,
                      truth: Sequence[str] | None = None, title: str = "") -> None:
    """PB space coloured by posterior: trained centroids as large circles, each recognised PB a dot.

    A dot has its MAP emotion's colour, as opaque as that emotion's
    probability, and a ring in its true emotion's colour.

    Args:
        model: the `TrainedRNNPB` (its centroids and emotion order).
        path: output PNG.
        pb: (M, P) recognised PBs (first two units drawn).
        posterior: (M, E) posteriors, columns in `model.emotion_names` order.
        truth: M true emotions (ring colours), or None.
        title: figure title.
    """
    plt = _pyplot()
    names, cents = model.centroids()
    colour = {e: f"C{i}" for i, e in enumerate(names)}
    fig, ax = plt.subplots(figsize=(6.2, 5))
    for n, c in zip(names, cents):
        ax.scatter(c[0], c[1], s=220, c=colour[n], edgecolors="k", lw=1.5, zorder=3, label=n)
    post = np.asarray(posterior)
    for i, p in enumerate(np.asarray(pb)):
        k = int(np.argmax(post[i]))
        edge = colour.get(truth[i], "k") if truth is not None else "k"
        ax.scatter(p[0], p[1], s=60, c=colour[names[k]], alpha=float(max(post[i, k], 0.15)),
                   edgecolors=edge, lw=1.5, zorder=4)
    ax.set_xlim(-0.04, 1.04)  # trained PBs often sit at the edges of the unit square
    ax.set_ylim(-0.04, 1.04)
    ax.set_aspect("equal")
    ax.set_xlabel("PB 1")
    ax.set_ylabel("PB 2")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    ax.set_title(title or "fill: MAP emotion (opacity = its probability), ring: truth", fontsize=8)
    _save_png(plt, fig, path)


def plot_foot_traces(clips: dict[str, Clip], path: str | os.PathLike, title: str = "") -> None:
    """Foot points over time, one colour per clip (e.g. generated vs source): does a planted foot stay put?

    Columns: the four contact points (RightFoot = heel, RightToe = ball, LeftFoot,
    LeftToe). Rows: the distance travelled along the clip's mean direction of travel,
    and the height. Stance frames (the clip's `contacts`, else its stance labels) are
    drawn thick: a foot that keeps its place is a flat thick step, a skating one a slope.
    """
    from emosim.data.metrics import stance_contacts

    plt = _pyplot()
    fig, axes = plt.subplots(2, len(FOOT_INDICES), figsize=(3.2 * len(FOOT_INDICES), 4.6), squeeze=False, sharex=True)
    for k, (label, clip) in enumerate(clips.items()):
        pts = clip.positions[:, list(FOOT_INDICES)]
        travel = clip.positions[-1, 0, :2] - clip.positions[0, 0, :2]
        fwd = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 0.05 else np.array([1.0, 0.0])
        along = (pts[..., :2] - pts[:1, :, :2]) @ fwd
        stance = clip.contacts if clip.contacts is not None else stance_contacts(clip)
        t = np.arange(clip.n_frames) / clip.fps
        for j, name in enumerate(FOOT_JOINTS):
            for row, y in enumerate((along[:, j], pts[:, j, 2] * 100.0)):
                ax = axes[row, j]
                ax.plot(t, y, "-", color=f"C{k}", lw=0.8, label=label if (row, j) == (0, 0) else None)
                ax.plot(t, np.where(stance[:, j], y, np.nan), "-", color=f"C{k}", lw=3.0, alpha=0.7)
                if k == 0:
                    ax.set_title(name if row == 0 else "", fontsize=9)
    axes[0, 0].set_ylabel("along travel (m)")
    axes[1, 0].set_ylabel("height (cm)")
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(title or "foot points over time (thick: in stance)", fontsize=10)
    _save_png(plt, fig, path, dpi=90)


def plot_distance_table(names: Sequence[str], table: np.ndarray, path: str | os.PathLike, title: str = "") -> None:
    """Heatmap PNG of Table 2, the PB distances (rows: trained emotion, columns: recognised emotion)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 4.0))
    im = ax.imshow(table, cmap="viridis_r")
    ax.set_xticks(range(len(names)), names, rotation=45)
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("recognised")
    ax.set_ylabel("trained")
    mid = np.nanmean(table)
    for i, j in itertools.product(range(len(names)), repeat=2):
        ax.text(j, i, f"{table[i, j]:.2f}", ha="center", va="center", fontsize=7,
                color="k" if table[i, j] < mid else "w")
    fig.colorbar(im, ax=ax, label="PB distance")
    if title:
        ax.set_title(title, fontsize=9)
    _save_png(plt, fig, path)


def plot_pb_space(model, path: str | os.PathLike, recognised: np.ndarray | None = None,
                  recognised_labels: Sequence[str] | None = None,
                  trajectories: Sequence[np.ndarray] | None = None) -> None:
    """PB-space figure (first two PB units): trained PBs, midpoints, recognised PBs, streaming trajectories.

    Args:
        model: the `TrainedRNNPB` (its trained PBs, emotions and midpoints).
        path: output PNG.
        recognised: (M, P) recognised PBs, coloured by `recognised_labels`.
        trajectories: streaming recognition's PB paths, each (T, P).
    """
    from emosim.model.generate import pb_targets

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    names = model.emotion_names
    colour = {n: f"C{i}" for i, n in enumerate(names)}
    for e, p in zip(model.emotions, model.pb):
        ax.scatter(p[0], p[1], c=colour[e], marker="o", s=60, edgecolors="k")
    for name, p in pb_targets(model, "midpoints"):
        ax.scatter(p[0], p[1], c="0.5", marker="x", s=25)
    if recognised is not None:
        for lab, p in zip(recognised_labels or [None] * len(recognised), recognised):
            ax.scatter(p[0], p[1], c=colour.get(lab, "k"), marker="^", s=30, alpha=0.7)
    for tr in trajectories or []:
        ax.plot(tr[:, 0], tr[:, 1], "-", lw=0.8, color="k", alpha=0.6)
    for n in names:
        ax.scatter([], [], c=colour[n], label=n)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("PB 1")
    ax.set_ylabel("PB 2")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("o trained  x midpoints  ^ recognised  - streaming", fontsize=8)
    _save_png(plt, fig, path)
