"""The project's MuJoCo humanoid: where it lives, loading it, and scaling it to a performer.

The model (assets/humanoid.xml) has one keypoint site per point of the 26-joint
skeleton (`emosim.constants.SKELETON_TO_SITE`). `scaled_model` rebuilds it with
MuJoCo's `MjSpec` so that every skeleton bone has the length a performer's clip
shows: child-body offsets and keypoint sites move along their bones, and each
body's geoms, inertial frame, mass (~ length^3) and inertia (~ length^5) follow
its mean bone scale. The pelvis is then placed so the toes touch the floor.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from emosim.constants import (
    BONES,
    HUMANOID_JOINTS,
    HUMANOID_KEYPOINT_SITES,
    HUMANOID_ROOT_BODY,
    HUMANOID_XML,
    JOINT_NAMES,
    NUM_JOINTS,
    swap_side,
)
from emosim.data.skeleton import bone_lengths, check_positions
from emosim.errors import ConfigError, RetargetError

__all__ = [
    "finite_difference_qvel",
    "interpolate_qpos",
    "model_path",
    "load_spec",
    "load_model",
    "model_bone_lengths",
    "neutral_keypoints",
    "bone_scales_from_positions",
    "scaled_spec",
    "scaled_model",
    "fitted_model",
    "fitted_spec",
    "keypoint_site_ids",
    "hinge_qpos_indices",
    "MIN_BONE_SCALE",
    "MAX_BONE_SCALE",
    "MIN_SINGLE_BONE_SCALE",
    "MAX_SINGLE_BONE_SCALE",
]

#: A median bone scale outside this range means the clip is not a human in metres (cm data),
#: so it is refused rather than silently clamped.
MIN_BONE_SCALE = 0.5
MAX_BONE_SCALE = 2.0
#: Single bones may differ more: rigs place short segments (clavicle, spine, foot) differently
#: (Bandai's shoulder point sits at the clavicle's end); beyond this a joint is broken.
MIN_SINGLE_BONE_SCALE = 0.2
MAX_SINGLE_BONE_SCALE = 4.0

_REPO_ROOT = Path(__file__).resolve().parents[1]


def model_path() -> Path:
    """Absolute path of assets/humanoid.xml."""
    return _REPO_ROOT / HUMANOID_XML


def load_spec(path: str | Path | None = None) -> mujoco.MjSpec:
    """The humanoid as an editable `mujoco.MjSpec` (default: assets/humanoid.xml)."""
    path = Path(path) if path is not None else model_path()
    if not path.is_file():
        raise ConfigError(f"humanoid model {path}: no such file; expected the MJCF at {model_path()}")
    return mujoco.MjSpec.from_file(str(path))


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """The compiled humanoid (default: assets/humanoid.xml)."""
    return load_spec(path).compile()


def keypoint_site_ids(model: mujoco.MjModel) -> np.ndarray:
    """(26,) site ids of the keypoint sites, in JOINT_NAMES order."""
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in HUMANOID_KEYPOINT_SITES])
    if np.any(ids < 0):
        missing = [n for n, i in zip(HUMANOID_KEYPOINT_SITES, ids) if i < 0]
        raise ConfigError(f"model lacks keypoint sites {', '.join(missing)}")
    return ids


def hinge_qpos_indices(model: mujoco.MjModel) -> np.ndarray:
    """(40,) qpos addresses of the hinge joints, in HUMANOID_JOINTS order."""
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in HUMANOID_JOINTS])


def neutral_keypoints(model: mujoco.MjModel) -> np.ndarray:
    """(26, 3) world positions (m) of the keypoint sites, in JOINT_NAMES order, at qpos0."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return data.site_xpos[keypoint_site_ids(model)].copy()


def model_bone_lengths(model: mujoco.MjModel) -> np.ndarray:
    """(B,) lengths (m) of the skeleton bones (BONES order) between keypoint sites at qpos0."""
    return bone_lengths(neutral_keypoints(model)[None])[0]


