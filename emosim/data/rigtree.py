"""A BVH hierarchy as rig inference and the zero-length check read it: paths, rest pose, sampled poses.

Distances along the tree are rest bone lengths (the OFFSETs, or the median
position-channel values where a joint has those), so they do not depend on
the pose. Where geometry matters (which way is up, left or forward) the
poses of up to `MAX_SAMPLES` frames spread over the take are used, not the
rest pose: many files (Bandai's among them) have a rest pose that is no
human pose at all, every bone along one axis.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from emosim.data.bvh import Bvh

__all__ = ["RigTree", "rest_pose", "MAX_SAMPLES", "COINCIDE_FRACTION"]

#: Frames whose poses stand for the take.
MAX_SAMPLES = 64
#: Two joints coincide when they are never further apart than this fraction
#: of the skeleton's tree diameter (~2 mm on an adult).
COINCIDE_FRACTION = 1e-3


def rest_pose(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Rest translations (J, 3) from each parent and rest positions (J, 3), every rotation zero, file units.

    A translation is the OFFSET, except along axes with position channels,
    which hold the median channel value; the root sits at the origin.
    """
    local = bvh.offsets.copy()
    where = [(j, "XYZ".index(ch[0]), sl.start + k) for j, (joint, sl) in enumerate(zip(bvh.joints, bvh.channel_slices()))
             for k, ch in enumerate(joint.channels) if ch.endswith("position")]
    if where and bvh.n_frames:
        rows, axes, cols = (list(x) for x in zip(*where))
        local[rows, axes] = np.median(bvh.motion[:, cols], axis=0)
    world = np.zeros_like(local)
    for j, p in enumerate(bvh.parents):  # parents come first in file order
        if p >= 0:
            world[j] = world[p] + local[j]
        else:
            local[j] = 0.0
    return local, world


