"""`Reference`: a retargeted motion, the joint targets PD tracking follows; saved as .npz atomically."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from emosim.constants import HUMANOID_JOINTS, NUM_JOINTS
from emosim.errors import DataError, LimitError
from emosim.humanoid import fitted_model, fitted_spec
from emosim.io import atomic_save_npz
from emosim.limits import check_fps, check_limit
from emosim.npzfile import read_npz

__all__ = ["Reference", "FORMAT_VERSION", "check_reference"]

FORMAT_VERSION = 1

#: What `Reference.load` reads and the dtype of each (`emosim.npzfile.KINDS`).
_FIELDS = {"fps": "finite", "view": "str", "source": "str", "config_json": "str", "contacts": "bool",
           **{name: "finite" for name in ("qpos", "qvel", "site_positions_m", "body_positions_m", "target_positions_m",
                                          "keypoint_error_m", "sole_height_m", "bone_scales", "body_pos_m",
                                          "site_pos_m", "contact_points_m")}}

_ARRAYS = ("qpos", "qvel", "site_positions_m", "body_positions_m", "target_positions_m", "contacts",
           "keypoint_error_m", "sole_height_m", "bone_scales", "body_pos_m", "site_pos_m", "contact_points_m")


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """A retargeted clip on the humanoid.

    Attributes:
        qpos: (T, nq) generalized positions (root xyz m, root quat wxyz, 40 hinges rad).
        qvel: (T, nv) velocities by central differences (mj_differentiatePos), m/s and rad/s.
        fps: frames per second.
        site_positions_m: (T, 26, 3) keypoint sites of the humanoid, world, m (JOINT_NAMES order).
        body_positions_m: (T, nbody, 3) body origins, world, m (body 0 is the world).
        target_positions_m: (T, J, 3) the clip's joints after calibration (floor at z=0), m;
            J = 26, or 9 for the upper-body view.
        contacts: (T, 4) stance flags of RightFoot, RightToe, LeftFoot, LeftToe (from the clip).
        contact_points_m: (T, 4, 3) the humanoid's points for those channels: the middle of each
            heel's rear sole edge and each toe keypoint, world, m.
        keypoint_error_m: (T,) mean distance between mapped sites and targets, m.
        sole_height_m: (T,) height of the lowest sole corner, m (< 0 is penetration).
        bone_scales: (B,) bone scales of the humanoid this reference is for (all 1: the stock model).
        body_pos_m: (nbody, 3) body offsets of that humanoid after calibration (model.body_pos), m.
        site_pos_m: (nsite, 3) its site offsets (model.site_pos), m.
        view: "full" or "upper".
        source: the clip it came from.
        config: the resolved RetargetConfig as a dict.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    fps: float
    site_positions_m: np.ndarray
    body_positions_m: np.ndarray
    target_positions_m: np.ndarray
    contacts: np.ndarray
    keypoint_error_m: np.ndarray
    sole_height_m: np.ndarray
    bone_scales: np.ndarray
    body_pos_m: np.ndarray
    site_pos_m: np.ndarray
    contact_points_m: np.ndarray
    view: str = "full"
    source: str = ""
    config: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        t = self.qpos.shape[0] if np.ndim(self.qpos) == 2 else -1
        checks = {
            "qpos": (t, None), "qvel": (t, None), "site_positions_m": (t, NUM_JOINTS, 3),
            "body_positions_m": (t, None, 3), "target_positions_m": (t, None, 3), "contacts": (t, 4),
            "contact_points_m": (t, 4, 3),
            "keypoint_error_m": (t,), "sole_height_m": (t,),
        }
        for name, shape in checks.items():
            arr = np.asarray(getattr(self, name))
            if t < 1 or arr.ndim != len(shape) or any(s is not None and s != g for s, g in zip(shape, arr.shape)):
                raise DataError(f"reference {name}: expected shape {shape} (None = any), got {arr.shape}")
        for name in _ARRAYS:
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "fps", float(self.fps))
        check_reference(self)
        if self.view not in ("full", "upper"):
            raise DataError(f"reference {self.source or '<unnamed>'}: view {self.view[:40]!r}; expected full or upper")
        for name in _ARRAYS:
            arr = getattr(self, name)
            if arr.dtype.kind not in "iufb" or (arr.dtype.kind == "f" and not np.isfinite(arr).all()):
                raise DataError(f"reference {self.source or '<unnamed>'}: {name} has dtype {arr.dtype} or non-finite "
                                "values; expected finite real numbers")

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.qpos.shape[0])

    @property
    def hinge_qpos(self) -> np.ndarray:
        """(T, 40) hinge angles, rad, in HUMANOID_JOINTS order (the position actuators' targets)."""
        return self.qpos[:, 7:7 + len(HUMANOID_JOINTS)]

    def model(self) -> mujoco.MjModel:
        """The humanoid this reference was solved for: scaled by `bone_scales`, with the
        calibrated body and site offsets (use it to track the reference in physics)."""
        return fitted_model(self.bone_scales, self.body_pos_m, self.site_pos_m)

    def spec(self) -> mujoco.MjSpec:
        """The MjSpec of `model()` (to add bodies, e.g. a physics assist, before compiling)."""
        return fitted_spec(self.bone_scales, self.body_pos_m, self.site_pos_m)

    def save(self, path: str | os.PathLike) -> Path:
        """Write to .npz atomically (no pickles); returns the path."""
        path = Path(path)
        atomic_save_npz(
            path,
            format_version=np.int64(FORMAT_VERSION),
            fps=np.float64(self.fps),
            view=np.str_(self.view),
            source=np.str_(self.source),
            config_json=np.str_(json.dumps(self.config)),
            **{name: getattr(self, name) for name in _ARRAYS},
        )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Reference":
        """Read a reference written by `save`."""
        path = Path(path)
        z = read_npz(path, "reference", _FIELDS, required=_ARRAYS + ("fps", "view", "source", "config_json"),
                     version=FORMAT_VERSION, version_required=True,
                     hint="expected a file written by 'emosim retarget'")
        if z["fps"].ndim != 0:
            raise DataError(f"{path}: reference field 'fps' has shape {z['fps'].shape}; expected a single number")
        try:
            config = json.loads(str(z["config_json"]))
        except ValueError as exc:
            raise DataError(f"{path}: reference config_json is not JSON ({str(exc)[:80]})") from None
        if not isinstance(config, dict):
            raise DataError(f"{path}: reference config_json holds a {type(config).__name__}; expected an object")
        try:
            return cls(fps=float(z["fps"]), view=str(z["view"]), source=str(z["source"]), config=config,
                       **{name: z[name] for name in _ARRAYS})
        except LimitError as exc:
            raise LimitError(f"{path}: {exc.what}", exc.value, exc.limit, exc.env, exc.below) from None
        except DataError as exc:
            raise DataError(f"{path}: {exc}") from None