def bone_scales_from_positions(
    positions_world_m: np.ndarray,
    model: mujoco.MjModel | None = None,
    symmetric: bool = True,
) -> np.ndarray:
    """Per-bone scale factors (B,) that make the model's bones match a clip's.

    Args:
        positions_world_m: (T, 26, 3) joint positions, metres.
        model: the unscaled humanoid (default: load_model()).
        symmetric: average each left/right pair, so a noisy side does not tilt the model.
    Returns:
        (B,) median clip bone length / model bone length, in BONES order.
    """
    pos = check_positions(positions_world_m, what="positions for calibration", joints=NUM_JOINTS)
    model = model if model is not None else load_model()
    ratios = np.median(bone_lengths(pos), axis=0) / model_bone_lengths(model)
    if symmetric:
        index = {(JOINT_NAMES[p], JOINT_NAMES[c]): k for k, (p, c) in enumerate(BONES)}
        mirrored = ratios.copy()
        for (p, c), k in index.items():
            other = (swap_side(p), swap_side(c))
            if other != (p, c) and other in index:
                mirrored[k] = 0.5 * (ratios[k] + ratios[index[other]])
        ratios = mirrored
    median = float(np.median(ratios))
    if not MIN_BONE_SCALE <= median <= MAX_BONE_SCALE:
        raise RetargetError(
            f"the clip's bones are {median:.3g}x the model's (median); expected {MIN_BONE_SCALE}..{MAX_BONE_SCALE}x "
            f"(is the clip in metres, with the 26-joint layout?)"
        )
    bad = (ratios < MIN_SINGLE_BONE_SCALE) | (ratios > MAX_SINGLE_BONE_SCALE)
    if bad.any():
        k = int(np.argmax(bad))
        p, c = BONES[k]
        raise RetargetError(
            f"bone {JOINT_NAMES[p]}->{JOINT_NAMES[c]} is {ratios[k]:.3g}x the model's; expected "
            f"{MIN_SINGLE_BONE_SCALE}..{MAX_SINGLE_BONE_SCALE}x (a joint of the clip is misplaced)"
        )
    return ratios


def scaled_spec(bone_scales: np.ndarray, path: str | Path | None = None) -> mujoco.MjSpec:
    """The humanoid spec with every skeleton bone scaled by `bone_scales` (B,), BONES order."""
    scales = np.asarray(bone_scales, dtype=np.float64)
    if scales.shape != (len(BONES),) or not np.all(np.isfinite(scales)) or np.any(scales <= 0):
        raise ConfigError(f"bone scales: expected {len(BONES)} positive finite numbers, got shape {scales.shape}")
    spec = load_spec(path)
    sites = {j: spec.site(s) for j, s in zip(JOINT_NAMES, HUMANOID_KEYPOINT_SITES)}
    old_site_pos = {j: np.array(s.pos) for j, s in sites.items()}
    body_scales: dict[str, list[float]] = {}
    # BONES runs parents before children, so a bone's parent site already has its new place.
    for (p, c), r in zip(BONES, scales):
        jp, jc = JOINT_NAMES[p], JOINT_NAMES[c]
        body_p = sites[jp].parent
        body_c = sites[jc].parent
        if body_c.name == body_p.name:
            elem, old = sites[jc], old_site_pos[jc]
        elif body_c.parent.name == body_p.name:
            elem, old = body_c, np.array(body_c.pos)
        else:  # pragma: no cover - guards a future edit of the XML
            raise ConfigError(f"bone {jp}->{jc}: sites {sites[jp].name}, {sites[jc].name} are not in one body or parent/child")
        elem.pos = np.array(sites[jp].pos) + r * (old - old_site_pos[jp])
        if elem is body_c:  # a keypoint off its body's origin (the toe) moves along the bone too
            sites[jc].pos = r * old_site_pos[jc]
        body_scales.setdefault(body_p.name, []).append(float(r))
    for body in spec.bodies:
        if body.name == "world":
            continue
        own = body_scales.get(body.name)
        if own is None:  # leaf bodies (toes) take their parent's scale
            own = body_scales.get(body.parent.name, [1.0])
        s = float(np.exp(np.mean(np.log(own))))
        _scale_body_contents(body, s, keep_sites=set(HUMANOID_KEYPOINT_SITES))
    # Stand the scaled model on the floor: lowest keypoint (the toes) at z = 0.
    lowest = float(neutral_keypoints(spec.compile())[:, 2].min())
    root = spec.body(HUMANOID_ROOT_BODY)
    root.pos = np.array(root.pos) - np.array([0.0, 0.0, lowest])
    return spec


