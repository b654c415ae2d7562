"""Grid videos: one labelled cell per motion (rows emotions or PB points, columns behaviours)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from emosim.errors import RenderError
from emosim.render.render import CameraConfig, render_frames

__all__ = ["GridCell", "render_grid"]


@dataclasses.dataclass(frozen=True, eq=False)
class GridCell:
    """One cell of a grid video.

    Attributes:
        model: mujoco.MjModel of the humanoid (scaled as the motion's reference).
        qpos: (T, nq) motion to play.
        fps: frame rate of qpos.
        label: caption of the cell.
        skeleton: optional (T, 26, 3) ghost points.
    """

    model: object
    qpos: np.ndarray
    fps: float
    label: str = ""
    skeleton: np.ndarray | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class _CellJob:
    cell: GridCell
    size: tuple[int, int]
    count: int
    out_fps: float
    camera: CameraConfig
    ghost_offset_m: tuple[float, ...]
    shadows: bool


def render_cell(job: _CellJob) -> np.ndarray:
    """(count, h, w, 3) frames of one cell at the grid's frame rate; a shorter cell holds its last frame."""
    cell, (w, h) = job.cell, job.size
    n = cell.qpos.shape[0]
    idx = np.minimum(np.round(np.arange(job.count) * cell.fps / job.out_fps).astype(int), n - 1)
    unique = sorted(set(idx.tolist()))
    frames = dict(zip(unique, render_frames(cell.model, cell.qpos, width=w, height=h, camera=job.camera,
                                            skeleton=cell.skeleton, ghost_offset_m=job.ghost_offset_m,
                                            captions=cell.label or None, frame_indices=unique,
                                            shadows=job.shadows)))
    return np.stack([frames[t] for t in idx])


def render_grid(
    path: str | os.PathLike,
    rows: Sequence[Sequence[GridCell | None]],
    cell_size: tuple[int, int] = (240, 180),
    out_fps: float = 30.0,
    seconds: float | None = None,
    camera: CameraConfig = CameraConfig(),
    ghost_offset_m: Sequence[float] = (0.0, -0.9, 0.0),
    show_progress: bool = True,
    shadows: bool = True,
    map_cells: Callable[[Callable, Iterable], Iterable] = map,
) -> Path:
    """Render a grid of motions into one video; empty cells (None) stay black.

    Args:
        path: output .mp4 or .gif (atomic).
        rows: rows of cells; every row the same length.
        cell_size: (width, height) of one cell in pixels.
        out_fps: video frame rate.
        seconds: video length (default: the longest cell); shorter cells hold their last frame.
        shadows: draw shadows and reflections (slower on a software renderer).
        map_cells: how the cells are rendered: the builtin map (one after the other) or, e.g., a
            process pool's map (`render_cell` on each job, in order).
    """
    from emosim.progress import progress
    from emosim.render.video import VideoWriter

    if not rows or not rows[0]:
        raise RenderError(f"{path}: an empty grid; expected at least one row and one column")
    ncol = len(rows[0])
    if any(len(r) != ncol for r in rows):
        raise RenderError(f"{path}: rows of different lengths {[len(r) for r in rows]}; expected {ncol} cells each")
    w, h = cell_size
    cells = [c for r in rows for c in r if c is not None]
    if not cells:
        raise RenderError(f"{path}: every cell is empty")
    longest = max((c.qpos.shape[0] - 1) / c.fps for c in cells)
    seconds = longest if seconds is None else float(seconds)
    count = int(np.floor(seconds * out_fps + 1e-9)) + 1
    video = np.zeros((count, h * len(rows), w * ncol, 3), dtype=np.uint8)
    flat = [(i, j, c) for i, r in enumerate(rows) for j, c in enumerate(r) if c is not None]
    jobs = [_CellJob(c, (w, h), count, float(out_fps), camera, tuple(ghost_offset_m), shadows) for _, _, c in flat]
    frames = map_cells(render_cell, jobs)
    if show_progress:
        frames = progress(frames, desc=f"rendering grid {Path(path).name}", total=len(jobs), unit="cell")
    for (i, j, _), cell_frames in zip(flat, frames):
        video[:, i * h:(i + 1) * h, j * w:(j + 1) * w] = cell_frames
    with VideoWriter(path, out_fps, (w * ncol, h * len(rows))) as writer:
        for frame in video:
            writer.write(frame)
    return Path(path)


