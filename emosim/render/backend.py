"""MuJoCo's off-screen OpenGL backend: EGL by default, OSMesa as the fallback.

mujoco reads MUJOCO_GL once, when it is first imported, so `import emosim`
sets MUJOCO_GL=egl unless the user chose a backend; that happens before any
emosim module imports mujoco. `select_gl_backend()` (called by the CLI before
its first mujoco import) probes EGL in a child process and falls back to
OSMesa with a one-line message; `check_gl_error()` turns a failed context into
an error that says what to set.
"""

from __future__ import annotations

import os
import subprocess
import sys

from emosim.errors import RenderError

__all__ = ["BACKENDS", "select_gl_backend", "probe_backend", "gl_error"]

BACKENDS: tuple[str, ...] = ("egl", "osmesa")

_PROBE = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"


def probe_backend(backend: str) -> str | None:
    """Try a GL context with `backend` in a child process; returns the error text, or None if it works."""
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "timed out creating a context"
    if res.returncode == 0:
        return None
    return (res.stderr.strip().splitlines() or [f"exit code {res.returncode}"])[-1]


def select_gl_backend() -> str:
    """Make MUJOCO_GL a backend that works here (EGL, else OSMesa) and return it.

    A backend the user set explicitly is kept as is. Must run before mujoco is
    imported to take effect; afterwards it only reports.
    """
    from emosim.gl_default import DEFAULTED

    if not DEFAULTED or "mujoco" in sys.modules:
        return os.environ.get("MUJOCO_GL", "")
    egl_error = probe_backend("egl")
    if egl_error is None:
        return "egl"
    osmesa_error = probe_backend("osmesa")
    if osmesa_error is None:
        os.environ["MUJOCO_GL"] = "osmesa"
        print(f"emosim: EGL off-screen rendering failed ({egl_error}); falling back to OSMesa (slower)", file=sys.stderr)
        return "osmesa"
    raise RenderError(gl_error(f"egl: {egl_error}; osmesa: {osmesa_error}"))


def gl_error(detail: str) -> str:
    """The one-line message for a GL context that could not be created."""
    mujoco = sys.modules.get("mujoco")
    loaded = getattr(getattr(mujoco, "GLContext", None), "__module__", "") or ""
    wanted = os.environ.get("MUJOCO_GL", "")
    if mujoco is not None and wanted and not loaded.endswith(wanted):
        return (f"mujoco was imported before MUJOCO_GL={wanted} took effect (it loaded {loaded or 'no'} GL); "
                f"set MUJOCO_GL=egl in the environment, or import emosim before mujoco")
    return (f"cannot create an off-screen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
            f"({detail}); valid backends here: {', '.join(BACKENDS)}. Install EGL (libegl1 + Mesa or an NVIDIA "
            f"driver) or OSMesa (libosmesa6) and set MUJOCO_GL before starting Python")