def _scale_body_contents(body: mujoco.MjsBody, s: float, keep_sites: set[str]) -> None:
    """Scale a body's geoms, non-keypoint sites, cameras and inertia by a length factor s."""
    for geom in body.geoms:
        geom.pos = np.array(geom.pos) * s
        geom.size = np.array(geom.size) * s
        fromto = np.array(geom.fromto)
        if np.all(np.isfinite(fromto)):
            geom.fromto = fromto * s
    for site in body.sites:
        if site.name not in keep_sites:
            site.pos = np.array(site.pos) * s
            site.size = np.array(site.size) * s
    body.ipos = np.array(body.ipos) * s
    body.mass = float(body.mass) * s**3
    body.inertia = np.array(body.inertia) * s**5


def scaled_model(bone_scales: np.ndarray, path: str | Path | None = None) -> mujoco.MjModel:
    """The compiled humanoid scaled by `bone_scales` (B,) (see `scaled_spec`)."""
    return scaled_spec(bone_scales, path).compile()


def fitted_model(bone_scales: np.ndarray, body_pos_m: np.ndarray | None = None, site_pos_m: np.ndarray | None = None,
                 path: str | Path | None = None) -> mujoco.MjModel:
    """The compiled `fitted_spec` (the humanoid a retarget.Reference was solved for)."""
    return fitted_spec(bone_scales, body_pos_m, site_pos_m, path).compile()


def fitted_spec(bone_scales: np.ndarray, body_pos_m: np.ndarray | None = None, site_pos_m: np.ndarray | None = None,
                path: str | Path | None = None) -> mujoco.MjSpec:
    """The humanoid spec scaled by `bone_scales`, then with body / site offsets replaced.

    Args:
        bone_scales: (B,) per-bone scales (see `scaled_spec`).
        body_pos_m: (nbody, 3) body offsets in their parents' frames (model.body_pos layout);
            the root body's row is ignored (the free joint places it).
        site_pos_m: (nsite, 3) site offsets in their bodies' frames (model.site_pos layout).
    """
    spec = scaled_spec(bone_scales, path)
    model = spec.compile()
    if body_pos_m is not None:
        body_pos_m = np.asarray(body_pos_m, dtype=np.float64)
        if body_pos_m.shape != (model.nbody, 3):
            raise ConfigError(f"body offsets: expected shape ({model.nbody}, 3), got {body_pos_m.shape}")
        for b in range(2, model.nbody):
            spec.body(model.body(b).name).pos = body_pos_m[b]
    if site_pos_m is not None:
        site_pos_m = np.asarray(site_pos_m, dtype=np.float64)
        if site_pos_m.shape != (model.nsite, 3):
            raise ConfigError(f"site offsets: expected shape ({model.nsite}, 3), got {site_pos_m.shape}")
        for i in range(model.nsite):
            spec.site(model.site(i).name).pos = site_pos_m[i]
    return spec


def interpolate_qpos(model: mujoco.MjModel, qpos: np.ndarray, frame_pos: np.ndarray) -> np.ndarray:
    """(N, nq) poses at fractional frame indices: linear between frames, quaternions renormalised.

    Args:
        model: the humanoid; its free and ball joints say which qpos entries are quaternions.
        qpos: (T, nq) the poses at whole frames.
        frame_pos: (N,) fractional frame indices in [0, T - 1] (frame 2.25 is a quarter of the
            way from frame 2 to frame 3).
    """
    T = qpos.shape[0]
    pos = np.asarray(frame_pos, dtype=np.float64)
    i0 = np.minimum(pos.astype(int), max(T - 2, 0))
    w = (pos - i0)[:, None]
    out = (1 - w) * qpos[i0] + w * qpos[np.minimum(i0 + 1, T - 1)]
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        if kind in (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)):
            a = model.jnt_qposadr[j] + (3 if kind == int(mujoco.mjtJoint.mjJNT_FREE) else 0)
            out[:, a:a + 4] /= np.linalg.norm(out[:, a:a + 4], axis=1, keepdims=True)
    return out


def finite_difference_qvel(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nv) velocities by central differences (one-sided at the ends), via mj_differentiatePos.

    mj_differentiatePos handles the free joint's quaternion (angular velocity in the body frame,
    MuJoCo's convention for qvel).
    """
    T = qpos.shape[0]
    qvel = np.zeros((T, model.nv))
    if T < 2:
        return qvel
    dt = 1.0 / float(fps)
    for t in range(T):
        a, b = max(t - 1, 0), min(t + 1, T - 1)
        mujoco.mj_differentiatePos(model, qvel[t], (b - a) * dt, qpos[a], qpos[b])
    return qvel