@dataclasses.dataclass(frozen=True, eq=False)
class RigTree:
    """The hierarchy of a `Bvh` with rest lengths and a few sampled poses.

    Attributes:
        bvh: the parsed file.
        children: per joint, its children's indices (End Sites included).
        rest_local: (J, 3) rest translation from the parent, file units (root: zero).
        rest_world: (J, 3) rest-pose positions with every rotation zero, file units.
        depth: (J,) rest length of the path from the root, file units.
        sample_pos: (S, J, 3) world positions on S sampled frames, file units and axes.
        sample_rot: (S, J, 3, 3) world rotations on those frames.
    """

    bvh: Bvh
    children: tuple[tuple[int, ...], ...]
    rest_local: np.ndarray
    rest_world: np.ndarray
    depth: np.ndarray
    sample_pos: np.ndarray
    sample_rot: np.ndarray

    @classmethod
    def from_bvh(cls, bvh: Bvh, fk: tuple[np.ndarray, np.ndarray] | None = None) -> "RigTree":
        """Build from a parsed file; `fk` = `bvh.forward_kinematics()` when the caller has it already."""
        J = len(bvh.joints)
        children: list[list[int]] = [[] for _ in range(J)]
        for j, p in enumerate(bvh.parents):
            if p >= 0:
                children[p].append(j)
        local, world = rest_pose(bvh)
        depth = np.zeros(J)
        for j, p in enumerate(bvh.parents):
            if p >= 0:
                depth[j] = depth[p] + float(np.linalg.norm(local[j]))
        pos, rot = fk if fk is not None else (None, None)
        frames = np.unique(np.linspace(0, bvh.n_frames - 1, min(MAX_SAMPLES, bvh.n_frames)).round().astype(int))
        if pos is None:
            pos, rot = dataclasses.replace(bvh, motion=bvh.motion[frames]).forward_kinematics()
        else:
            pos, rot = pos[frames], rot[frames]
        return cls(bvh, tuple(tuple(c) for c in children), local, world, depth, pos, rot)

    # ---------------------------------------------------------------- tree
    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        """Joint names, End Sites included."""
        return self.bvh.names

    @functools.cached_property
    def parents(self) -> tuple[int, ...]:
        """Parent index per joint (-1 for the root)."""
        return self.bvh.parents

    @functools.cached_property
    def _ancestors(self) -> tuple[tuple[int, ...], ...]:
        out: list[tuple[int, ...]] = []
        for j, p in enumerate(self.parents):  # parents come first in file order
            out.append((j,) + (out[p] if p >= 0 else ()))
        return tuple(out)

    @functools.cached_property
    def _ancestor_sets(self) -> tuple[frozenset[int], ...]:
        return tuple(frozenset(a) for a in self._ancestors)

    @functools.cached_property
    def leaves(self) -> tuple[int, ...]:
        """Joints without children (End Sites, and joints a file leaves without one)."""
        return tuple(j for j, c in enumerate(self.children) if not c)

    def ancestors(self, j: int) -> list[int]:
        """`j`, its parent, ..., the root."""
        return list(self._ancestors[j])

    def is_ancestor(self, a: int, j: int) -> bool:
        """True if `a` is `j` or one of its ancestors."""
        return a in self._ancestor_sets[j]

    def lca(self, *joints: int) -> int:
        """Lowest common ancestor of one or more joints."""
        others = [self._ancestor_sets[j] for j in joints[1:]]
        return next(a for a in self._ancestors[joints[0]] if all(a in o for o in others))

    @functools.cached_property
    def depth_index(self) -> np.ndarray:
        """(J,) number of joints between each joint and the root."""
        out = np.zeros(len(self.parents), dtype=int)
        for j, p in enumerate(self.parents):
            if p >= 0:
                out[j] = out[p] + 1
        return out

    def path(self, a: int, b: int) -> list[int]:
        """Joints on the tree path from `a` to `b`, both included."""
        c = self.lca(a, b)
        up = self.ancestors(a)
        down = self.ancestors(b)
        return up[: up.index(c) + 1] + down[: down.index(c)][::-1]

    def median(self, a: int, b: int, c: int) -> int:
        """The one joint on all three paths between a, b and c (where they branch)."""
        return max((self.lca(a, b), self.lca(b, c), self.lca(a, c)), key=lambda k: self.depth_index[k])

    def dist(self, a: int, b: int) -> float:
        """Rest length of the tree path between two joints, file units."""
        return float(self.depth[a] + self.depth[b] - 2 * self.depth[self.lca(a, b)])

    # ------------------------------------------------------------- geometry
    @functools.cached_property
    def diameter(self) -> float:
        """The longest tree path between two leaves, file units (~2.4 m for an adult: finger tip to toe)."""
        leaves = self.leaves
        best = 0.0
        for k, a in enumerate(leaves):
            for b in leaves[k + 1:]:
                best = max(best, self.dist(a, b))
        return best

    @functools.cached_property
    def tol(self) -> float:
        """Distance under which two joints coincide, file units."""
        return COINCIDE_FRACTION * max(self.diameter, 1e-12)

    def coincide(self, a: int, b: int) -> bool:
        """True if joints a and b are at the same place in every sampled frame."""
        return bool(np.linalg.norm(self.sample_pos[:, a] - self.sample_pos[:, b], axis=-1).max() < self.tol)

    def settled(self, j: int) -> int:
        """`j`, or the nearest ancestor not at its place (an End Site with zero offset stands for its joint)."""
        while self.parents[j] >= 0 and self.coincide(j, self.parents[j]):
            j = self.parents[j]
        return j

    def bone_into(self, j: int) -> np.ndarray:
        """(3,) rest vector from the nearest ancestor not at `j`'s place to `j` (zero for the root)."""
        a = self.parents[j]
        while a >= 0 and np.linalg.norm(self.rest_world[j] - self.rest_world[a]) < self.tol:
            a = self.parents[a]
        return self.rest_world[j] - self.rest_world[a] if a >= 0 else np.zeros(3)

    def distinct_between(self, a: int, b: int) -> list[int]:
        """Joints strictly between a and b on their path that are at a place of their own.

        A joint at its predecessor's place (a zero-length bone: CMU's LowerBack,
        LHipJoint, Neck) is collapsed into it, and one at b's place into b.
        """
        out: list[int] = []
        prev = a
        for j in self.path(a, b)[1:-1]:
            if not self.coincide(j, prev) and not self.coincide(j, b):
                out.append(j)
                prev = j
        return out
