"""Grid videos: one labelled cell per motion (rows emotions or PB points, columns behaviours)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from emosim.errors import RenderError
from emosim.render.render import CameraConfig, RenderQuality, render_frames

__all__ = ["GridCell", "GridPlan", "plan_grid", "render_cell", "render_grid"]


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
    quality: RenderQuality


def render_cell(job: _CellJob) -> np.ndarray:
    """(count, h, w, 3) frames of one cell at the grid's frame rate; a shorter cell holds its last frame."""
    cell, (w, h) = job.cell, job.size
    n = cell.qpos.shape[0]
    idx = np.minimum(np.round(np.arange(job.count) * cell.fps / job.out_fps).astype(int), n - 1)
    unique = sorted(set(idx.tolist()))
    frames = dict(zip(unique, render_frames(cell.model, cell.qpos, width=w, height=h, camera=job.camera,
                                            skeleton=cell.skeleton, ghost_offset_m=job.ghost_offset_m,
                                            captions=cell.label or None, frame_indices=unique,
                                            quality=job.quality)))
    return np.stack([frames[t] for t in idx])


@dataclasses.dataclass(frozen=True, eq=False)
class GridPlan:
    """A grid video laid out: one `render_cell` job per non-empty cell (each may run in any process) and where
    each cell's frames go; `write` puts the frames together into the video."""

    path: Path
    jobs: tuple[_CellJob, ...]
    places: tuple[tuple[int, int], ...]  # (row, column) of each job
    shape: tuple[int, int]  # rows, columns
    cell_size: tuple[int, int]
    count: int
    out_fps: float

    def write(self, frames: Iterable[np.ndarray]) -> Path:
        """Write the video (atomic) from each job's frames, in the order of `jobs`; empty cells stay black."""
        from emosim.render.video import VideoWriter

        (w, h), (nrow, ncol) = self.cell_size, self.shape
        video = np.zeros((self.count, h * nrow, w * ncol, 3), dtype=np.uint8)
        for (i, j), cell_frames in zip(self.places, frames):
            video[:, i * h:(i + 1) * h, j * w:(j + 1) * w] = cell_frames
        with VideoWriter(self.path, self.out_fps, (w * ncol, h * nrow)) as writer:
            for frame in video:
                writer.write(frame)
        return self.path


def plan_grid(
    path: str | os.PathLike,
    rows: Sequence[Sequence[GridCell | None]],
    cell_size: tuple[int, int] = (240, 180),
    out_fps: float = 30.0,
    seconds: float | None = None,
    camera: CameraConfig = CameraConfig(),
    ghost_offset_m: Sequence[float] = (0.0, -0.9, 0.0),
    quality: RenderQuality = RenderQuality(),
) -> GridPlan:
    """The layout and cell jobs of a grid video (arguments as `render_grid`)."""
    if not rows or not rows[0]:
        raise RenderError(f"{path}: an empty grid; expected at least one row and one column")
    ncol = len(rows[0])
    if any(len(r) != ncol for r in rows):
        raise RenderError(f"{path}: rows of different lengths {[len(r) for r in rows]}; expected {ncol} cells each")
    cells = [c for r in rows for c in r if c is not None]
    if not cells:
        raise RenderError(f"{path}: every cell is empty")
    longest = max((c.qpos.shape[0] - 1) / c.fps for c in cells)
    seconds = longest if seconds is None else float(seconds)
    count = int(np.floor(seconds * out_fps + 1e-9)) + 1
    flat = [(i, j, c) for i, r in enumerate(rows) for j, c in enumerate(r) if c is not None]
    size = (int(cell_size[0]), int(cell_size[1]))
    jobs = tuple(_CellJob(c, size, count, float(out_fps), camera, tuple(ghost_offset_m), quality) for _, _, c in flat)
    return GridPlan(Path(path), jobs, tuple((i, j) for i, j, _ in flat), (len(rows), ncol), size, count, float(out_fps))


def render_grid(
    path: str | os.PathLike,
    rows: Sequence[Sequence[GridCell | None]],
    cell_size: tuple[int, int] = (240, 180),
    out_fps: float = 30.0,
    seconds: float | None = None,
    camera: CameraConfig = CameraConfig(),
    ghost_offset_m: Sequence[float] = (0.0, -0.9, 0.0),
    show_progress: bool = True,
    map_cells: Callable[[Callable, Iterable], Iterable] = map,
    quality: RenderQuality = RenderQuality(),
) -> Path:
    """Render a grid of motions into one video; empty cells (None) stay black.

    Args:
        path: output .mp4 or .gif (atomic).
        rows: rows of cells; every row the same length.
        cell_size: (width, height) of one cell in pixels.
        out_fps: video frame rate.
        seconds: video length (default: the longest cell); shorter cells hold their last frame.
        map_cells: how the cells are rendered: the builtin map (one after the other) or, e.g., a
            process pool's map (`render_cell` on each job, in order).
        quality: what each frame draws (emosim.render.RenderQuality).
    """
    from emosim.progress import progress

    plan = plan_grid(path, rows, cell_size, out_fps, seconds, camera, ghost_offset_m, quality)
    frames = map_cells(render_cell, plan.jobs)
    if show_progress:
        frames = progress(frames, desc=f"rendering grid {plan.path.name}", total=len(plan.jobs), unit="cell")
    return plan.write(frames)
