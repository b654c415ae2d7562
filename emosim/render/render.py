"""Off-screen rendering of a qpos sequence (kinematic playback) with an optional skeleton ghost.

`render_frames` draws a model's frames into MuJoCo's off-screen buffer and yields
them: no window. One GL context per process and thread is made on first use and
reused by every later call (on a software renderer, llvmpipe, making one costs
about as much as a frame); each call makes and frees its own MuJoCo render
context for its model. The tracking camera follows a body (the pelvis by
default); the ghost is the paper's avatar view, the 26 skeleton points joined by
lines, drawn beside or over the humanoid. `RenderQuality` says what each frame
draws: shadows, the floor's reflection, multisampling and the roundness of
spheres and capsules are most of a frame's cost on a software renderer.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import threading
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from emosim.constants import BONES, NUM_JOINTS, UPPER_BODY_BONES
from emosim.errors import RenderError, ShapeError

__all__ = ["CameraConfig", "RenderQuality", "render_frames", "render_video", "draw_caption", "parse_size"]


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """A free camera that tracks a body.

    Attributes:
        track_body: body name (or id) the camera follows; None = body 1 (the root).
        distance_m: distance from the tracked point.
        azimuth_deg: 90 looks along +Y (the subject's right side for a subject facing +X).
        elevation_deg: negative looks down.
        lookat_offset_m: offset of the look-at point from the body, world frame.
    """

    track_body: str | int | None = None
    distance_m: float = 3.6
    azimuth_deg: float = 120.0
    elevation_deg: float = -12.0
    lookat_offset_m: tuple[float, float, float] = (0.0, 0.0, -0.1)


@dataclasses.dataclass(frozen=True)
class RenderQuality:
    """What each frame draws, and how finely: the parts that cost on a software renderer (llvmpipe).

    Attributes:
        shadows: the light's shadow pass (a depth image of the scene at the model's shadowsize, per frame).
        reflections: the floor's mirror image (the scene drawn a second time).
        samples: multisampling (anti-aliasing) samples; None: the model's (`visual/quality offsamples`, 4 by
            default); 0: off.
        detail: (slices, stacks) of every sphere and capsule; None: the model's (28 x 16 by default).

    `RenderQuality()` is the model's full look; `RenderQuality.fast()` draws the bodies alone (no shadows,
    reflections or multisampling, 12 x 8 facets): on llvmpipe (2 cores, machine shared) a 240x180 frame of a
    walk with its ghost took 11 ms CPU against 124 ms, a 640x480 one 18 against 185
    (`python bench/demo_stages.py --render`).
    """

    shadows: bool = True
    reflections: bool = True
    samples: int | None = None
    detail: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if self.samples is not None and not 0 <= self.samples <= 16:
            raise RenderError(f"render quality samples {self.samples}: expected 0 (off) to 16")
        if self.detail is not None and (len(self.detail) != 2 or min(self.detail) < 3 or max(self.detail) > 100):
            raise RenderError(f"render quality detail {self.detail}: expected (slices, stacks), each 3 to 100")

    @classmethod
    def fast(cls) -> "RenderQuality":
        """The bodies alone: no shadows, reflections or multisampling, coarser spheres and capsules."""
        return cls(shadows=False, reflections=False, samples=0, detail=(12, 8))

    def to_dict(self) -> dict:
        return {"shadows": self.shadows, "reflections": self.reflections, "samples": self.samples,
                "detail": None if self.detail is None else list(self.detail)}


#: One GL context per (process, thread), made on first use: frames go to MuJoCo's own off-screen buffer,
#: so the context's size does not bound them.
_GL_CONTEXTS: dict[tuple[int, int], object] = {}


def _gl_context():
    """This thread's GL context, current."""
    import mujoco

    key = (os.getpid(), threading.get_ident())
    ctx = _GL_CONTEXTS.get(key)
    if ctx is None:
        ctx = mujoco.GLContext(64, 64)
        _GL_CONTEXTS[key] = ctx
    ctx.make_current()
    return ctx


