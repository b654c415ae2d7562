"""Self-collision check: which body parts pass through each other in a motion.

The simulated humanoid only collides with the floor (self-collision is left to
the reference motion), so the check runs on a probe copy of the model in which
every body geom collides with every other. Pairs already touching in the
neutral pose (a thigh's capsule meeting the pelvis box, say) are structural
and ignored.
"""

from __future__ import annotations

import numpy as np

from emosim.constants import HUMANOID_FLOOR_GEOM

__all__ = ["SelfCollisionProbe"]


class SelfCollisionProbe:
    """Counts interpenetrating geom pairs per frame.

    Args:
        spec: the humanoid's mujoco.MjSpec (default: assets/humanoid.xml);
            pass the scaled spec when the motion was retargeted to a scaled model.
        depth_tol_m: penetration below this is contact, not collision.
    """

    def __init__(self, spec=None, depth_tol_m: float = 0.01):
        import mujoco

        if spec is None:
            from emosim.humanoid import load_spec

            spec = load_spec()
        spec = spec.copy()
        for geom in spec.geoms:
            if geom.name == HUMANOID_FLOOR_GEOM:
                geom.contype, geom.conaffinity = 0, 0
            else:
                geom.contype, geom.conaffinity = 2, 2
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.depth_tol_m = depth_tol_m
        mujoco.mj_forward(self.model, self.data)
        self._structural = {self._pair(c) for c in self.data.contact[: self.data.ncon]}

    @staticmethod
    def _pair(contact) -> tuple[int, int]:
        a, b = int(contact.geom1), int(contact.geom2)
        return (a, b) if a < b else (b, a)

    def frame(self, qpos: np.ndarray) -> tuple[int, float]:
        """(colliding pairs, deepest penetration in m) for one pose."""
        import mujoco

        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        pairs, depth = 0, 0.0
        for c in self.data.contact[: self.data.ncon]:
            if self._pair(c) in self._structural or -c.dist < self.depth_tol_m:
                continue
            pairs += 1
            depth = max(depth, -float(c.dist))
        return pairs, depth

    def sequence(self, qpos: np.ndarray) -> dict[str, float]:
        """Fraction of frames with a self-collision, and the deepest penetration (mm)."""
        hits, deepest = 0, 0.0
        for q in qpos:
            n, d = self.frame(q)
            hits += n > 0
            deepest = max(deepest, d)
        return {"self_collision_frac": hits / max(len(qpos), 1), "self_collision_depth_mm_max": deepest * 1000.0}
