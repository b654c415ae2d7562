"""`Clip`: one motion take on the 26-joint skeleton (or its 9-joint upper body)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from emosim.constants import (BEHAVIOURS, FOOT_INDICES, JOINT_INDEX, JOINT_NAMES, LABELS, NUM_JOINTS,
                              UPPER_BODY_INDICES, swap_side)
from emosim.data.skeleton import check_positions, heading_vectors, to_flat, upper_body
from emosim.errors import DataError, LimitError
from emosim.geometry import rotation_z
from emosim.io import atomic_save_npz
from emosim.limits import check_fps, check_limit, current_limits
from emosim.npzfile import read_npz

__all__ = ["Clip", "check_label"]

_FORMAT_VERSION = 1
#: What `Clip.load` reads, and the dtype each field must have (`emosim.npzfile.KINDS`).
_FIELDS = {"positions": "finite", "fps": "finite", "emotion": "str", "behaviour": "str", "subject": "str",
           "take": "int", "source": "str", "contacts": "bool"}


def check_label(value: str | None, valid: tuple[str, ...], what: str) -> str | None:
    """Return `value` if it is None or one of `valid`, else raise a DataError naming both."""
    if value is not None and value not in valid:
        raise DataError(f"unknown {what} {value!r}; expected one of {', '.join(valid)}")
    return value


def _check_size(positions: np.ndarray, fps: float, name: str) -> None:
    """Frames, frame rate and coordinates within `emosim.limits` (a clip 1e306 m away is not motion)."""
    check_limit("max_frames", int(positions.shape[0]), f"clip {name}: frames")
    check_fps(fps, f"clip {name}: fps")
    limit = current_limits().max_position_m
    if positions.size and np.abs(positions).max() > limit:
        check_limit("max_position_m", float(np.abs(positions).max()), f"clip {name}: largest |coordinate| in m")


@dataclasses.dataclass(frozen=True, eq=False)
class Clip:
    """A motion take: joint positions plus labels.

    Attributes:
        positions: (T, 26, 3) metres, world frame, Z up; or (T, 9, 3) for the
            Kinect-style upper-body view (see `emosim.constants`).
        fps: frames per second.
        emotion: one of `emosim.constants.LABELS`, or None if unknown.
        behaviour: "stand", "walk", or None.
        subject: performer id ("" if unknown).
        take: take id within subject/emotion/behaviour.
        source: where the clip came from (file path, "synth", ...).
        contacts: (T, 4) stance labels of RightFoot, RightToe, LeftFoot, LeftToe
            (emosim.data.metrics.stance_contacts order), or None when the clip
            does not carry them (a mocap take: they are worked out from the
            positions where needed). Generated clips carry the contacts their
            feet were locked to; the retargeter takes them instead of detecting
            stance again.
    """

    positions: np.ndarray
    fps: float
    emotion: str | None = None
    behaviour: str | None = None
    subject: str = ""
    take: int = 0
    source: str = ""
    contacts: np.ndarray | None = None

    def __post_init__(self) -> None:
        pos = check_positions(self.positions, what=f"positions of clip {self.source or '<unnamed>'}", joints=None)
        pos.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0:
            raise DataError(f"fps of clip {self.source or '<unnamed>'}: got {self.fps!r}; expected a positive number")
        _check_size(pos, fps, self.source or "<unnamed>")
        object.__setattr__(self, "fps", fps)
        check_label(self.emotion, LABELS, "emotion")
        check_label(self.behaviour, BEHAVIOURS, "behaviour")
        object.__setattr__(self, "take", int(self.take))
        if self.contacts is not None:
            flags = np.asarray(self.contacts)
            if flags.shape != (pos.shape[0], len(FOOT_INDICES)) or pos.shape[1] != NUM_JOINTS:
                raise DataError(f"contacts of clip {self.source or '<unnamed>'}: got shape {flags.shape}; expected "
                                f"({pos.shape[0]}, {len(FOOT_INDICES)}) on a 26-joint clip")
            flags = flags.astype(bool)
            flags.setflags(write=False)
            object.__setattr__(self, "contacts", flags)

    # ------------------------------------------------------------------ views
    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.positions.shape[0])

    @property
    def duration_s(self) -> float:
        """Duration in seconds, (T - 1) / fps."""
        return (self.n_frames - 1) / self.fps

    @property
    def view(self) -> str:
        """"full" for 26 joints, "upper" for the 9-joint upper body."""
        return "full" if self.positions.shape[1] == NUM_JOINTS else "upper"

    @property
    def flat(self) -> np.ndarray:
        """(T, 78) (or (T, 27)) flat view of the positions."""
        return to_flat(self.positions)

    def upper(self) -> "Clip":
        """This clip reduced to the 9-joint upper-body view."""
        if self.view == "upper":
            return self
        return self.replace(positions=upper_body(self.positions), contacts=None)

    def frames(self, start: int | None = None, stop: int | None = None) -> "Clip":
        """Frames start..stop-1 (Python slice rules), contacts cut alike."""
        cut = slice(start, stop)
        return self.replace(positions=self.positions[cut],
                            contacts=None if self.contacts is None else self.contacts[cut])

    def replace(self, **changes) -> "Clip":
        """A copy with some fields changed (dataclasses.replace)."""
        return dataclasses.replace(self, **changes)

    @property
    def name(self) -> str:
        """A file-name-safe id: subject_emotion_behaviour_take."""
        parts = [self.subject or "anon", self.emotion or "unlabelled", self.behaviour or "any", f"{self.take:02d}"]
        return "_".join(parts)

    # -------------------------------------------------------------- transforms
    def resample(self, fps: float) -> "Clip":
        """Linear interpolation in time to a new frame rate (same duration)."""
        fps = float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise DataError(f"resample: got fps {fps!r}; expected a positive number")
        if self.n_frames == 1 or fps == self.fps:
            return self.replace(fps=fps)
        t_old = np.arange(self.n_frames) / self.fps
        n_new = int(np.floor(self.duration_s * fps + 1e-9)) + 1
        t_new = np.arange(n_new) / fps
        flat = self.flat
        out = np.empty((n_new, flat.shape[1]))
        for k in range(flat.shape[1]):
            out[:, k] = np.interp(t_new, t_old, flat[:, k])
        contacts = None
        if self.contacts is not None:  # each new frame takes the label of the nearest old one
            nearest = np.clip(np.round(t_new * self.fps).astype(int), 0, self.n_frames - 1)
            contacts = self.contacts[nearest]
        return self.replace(positions=out.reshape(n_new, -1, 3), fps=fps, contacts=contacts)

    def mirrored(self) -> "Clip":
        """The left-right mirror image: y -> -y (the x-z plane) and every Left joint swapped with its Right one.

        A canonical clip (facing +X, left = +Y) stays canonical; a walk that
        turns left becomes one that turns right. Used to double the takes of
        motions whose emotion does not depend on the side (a sad walk
        mirrored is a sad walk).
        """
        names = [JOINT_NAMES[i] for i in (range(NUM_JOINTS) if self.view == "full" else UPPER_BODY_INDICES)]
        perm = [names.index(swap_side(n)) for n in names]
        pos = np.array(self.positions)[:, perm]
        pos[..., 1] *= -1.0
        return self.replace(positions=pos, source=f"mirrored {self.source}".strip())

    def canonicalise(self, floor_percentile: float = 1.0) -> "Clip":
        """Floor at z = 0, facing +X at frame 0, pelvis (or torso) at the origin.

        The floor is the `floor_percentile`-th percentile over frames of the
        lowest foot point (Foot/Toe joints), robust to a stray frame. The
        upper-body view has no feet: its height is kept.
        """
        pos = np.array(self.positions)
        fwd = heading_vectors(pos[:1])[0]
        rot = rotation_z(-np.arctan2(fwd[1], fwd[0]))
        pos = pos @ rot.T
        root = JOINT_INDEX["Pelvis"] if self.view == "full" else UPPER_BODY_INDICES.index(JOINT_INDEX["T8"])
        pos[:, :, :2] -= pos[0, root, :2]
        if self.view == "full":
            lowest = pos[:, list(FOOT_INDICES), 2].min(axis=1)
            pos[:, :, 2] -= np.percentile(lowest, floor_percentile)
        return self.replace(positions=pos)

    # --------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike) -> Path:
        """Write the clip to a .npz file atomically; returns the path."""
        path = Path(path)
        atomic_save_npz(
            path,
            format_version=np.int64(_FORMAT_VERSION),
            positions=self.positions,
            fps=np.float64(self.fps),
            emotion=np.str_(self.emotion or ""),
            behaviour=np.str_(self.behaviour or ""),
            subject=np.str_(self.subject),
            take=np.int64(self.take),
            source=np.str_(self.source),
            **({} if self.contacts is None else {"contacts": self.contacts}),
        )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Clip":
        """Read a clip written by `save` (no pickles are loaded); files without contacts give contacts None."""
        path = Path(path)
        z = read_npz(path, "clip", _FIELDS, required=("positions", "fps"), version=_FORMAT_VERSION,
                     hint="expected a file written by Clip.save or 'emosim data synth'")
        for key in ("fps", "take"):
            if key in z and z[key].ndim != 0:
                raise DataError(f"{path}: clip field {key!r} has shape {z[key].shape}; expected a single number")
        get = lambda k: str(z[k]) if k in z else ""  # noqa: E731
        try:
            return cls(
                positions=z["positions"],
                fps=float(z["fps"]),
                emotion=get("emotion") or None,
                behaviour=get("behaviour") or None,
                subject=get("subject"),
                take=int(z["take"]) if "take" in z else 0,
                source=get("source") or str(path),
                contacts=z.get("contacts"),
            )
        except LimitError as exc:
            raise LimitError(f"{path}: {exc.what}", exc.value, exc.limit, exc.env, exc.below) from None
        except DataError as exc:
            raise DataError(f"{path}: {exc}") from None