class _Frames:
    """MuJoCo's render context for one model at one frame size and quality, on this thread's GL context."""

    def __init__(self, model, width: int, height: int, quality: RenderQuality, max_geom: int):
        import mujoco

        from emosim.render.backend import gl_error

        model = copy.copy(model)  # the caller's model keeps its buffer size and quality settings
        model.vis.global_.offwidth, model.vis.global_.offheight = width, height  # the buffer holds the frame
        if quality.samples is not None:
            model.vis.quality.offsamples = quality.samples
        if quality.detail is not None:
            model.vis.quality.numslices, model.vis.quality.numstacks = quality.detail
        self.model, self.quality = model, quality
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.option = mujoco.MjvOption()
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.pixels = np.empty((height, width, 3), dtype=np.uint8)
        try:
            _gl_context()
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        except Exception as exc:
            raise RenderError(gl_error(str(exc))) from exc

    def update(self, data, camera) -> None:
        import mujoco

        if isinstance(camera, int):
            cam = mujoco.MjvCamera()
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, camera
            camera = cam
        mujoco.mjv_updateScene(self.model, data, self.option, None, camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.quality.shadows
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.quality.reflections

    def render(self) -> np.ndarray:
        import mujoco

        _gl_context()
        mujoco.mjr_render(self.rect, self.scene, self.context)
        mujoco.mjr_readPixels(self.pixels, None, self.rect, self.context)
        return np.flipud(self.pixels).copy()

    def close(self) -> None:
        _gl_context()
        self.context.free()


#: Largest video side in pixels (8K); more exhausts the off-screen buffer and memory.
MAX_SIZE_PX = 8192


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480), with a clear error otherwise."""
    shown = repr(text[:40])
    try:
        w, h = (int(v) for v in text.lower().split("x")) if len(text) < 40 else (0, 0)
    except ValueError:
        raise RenderError(f"size {shown}: expected WIDTHxHEIGHT, e.g. 640x480") from None
    if w < 2 or h < 2:
        raise RenderError(f"size {shown}: expected at least 2x2 pixels, WIDTHxHEIGHT, e.g. 640x480")
    if w > MAX_SIZE_PX or h > MAX_SIZE_PX:
        raise RenderError(f"size {shown}: expected at most {MAX_SIZE_PX} pixels a side")
    return w, h


def draw_caption(frame: np.ndarray, text: str, scale: float = 1.0) -> np.ndarray:
    """Write `text` (may contain newlines) at the top-left of an RGB frame; returns a new frame."""
    from PIL import Image, ImageDraw, ImageFont

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    size = max(8, int(round(frame.shape[0] / 28 * scale)))
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        font = ImageFont.load_default()
    pad = max(2, size // 3)
    box = draw.multiline_textbbox((pad, pad), text, font=font)
    draw.rectangle((box[0] - pad // 2, box[1] - pad // 2, box[2] + pad // 2, box[3] + pad // 2), fill=(0, 0, 0))
    draw.multiline_text((pad, pad), text, fill=(255, 255, 255), font=font)
    return np.asarray(img)


def _add_skeleton(scene, points: np.ndarray, offset: np.ndarray, rgba=(0.1, 0.8, 1.0, 1.0), radius: float = 0.012) -> None:
    """Append capsules for each bone and spheres at the joints to a mjvScene."""
    import mujoco

    bones = BONES if points.shape[0] == NUM_JOINTS else UPPER_BODY_BONES
    pts = points + offset
    rgba = np.asarray(rgba, dtype=np.float32)
    for a, b in bones:
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, pts[a].astype(np.float64), pts[b].astype(np.float64))
        scene.ngeom += 1
    for p in pts:
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius * 1.6, 0, 0]), p.astype(np.float64),
                            np.eye(3).ravel(), rgba)
        scene.ngeom += 1


def render_frames(
    model,
    qpos: np.ndarray,
    width: int = 640,
    height: int = 480,
    camera: CameraConfig | str = CameraConfig(),
    skeleton: np.ndarray | None = None,
    ghost_offset_m: Sequence[float] = (0.0, -0.9, 0.0),
    captions: str | Sequence[str] | None = None,
    frame_indices: Sequence[int] | None = None,
    quality: RenderQuality = RenderQuality(),
) -> Iterator[np.ndarray]:
    """Yield RGB frames (height, width, 3) uint8 of `qpos` played back kinematically.

    Args:
        model: mujoco.MjModel.
        qpos: (T, nq) joint positions, one row per frame.
        width, height: frame size in pixels.
        camera: a CameraConfig (tracking free camera) or the name of a model camera.
        skeleton: optional (T, 26, 3) or (T, 9, 3) points in metres (world) drawn as a ghost.
        ghost_offset_m: where the ghost goes relative to its points; (0, 0, 0) draws it over the body.
        captions: one text for every frame, or one per frame.
        frame_indices: which rows of qpos to render (default all).
        quality: what each frame draws (RenderQuality: shadows, reflections, multisampling, facets;
            `RenderQuality.fast()` is several times faster on a software renderer).
    """
    import mujoco

    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ShapeError("qpos", f"(T, {model.nq})", qpos.shape)
    if skeleton is not None:
        skeleton = np.asarray(skeleton, dtype=np.float64)
        if skeleton.ndim != 3 or skeleton.shape[0] != qpos.shape[0] or skeleton.shape[2] != 3:
            raise ShapeError("skeleton", f"({qpos.shape[0]}, 26 or 9, 3)", skeleton.shape)
    indices = range(qpos.shape[0]) if frame_indices is None else frame_indices
    if isinstance(captions, str) or captions is None:
        caption_at = lambda t: captions  # noqa: E731
    else:
        if len(captions) != qpos.shape[0]:
            raise RenderError(f"captions: got {len(captions)}; expected one per frame ({qpos.shape[0]})")
        caption_at = lambda t: captions[t]  # noqa: E731

    data = mujoco.MjData(model)
    renderer = _Frames(model, width, height, quality, max_geom=max(10000, 4 * model.ngeom + 200))
    try:
        if isinstance(camera, str):
            cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cam_id < 0:
                names = [model.camera(i).name for i in range(model.ncam)]
                raise RenderError(f"unknown camera {camera!r}; the model has: {', '.join(names) or '(none)'}")
            cam = cam_id
        else:
            cam = mujoco.MjvCamera()
            body = camera.track_body
            if isinstance(body, str):
                body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
                if body_id < 0:
                    raise RenderError(f"unknown body {body!r} to track")
            else:
                body_id = 1 if body is None and model.nbody > 1 else int(body or 0)
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.distance, cam.azimuth, cam.elevation = camera.distance_m, camera.azimuth_deg, camera.elevation_deg
        offset = np.asarray(ghost_offset_m, dtype=np.float64)
        for t in indices:
            data.qpos[:] = qpos[t]
            mujoco.mj_forward(model, data)
            if not isinstance(cam, int):
                look = data.xpos[body_id] + np.asarray(camera.lookat_offset_m)
                if skeleton is not None and offset.any():
                    look = look + offset / 2  # frame the body and its ghost together
                cam.lookat[:] = look
            renderer.update(data, cam)
            if skeleton is not None:
                _add_skeleton(renderer.scene, skeleton[t], offset)
            frame = renderer.render()
            text = caption_at(t)
            yield draw_caption(frame, text) if text else frame.copy()
    finally:
        renderer.close()


def render_video(
    path: str | os.PathLike,
    model,
    qpos: np.ndarray,
    fps: float,
    out_fps: float | None = None,
    width: int = 640,
    height: int = 480,
    show_progress: bool = True,
    **kwargs,
) -> Path:
    """Render `qpos` (recorded at `fps`) to an .mp4 or .gif at `out_fps` (default min(fps, 30)); atomic.

    Extra keyword arguments go to `render_frames` (camera, skeleton, ghost_offset_m, captions, quality).
    Returns the written path.
    """
    from emosim.progress import progress
    from emosim.render.video import VideoWriter

    qpos_arr = np.asarray(qpos)
    if not (np.isfinite(fps) and fps > 0):
        raise RenderError(f"{path}: motion fps {fps!r}; expected a positive frame rate")
    if qpos_arr.ndim != 2 or qpos_arr.shape[0] < 1 or not np.isfinite(qpos_arr).all():
        raise RenderError(f"{path}: qpos of shape {qpos_arr.shape} is empty or has NaN/inf values; nothing to render")
    out_fps = float(out_fps or min(fps, 30.0))
    n = qpos_arr.shape[0]
    duration = (n - 1) / fps
    count = int(np.floor(duration * out_fps + 1e-9)) + 1
    indices = np.minimum(np.round(np.arange(count) * fps / out_fps).astype(int), n - 1)
    frames = render_frames(model, qpos, width=width, height=height, frame_indices=list(indices), **kwargs)
    with VideoWriter(path, out_fps, (width, height)) as writer:
        for frame in (progress(frames, desc=f"rendering {Path(path).name}", total=count, unit="frame")
                      if show_progress else frames):
            writer.write(frame)
    return Path(path)
