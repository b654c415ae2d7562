"""Off-screen rendering and video files: real EGL (or OSMesa) frames, real mp4/gif decoding."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.errors import RenderError, ShapeError
from emosim.render import VideoWriter, draw_caption, parse_size, read_video, render_frames, render_video, video_info

XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 4"/>
    <geom name="floor" type="plane" size="5 5 .1" rgba=".8 .8 .8 1"/>
    <body name="torso" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="body" type="capsule" size=".1 .3" rgba="1 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def model():
    import mujoco

    return mujoco.MjModel.from_xml_string(XML)


def _qpos(n: int) -> np.ndarray:
    q = np.zeros((n, 7))
    q[:, 0] = np.linspace(0, 1, n)
    q[:, 2] = 1.0
    q[:, 3] = 1.0
    return q


def test_frames_show_the_body_and_follow_it(model):
    frames = list(render_frames(model, _qpos(3), width=64, height=48))
    assert len(frames) == 3 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    red = lambda f: ((f[..., 0] > 120) & (f[..., 1] < 60)).sum()  # noqa: E731
    assert red(frames[0]) > 20, "the red body is in view"
    assert abs(red(frames[0]) - red(frames[2])) < 0.5 * red(frames[0]), "the tracking camera keeps it in view"


def test_ghost_skeleton_is_drawn(model):
    q = _qpos(1)
    pts = np.zeros((1, 26, 3)) + q[:, None, :3] + np.linspace(-0.5, 0.5, 26)[None, :, None] * np.array([0, 0, 1])
    plain = next(render_frames(model, q, width=64, height=48))
    ghost = next(render_frames(model, q, width=64, height=48, skeleton=pts, ghost_offset_m=(0, 0.6, 0)))
    assert np.abs(plain.astype(int) - ghost.astype(int)).sum() > 1000


def test_caption_changes_pixels_in_the_corner():
    frame = np.full((60, 80, 3), 128, np.uint8)
    out = draw_caption(frame, "joy")
    assert out.shape == frame.shape and (out[:15, :30] != 128).any() and (out[45:, 50:] == 128).all()


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_render_video_decodes_with_expected_count_and_size(tmp_path, model, suffix):
    path = render_video(tmp_path / f"clip{suffix}", model, _qpos(21), fps=60, out_fps=30, width=64, height=48,
                        show_progress=False, captions="anger | pd")
    info = video_info(path)
    assert (info["frames"], info["width"], info["height"]) == (11, 64, 48)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary file left"


def test_bad_inputs(tmp_path, model):
    with pytest.raises(ShapeError, match=r"expected shape \(T, 7\)"):
        next(render_frames(model, np.zeros((2, 5))))
    with pytest.raises(RenderError, match="even width and height"):
        VideoWriter(tmp_path / "x.mp4", 30, (63, 48))
    with pytest.raises(RenderError, match="unknown video format '.avi'"):
        VideoWriter(tmp_path / "x.avi", 30, (64, 48))
    with pytest.raises(RenderError, match="unknown camera 'nope'"):
        next(render_frames(model, _qpos(1), width=32, height=32, camera="nope"))
    with pytest.raises(RenderError, match="WIDTHxHEIGHT"):
        parse_size("640by480")
    assert parse_size("640x480") == (640, 480)


def test_failed_render_leaves_no_file(tmp_path):
    path = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError):
        with VideoWriter(path, 30, (32, 32)) as w:
            w.write(np.zeros((32, 32, 3), np.uint8))
            raise RuntimeError("renderer crashed")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RenderError, match="no such video"):
        read_video(path)


def test_grid_video_tiles_cells(tmp_path, model):
    from emosim.render import GridCell, render_grid

    a = GridCell(model, _qpos(7), fps=30.0, label="joy walk")
    b = GridCell(model, _qpos(4), fps=30.0, label="joy stand")
    path = render_grid(tmp_path / "grid.mp4", [[a, b], [b, None]], cell_size=(32, 24), out_fps=30.0, show_progress=False)
    frames = read_video(path)
    assert frames.shape == (7, 48, 64, 3), "7 frames (the longest cell), 2x2 cells of 32x24"
    assert frames[:, 24:, 32:].max() < 30, "the empty cell stays black"
    assert frames[:, :24, :32].mean() > 20
    with pytest.raises(RenderError, match="rows of different lengths"):
        render_grid(tmp_path / "bad.mp4", [[a, b], [a]], show_progress=False)


def test_render_quality_fast_drops_the_shadow_and_leaves_the_model_alone():
    import mujoco

    from emosim.render import RenderQuality

    model = mujoco.MjModel.from_xml_string(XML.replace('<light pos="0 0 4"/>', '<light pos="0 -3 4" dir="0 1 -1"/>'))
    q = _qpos(1)
    width, samples = model.vis.global_.offwidth, model.vis.quality.offsamples
    full = next(render_frames(model, q, width=64, height=48)).astype(int)
    fast = next(render_frames(model, q, width=64, height=48, quality=RenderQuality.fast())).astype(int)
    no_shadow = next(render_frames(model, q, width=64, height=48, quality=RenderQuality(shadows=False))).astype(int)
    # The body's shadow on the floor: pixels the full look darkens that the fast one leaves lit.
    assert ((fast - full).min(axis=2) > 40).sum() > 10
    assert ((no_shadow - full).min(axis=2) > 40).sum() > 10
    assert (model.vis.global_.offwidth, model.vis.quality.offsamples) == (width, samples), "the caller's model is unchanged"
    with pytest.raises(RenderError, match="samples 17"):
        RenderQuality(samples=17)
    with pytest.raises(RenderError, match=r"detail \(2, 8\)"):
        RenderQuality(detail=(2, 8))


def test_the_reused_gl_context_gives_the_same_frames_after_other_models_and_sizes(model):
    """One GL context serves every call in a thread: a frame rendered again after another model at another
    size and quality is the same, bit for bit."""
    import mujoco

    from emosim.render import RenderQuality

    other = mujoco.MjModel.from_xml_string(XML.replace('rgba="1 0 0 1"', 'rgba="0 0 1 1"'))
    q = _qpos(2)
    first = np.stack(list(render_frames(model, q, width=64, height=48)))
    blue = next(render_frames(other, q, width=40, height=30, quality=RenderQuality.fast()))
    again = np.stack(list(render_frames(model, q, width=64, height=48)))
    assert blue.shape == (30, 40, 3) and (blue[..., 2] > blue[..., 0] + 80).sum() > 10
    assert np.array_equal(first, again)
