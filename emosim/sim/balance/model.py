"""The humanoid the balance controller drives: the same bodies, joints and force limits, motor actuators.

The controller computes joint torques. The stock position servos (assets/humanoid.xml) would
turn a torque into a target angle, ctrl = q + tau / kp, but their joints carry the servos'
derivative gain as joint damping (20-150 N m s/rad), which a fast swing spends most of the
actuators' force range fighting. So the variant swaps each position actuator for a motor with
the same force range (ctrl = tau, N m) and leaves the joints the small passive damping of
`PASSIVE_DAMPING`. Joint armature, friction loss, ranges, masses and geoms are untouched.
"""

from __future__ import annotations

import mujoco
import numpy as np

from emosim.constants import HUMANOID_FOOT_GEOMS
from emosim.errors import SimulationError
from emosim.sim.balance.config import PASSIVE_DAMPING

__all__ = ["balance_spec", "balance_model", "is_balance_model", "box_bottom_corners"]


def balance_spec(spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """A copy of the humanoid spec (default assets/humanoid.xml) with motor actuators and passive damping."""
    if spec is None:
        from emosim.humanoid import load_spec

        spec = load_spec()
    spec = spec.copy()
    for act in spec.actuators:
        lo, hi = (float(v) for v in act.forcerange)
        if not hi > lo:
            raise SimulationError(f"actuator {act.name!r} has force range {lo}..{hi}; the balance model needs a finite range")
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [lo, hi]
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            group = joint.classname.name if joint.classname is not None else ""
            if group not in PASSIVE_DAMPING:
                raise SimulationError(f"joint {joint.name!r} has class {group!r}; expected one of {', '.join(PASSIVE_DAMPING)}")
            damping = np.array(joint.damping, dtype=float)  # MuJoCo 4: (linear, and two nonlinear terms)
            damping[:] = 0.0
            damping[0] = PASSIVE_DAMPING[group]
            joint.damping = damping
    return spec


def balance_model(spec: mujoco.MjSpec | None = None) -> mujoco.MjModel:
    """The compiled `balance_spec`."""
    return balance_spec(spec).compile()


def is_balance_model(model: mujoco.MjModel) -> bool:
    """Whether every actuator of `model` is a plain motor (gain 1, no bias): ctrl is torque."""
    return bool(model.nu) and bool(np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)) and bool(
        np.allclose(model.actuator_gainprm[:, 0], 1.0))


def box_bottom_corners(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Geom ids (4,) of the foot boxes and their bottom corners in the geom frames (4, 4, 3)."""
    geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in HUMANOID_FOOT_GEOMS])
    signs = np.array([[sx, sy, -1.0] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
    return geoms, signs[None] * model.geom_size[geoms][:, None, :]
