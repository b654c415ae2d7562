"""Video files: H.264 mp4 (yuv420p, through imageio-ffmpeg) and gif, written atomically.

Encoding runs in a background thread fed by a bounded queue, so ffmpeg works
while the next frame renders.
"""

from __future__ import annotations

import os
import queue
import threading
from pathlib import Path
from types import TracebackType

import numpy as np

from emosim.errors import RenderError
from emosim.io import atomic_path

__all__ = ["VIDEO_FORMATS", "VideoWriter", "video_info", "read_video"]

VIDEO_FORMATS: tuple[str, ...] = (".mp4", ".gif")
_DONE = object()


class VideoWriter:
    """Write RGB frames to .mp4 or .gif; the file appears only when `close()` succeeds.

    Args:
        path: output file; the suffix picks the format (.mp4 or .gif).
        fps: frames per second.
        size: (width, height) in pixels; even numbers for mp4 (yuv420p).
        quality: ffmpeg quality 0-10 (mp4 only).
    """

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple[int, int], quality: int = 7):
        self.path = Path(path)
        self.format = self.path.suffix.lower()
        if self.format not in VIDEO_FORMATS:
            raise RenderError(f"{self.path}: unknown video format {self.format or '(none)'!r}; expected one of {', '.join(VIDEO_FORMATS)}")
        width, height = int(size[0]), int(size[1])
        if width < 2 or height < 2:
            raise RenderError(f"{self.path}: frame size {width}x{height}; expected at least 2x2")
        if self.format == ".mp4" and (width % 2 or height % 2):
            raise RenderError(f"{self.path}: frame size {width}x{height}; H.264 yuv420p needs even width and height")
        if not fps > 0:
            raise RenderError(f"{self.path}: fps {fps!r}; expected a positive number")
        self.fps, self.size, self.quality = float(fps), (width, height), quality
        self.frames_written = 0
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self._gif_frames: list[np.ndarray] = []
        self._error: BaseException | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=8)
        self._thread: threading.Thread | None = None
        if self.format == ".mp4":
            self._thread = threading.Thread(target=self._encode, name="emosim-video", daemon=True)
            self._thread.start()

    def _encode(self) -> None:
        import imageio_ffmpeg

        try:
            gen = imageio_ffmpeg.write_frames(
                str(self._tmp), self.size, fps=self.fps, codec="libx264", pix_fmt_out="yuv420p",
                quality=self.quality, macro_block_size=2, output_params=["-preset", "veryfast", "-movflags", "+faststart"],
            )
            gen.send(None)
            while (item := self._queue.get()) is not _DONE:
                gen.send(item)
            gen.close()
        except BaseException as exc:  # reported by write()/close() in the caller's thread
            self._error = exc
            while self._queue.get() is not _DONE:  # drain so the producer never blocks
                pass

    def write(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        frame = np.asarray(frame)
        w, h = self.size
        if frame.shape != (h, w, 3):
            raise RenderError(f"{self.path}: frame of shape {frame.shape}; expected ({h}, {w}, 3)")
        if self._error is not None:
            raise RenderError(f"{self.path}: video encoding failed: {str(self._error).replace(str(self._tmp), str(self.path))}") from self._error
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self.format == ".mp4":
            self._queue.put(frame)
        else:
            self._gif_frames.append(frame)
        self.frames_written += 1

    def close(self) -> Path:
        """Finish encoding and move the file into place; returns its path."""
        try:
            if self.frames_written == 0:
                raise RenderError(f"{self.path}: no frames were written")
            if self._thread is not None:
                self._queue.put(_DONE)
                self._thread.join()
                if self._error is not None:
                    raise RenderError(f"{self.path}: video encoding failed: {str(self._error).replace(str(self._tmp), str(self.path))}") from self._error
            else:
                import imageio.v3 as iio

                iio.imwrite(self._tmp, np.stack(self._gif_frames), extension=".gif",
                            duration=1000.0 / self.fps, loop=0)
        except BaseException as exc:
            self._ctx.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self._ctx.__exit__(None, None, None)
        return self.path

    def abort(self) -> None:
        """Stop and delete the partial file."""
        if self._thread is not None and self._thread.is_alive():
            self._queue.put(_DONE)
            self._thread.join()
        err = RenderError("aborted")
        self._ctx.__exit__(RenderError, err, None)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def video_info(path: str | os.PathLike) -> dict:
    """Decode a video fully and return {frames, width, height, fps}."""
    frames = read_video(path)
    import imageio.v3 as iio

    meta = iio.immeta(path)
    fps = meta.get("fps")
    if fps is None and meta.get("duration"):
        fps = 1000.0 / meta["duration"]
    return {"frames": int(frames.shape[0]), "width": int(frames.shape[2]), "height": int(frames.shape[1]), "fps": fps}


def read_video(path: str | os.PathLike) -> np.ndarray:
    """All frames of a video as (N, height, width, 3) uint8."""
    path = Path(path)
    if not path.is_file():
        raise RenderError(f"{path}: no such video file")
    if path.suffix.lower() == ".mp4":
        import imageio_ffmpeg

        gen = imageio_ffmpeg.read_frames(str(path))
        meta = next(gen)
        w, h = meta["size"]
        frames = [np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in gen]
        return np.stack(frames) if frames else np.zeros((0, h, w, 3), np.uint8)
    import imageio.v3 as iio

    arr = iio.imread(path, index=None)
    return arr[..., :3] if arr.ndim == 4 else arr[None, ..., :3]