def check_reference(reference) -> None:
    """Raise `DataError` unless `reference` (a `Reference` or anything with qpos (T, nq) and fps) can be tracked.

    The frame rate must be positive, finite and within `emosim.limits`, qpos a finite (T, nq) array with
    T within the frame limit. `Reference` runs this on construction; the tracker's callers may run it
    on anything else.
    """
    name = getattr(reference, "source", "") or "<unnamed>"
    try:
        fps = float(reference.fps)
    except (TypeError, ValueError, AttributeError):
        raise DataError(f"reference {name}: fps {getattr(reference, 'fps', None)!r:.40}; expected a number") from None
    if not (np.isfinite(fps) and fps > 0):
        raise DataError(f"reference {name}: fps {fps!r}; expected a positive frame rate")
    check_fps(fps, f"reference {name}: fps")
    qpos = np.asarray(reference.qpos)
    if qpos.ndim != 2 or qpos.shape[0] < 1 or qpos.dtype.kind not in "iuf":
        raise DataError(f"reference {name}: qpos has shape {qpos.shape} dtype {qpos.dtype}; expected (T, nq) numbers")
    check_limit("max_frames", int(qpos.shape[0]), f"reference {name}: frames")
    if not np.isfinite(qpos).all():
        t = int(np.argwhere(~np.isfinite(qpos))[0][0])
        raise DataError(f"reference {name}: qpos has non-finite values (first at frame {t}); NaN/inf are refused")
