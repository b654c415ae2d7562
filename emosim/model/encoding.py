"""Feature encoding of clips for the RNNPB: root-relative pose plus root velocity.

A frame of a (T, 26, 3) clip becomes one feature vector (raw, before
normalisation):

    [ pose_heading_m (J-1)*3 | root_height_m | v_forward_mps, v_lateral_mps | yaw_rate_radps ]

* pose_heading_m: every joint except the root, minus the root, rotated into
  the heading frame of that frame (x forward, y left, z up);
* root_height_m: the root's z;
* v_forward_mps, v_lateral_mps: the root's horizontal displacement to the next
  frame, in the heading frame of this frame, times fps;
* yaw_rate_radps: the (wrapped) heading change to the next frame, times fps.

With `root="offset"` (standing: one stays in place) the last three raw
features are instead the root's horizontal offset from frame 0, in the
heading frame of frame 0, and the heading change since frame 0: bounded, so
a generated stand cannot wander off by integrating small velocity errors
(synthetic Case 1 stands generated from PB midpoints drifted up to 0.07 m/s,
35 cm in 5 s, with velocities; at most 0.02 m/s with offsets). It does not
make the midpoints interpolate better: between their parents on >= 2 of 3
features for 47 of 100 midpoints over seeds 0-9 with offsets, 56 of 100 with
velocities.

The root is the pelvis for the full view and the torso (T8) for the 9-joint
upper view. Because the global position and heading are not in the features,
a network trained on them can walk for any length: `Encoder.decode`
integrates the velocities from a start pose. The last frame has no "next"
frame; it repeats the previous frame's velocity (it is never needed to decode).

`decode(encode(clip), start=root_start(clip))` gives the clip back up to float
error; canonical clips start at (0, 0, yaw 0), the default start.

With `contacts=True` (26-joint view) four contact channels follow:

    [ ... | c_RightFoot, c_RightToe, c_LeftFoot, c_LeftToe ]

the clip's stance labels (`Clip.contacts` when it carries them, else
`emosim.data.metrics.stance_contacts`, the labels the retargeter uses), 1 in
stance and 0 otherwise, normalised with a fixed mean and std of 0.5 (so they
read -1 / +1 whatever the data: a stand in stance throughout would otherwise
have a zero std, and one frame off the floor would read as a huge value). The
network predicts them with the pose, and generation locks the feet to them
(`emosim.model.footlock`).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from emosim.constants import DEFAULT_FPS, FOOT_INDICES, JOINT_INDEX, NUM_JOINTS, UPPER_BODY_INDICES, VIEWS, view_index
from emosim.contact import keypoint_contacts
from emosim.data.clip import Clip
from emosim.data.metrics import STANCE_HEIGHT_TOL_M, STANCE_SPEED_TOL_MPS, stance_contacts
from emosim.data.skeleton import check_positions, heading_angles
from emosim.errors import ConfigError, DataError, ShapeError
from emosim.geometry import rotation_2d

__all__ = ["Encoder", "raw_features", "features_to_positions", "root_start", "feature_dim", "root_index", "ROOT_MODES",
           "N_CONTACTS", "pose_feature_indices"]

#: How the root's horizontal motion is encoded: per-frame velocities, or offsets from frame 0.
ROOT_MODES: tuple[str, ...] = ("velocity", "offset")

#: Normalisation never divides by less than this (a constant feature, e.g. a
#: fixed bone, would otherwise blow up to huge values).
_STD_FLOOR = 1e-3

#: Contact channels of the 26-joint view: RightFoot, RightToe, LeftFoot, LeftToe (FOOT_INDICES order).
N_CONTACTS = len(FOOT_INDICES)


def root_index(view: str) -> int:
    """Index of the root joint within the view: Pelvis (full) or T8 (upper)."""
    if view == "full":
        return JOINT_INDEX["Pelvis"]
    if view == "upper":
        return UPPER_BODY_INDICES.index(JOINT_INDEX["T8"])
    raise ConfigError(f"unknown view {view!r}; expected one of {', '.join(VIEWS)}")


def _n_joints(view: str) -> int:
    root_index(view)  # validates the view
    return NUM_JOINTS if view == "full" else len(UPPER_BODY_INDICES)


def feature_dim(view: str, contacts: bool = False) -> int:
    """Feature size D: 3 (J - 1) pose + 1 height + 2 velocity + 1 yaw rate (79 full, 28 upper), + 4 contacts."""
    return 3 * (_n_joints(view) - 1) + 4 + (N_CONTACTS if contacts else 0)


def pose_feature_indices(view: str, joints: Sequence[str]) -> np.ndarray:
    """Feature indices (x, y, z each) of the root-relative pose of `joints` of a view that has them.

    A joint the view lacks (a hand tip in the 9-joint upper body) is left out;
    the root itself has no pose features.
    """
    r = root_index(view)
    out = []
    for name in joints:
        try:
            j = view_index(view, name)
        except KeyError:
            continue
        if j == r:
            continue
        k = j if j < r else j - 1
        out.extend((3 * k, 3 * k + 1, 3 * k + 2))
    return np.array(sorted(out), dtype=int)


def root_start(clip: Clip) -> tuple[float, float, float]:
    """(x_m, y_m, yaw_rad) of the root at frame 0: the `start` that decodes `clip` exactly."""
    r = root_index(clip.view)
    yaw0 = float(heading_angles(clip.positions[:1])[0])
    return float(clip.positions[0, r, 0]), float(clip.positions[0, r, 1]), yaw0


def _check_root(root: str) -> None:
    if root not in ROOT_MODES:
        raise ConfigError(f"unknown root encoding {root!r}; expected one of {', '.join(ROOT_MODES)}")


def raw_features(positions: np.ndarray, fps: float, root: str = "velocity") -> np.ndarray:
    """Un-normalised features (T, D) of positions (T, 26, 3) or (T, 9, 3) metres at `fps`.

    `root`: "velocity" (the last three features are the root's velocity and
    yaw rate) or "offset" (its offset and heading change from frame 0).
    """
    _check_root(root)
    pos = check_positions(positions, joints=None)
    view = "full" if pos.shape[1] == NUM_JOINTS else "upper"
    r = root_index(view)
    T = pos.shape[0]
    yaw = np.unwrap(heading_angles(pos))
    rot_inv = rotation_2d(-yaw)  # world -> heading frame
    root_m = pos[:, r]
    rel = np.delete(pos - root_m[:, None], r, axis=1)  # (T, J-1, 3)
    rel_xy = np.einsum("tij,tkj->tki", rot_inv, rel[..., :2])
    pose = np.concatenate([rel_xy, rel[..., 2:]], axis=-1).reshape(T, -1)
    vel = np.zeros((T, 3))
    if root == "offset":
        vel[:, :2] = (root_m[:, :2] - root_m[:1, :2]) @ rot_inv[0].T
        vel[:, 2] = yaw - yaw[0]
    elif T > 1:
        dxy = np.diff(root_m[:, :2], axis=0)
        vel[:-1, :2] = np.einsum("tij,tj->ti", rot_inv[:-1], dxy) * fps
        vel[:-1, 2] = np.diff(yaw) * fps
        vel[-1] = vel[-2]
    return np.concatenate([pose, root_m[:, 2:3], vel], axis=1)


def features_to_positions(features: np.ndarray, fps: float, view: str,
                          start: tuple[float, float, float] = (0.0, 0.0, 0.0), root: str = "velocity") -> np.ndarray:
    """Integrate raw features (T, D) back to positions (T, J, 3) metres.

    Args:
        features: raw (un-normalised) features, as `raw_features` returns.
        fps: frame rate used to integrate the velocities.
        view: "full" or "upper".
        start: root (x_m, y_m, yaw_rad) at frame 0.
        root: the root encoding of `features` ("velocity" or "offset").
    """
    _check_root(root)
    D = feature_dim(view)
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != D:
        raise ShapeError(f"{view} features", f"(T, {D})", f.shape)
    T, J, r = f.shape[0], _n_joints(view), root_index(view)
    vel = f[:, -3:]
    if root == "offset":
        yaw = start[2] + vel[:, 2]
    else:
        yaw = start[2] + np.concatenate([[0.0], np.cumsum(vel[:-1, 2]) / fps])
    rot = rotation_2d(yaw)
    root_m = np.zeros((T, 3))
    root_m[:, :2] = start[:2]
    if root == "offset":
        root_m[:, :2] += vel[:, :2] @ rotation_2d(np.array([start[2]]))[0].T
    elif T > 1:
        step = np.einsum("tij,tj->ti", rot[:-1], vel[:-1, :2]) / fps
        root_m[1:, :2] += np.cumsum(step, axis=0)
    root_m[:, 2] = f[:, -4]
    rel = f[:, : 3 * (J - 1)].reshape(T, J - 1, 3)
    rel_xy = np.einsum("tij,tkj->tki", rot, rel[..., :2])
    rel_world = np.concatenate([rel_xy, rel[..., 2:]], axis=-1)
    pos = np.insert(rel_world, r, 0.0, axis=1) + root_m[:, None]
    return pos


@dataclasses.dataclass(frozen=True, eq=False)
class Encoder:
    """Normalised feature encoding of one view, with statistics fitted on training clips.

    Attributes:
        view: "full" (26 joints, D = 79) or "upper" (9 joints, D = 28).
        mean: (D,) feature mean over the training frames.
        std: (D,) feature standard deviation (floored at 1e-3).
        fps: frame rate of the training clips (generation integrates at this rate).
        root: root encoding, "velocity" or "offset" (see the module docstring).
        contacts: whether the features end with the four contact channels (26-joint view).
        contact_floor_m: (4,) each contact point's floor height over the training clips
            (mean of their 2nd percentiles): the floor a stream is labelled against
            before it has shown its own (`encode_streamed`). None without contacts.
    """

    view: str
    mean: np.ndarray
    std: np.ndarray
    fps: float = DEFAULT_FPS
    root: str = "velocity"
    contacts: bool = False
    contact_floor_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        _check_root(self.root)
        if self.contacts and self.view != "full":
            raise ConfigError(f"contact channels need the 26-joint view (feet); this encoder is {self.view!r}")
        if self.contacts:
            floor = np.zeros(N_CONTACTS) if self.contact_floor_m is None else np.asarray(self.contact_floor_m, np.float64)
            if floor.shape != (N_CONTACTS,):
                raise ShapeError("encoder contact_floor_m", f"({N_CONTACTS},)", floor.shape)
            object.__setattr__(self, "contact_floor_m", floor)
        D = feature_dim(self.view, self.contacts)
        for name in ("mean", "std"):
            arr = np.asarray(getattr(self, name), dtype=np.float64).copy()
            if arr.shape != (D,):
                raise ShapeError(f"encoder {name}", f"({D},)", arr.shape)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if np.any(self.std <= 0):
            raise DataError("encoder std must be positive")

    @property
    def dim(self) -> int:
        """Feature size D."""
        return feature_dim(self.view, self.contacts)

    @property
    def pose_dim(self) -> int:
        """Size of the features before the contact channels (79 full, 28 upper)."""
        return feature_dim(self.view)

    @staticmethod
    def clip_contacts(clip: Clip) -> np.ndarray:
        """(T, 4) stance labels of a 26-joint clip: its own `contacts`, else `stance_contacts`."""
        return np.asarray(clip.contacts if clip.contacts is not None else stance_contacts(clip), dtype=bool)

    def _raw(self, clip: Clip) -> np.ndarray:
        raw = raw_features(clip.positions, clip.fps, self.root)
        if not self.contacts:
            return raw
        return np.concatenate([raw, self.clip_contacts(clip).astype(np.float64)], axis=1)

    @classmethod
    def fit(cls, clips: Sequence[Clip], view: str | None = None, root: str = "velocity",
            contacts: bool = False) -> "Encoder":
        """Fit mean/std on the frames of `clips` (all of the same view and fps); `contacts`: add the contact channels."""
        if not clips:
            raise DataError("Encoder.fit: no clips given")
        view = view or clips[0].view
        clips = [c.upper() if view == "upper" else c for c in clips]
        bad = [c.source or c.name for c in clips if c.view != view]
        if bad:
            raise DataError(f"Encoder.fit: clips {bad[:3]} are not in the {view!r} view")
        fps = clips[0].fps
        if any(abs(c.fps - fps) > 1e-9 for c in clips):
            raise DataError(f"Encoder.fit: clips have different fps {sorted({c.fps for c in clips})}; resample first")
        feats = np.concatenate([raw_features(c.positions, c.fps, root) for c in clips])
        mean, std = feats.mean(0), np.maximum(feats.std(0), _STD_FLOOR)
        floor = None
        if contacts:
            if view != "full":
                raise ConfigError(f"contact channels need the 26-joint view (feet); got {view!r}")
            mean = np.concatenate([mean, np.full(N_CONTACTS, 0.5)])
            std = np.concatenate([std, np.full(N_CONTACTS, 0.5)])
            floor = np.mean([np.percentile(c.positions[:, list(FOOT_INDICES), 2], 2.0, axis=0) for c in clips], axis=0)
        return cls(view=view, mean=mean, std=std, fps=fps, root=root, contacts=contacts, contact_floor_m=floor)

    def _check_clip(self, clip: Clip) -> Clip:
        if self.view == "upper" and clip.view == "full":
            clip = clip.upper()
        if clip.view != self.view:
            raise DataError(f"clip {clip.source or clip.name} is in the {clip.view!r} view; this encoder expects {self.view!r}")
        if abs(clip.fps - self.fps) > 1e-6:
            clip = clip.resample(self.fps)
        return clip

    def encode(self, clip: Clip) -> np.ndarray:
        """Normalised features (T, D) of a clip (resampled to the encoder's fps if needed)."""
        clip = self._check_clip(clip)
        return (self._raw(clip) - self.mean) / self.std

    def encode_streamed(self, first: np.ndarray, prev: np.ndarray, cur: np.ndarray,
                        contacts: np.ndarray | None = None) -> np.ndarray:
        """Normalised feature (D,) of frame `prev` of a stream, given the frame after it.

        Args:
            first, prev, cur: (J, 3) positions in this encoder's view and rate: the
                stream's first frame (the origin of "offset" root features), the
                frame to encode, and the next one (its velocity).
            contacts: (4,) stance labels of `prev`, for an encoder with contact channels;
                default: the height-and-speed rule of `stance_contacts` against the
                training floor (`contact_floor_m`), speed from `prev` to `cur`, no
                short runs dropped (a stream cannot see ahead).
        Equals row t of `encode` on the whole stream, but for the contact channels
        when their default differs from the whole clip's labels.
        """
        if self.root == "offset":
            f = raw_features(np.stack([first, prev]), self.fps, "offset")[1]
        else:
            f = raw_features(np.stack([prev, cur]), self.fps)[0]
        if self.contacts:
            if contacts is None:
                feet = np.stack([prev, cur])[:, list(FOOT_INDICES)]
                contacts = keypoint_contacts(feet, self.fps, STANCE_HEIGHT_TOL_M, STANCE_SPEED_TOL_MPS,
                                             floor_m=self.contact_floor_m)[0]
            f = np.concatenate([f, np.asarray(contacts, dtype=np.float64).reshape(N_CONTACTS)])
        return (f - self.mean) / self.std

    def contact_values(self, features: np.ndarray) -> np.ndarray:
        """(T, 4) contact channels of normalised features, back in label units (about 0..1; > 0.5: in stance)."""
        if not self.contacts:
            raise ConfigError("this encoder has no contact channels")
        f = np.asarray(features, dtype=np.float64)
        return f[:, self.pose_dim:] * self.std[self.pose_dim:] + self.mean[self.pose_dim:]

    def decode(self, features: np.ndarray, start: tuple[float, float, float] = (0.0, 0.0, 0.0), **labels) -> Clip:
        """A Clip from normalised features (T, D); `labels` go to the Clip (emotion=..., behaviour=...)."""
        f = np.asarray(features, dtype=np.float64)
        if f.ndim != 2 or f.shape[1] != self.dim:
            raise ShapeError(f"{self.view} features", f"(T, {self.dim})", f.shape)
        raw = f * self.std + self.mean
        pos = features_to_positions(raw[:, : self.pose_dim], self.fps, self.view, start, self.root)
        labels.setdefault("source", "rnnpb")
        if self.contacts:
            labels.setdefault("contacts", raw[:, self.pose_dim:] > 0.5)
        return Clip(positions=pos, fps=self.fps, **labels)

    def state_dict(self) -> dict:
        """Plain types and tensors only, for torch.save(weights_only=True) checkpoints."""
        import torch

        d = {"view": self.view, "fps": float(self.fps), "root": self.root, "contacts": bool(self.contacts),
             "mean": torch.from_numpy(np.array(self.mean)), "std": torch.from_numpy(np.array(self.std))}
        if self.contacts:
            d["contact_floor_m"] = torch.from_numpy(np.array(self.contact_floor_m))
        return d

    @classmethod
    def from_state_dict(cls, state: dict) -> "Encoder":
        """Inverse of `state_dict` (encoders saved before contact channels load without them)."""
        floor = state.get("contact_floor_m")
        return cls(view=str(state["view"]), fps=float(state["fps"]), root=str(state.get("root", "velocity")),
                   mean=np.asarray(state["mean"].numpy()), std=np.asarray(state["std"].numpy()),
                   contacts=bool(state.get("contacts", False)),
                   contact_floor_m=None if floor is None else np.asarray(floor.numpy()))
