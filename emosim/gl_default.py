"""MUJOCO_GL defaults to headless EGL; `emosim/__init__` imports this before anything can import mujoco.

mujoco picks its GL backend when it is first imported, so the default has to be in place
by then. `DEFAULTED` records whether the choice was ours (`emosim.render.backend` may then
fall back to OSMesa) or the user's (kept as is).
"""

import os

__all__ = ["DEFAULTED"]

#: True when MUJOCO_GL was unset at import and emosim chose EGL.
DEFAULTED: bool = "MUJOCO_GL" not in os.environ
os.environ.setdefault("MUJOCO_GL", "egl")
