"""Headless rendering (EGL by default) to frames, mp4 and gif."""

from emosim.render.backend import select_gl_backend
from emosim.render.grid import GridCell, GridPlan, plan_grid, render_cell, render_grid
from emosim.render.render import CameraConfig, RenderQuality, draw_caption, parse_size, render_frames, render_video
from emosim.render.video import VideoWriter, read_video, video_info

__all__ = [
    "CameraConfig",
    "GridCell",
    "GridPlan",
    "RenderQuality",
    "VideoWriter",
    "draw_caption",
    "parse_size",
    "plan_grid",
    "render_cell",
    "read_video",
    "render_frames",
    "render_grid",
    "render_video",
    "select_gl_backend",
    "video_info",
]
