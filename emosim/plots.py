"""Static figures (matplotlib, Agg, written atomically): skeleton strips, bar charts, foot traces."""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from emosim.constants import BONES, FOOT_INDICES, FOOT_JOINTS, UPPER_BODY_BONES
from emosim.data.clip import Clip
from emosim.io import atomic_path

__all__ = ["plot_skeleton_strip", "plot_feature_bars", "plot_foot_traces"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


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
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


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
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)
