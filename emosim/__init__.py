"""emosim: emotion-conditioned human motion in physics simulation.

Data flows one way: clip (T, 26, 3) -> RNNPB -> clip -> retarget -> reference
qpos -> PD tracking -> report / video / env.
"""

# first: mujoco picks its GL backend when first imported; headless EGL unless the user chose one
from emosim import gl_default  # noqa: F401
from emosim import constants  # noqa: E402
from emosim.data.clip import Clip  # noqa: E402
from emosim.errors import (  # noqa: E402
    ConfigError,
    DataError,
    EmosimError,
    ModelError,
    ParseError,
    RenderError,
    RetargetError,
    ShapeError,
    SimulationError,
)

from emosim._version import __version__

__all__ = [
    "Clip",
    "ConfigError",
    "DataError",
    "EmosimError",
    "ModelError",
    "ParseError",
    "RenderError",
    "RetargetError",
    "ShapeError",
    "SimulationError",
    "__version__",
    "constants",
]
