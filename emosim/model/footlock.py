"""Foot locking: a generated clip keeps its feet where they land while they bear weight.

The RNNPB predicts joint positions and four contact channels (heel = Foot
joint and ball = Toe joint of each foot, `emosim.model.encoding`), but nothing
in the network ties a foot in stance to the floor: a generated stance foot
slides (synthetic walks: 6-13 cm/s after retargeting, against 0.5-0.9 cm/s
for their sources) and floats. `lock_feet` turns the predicted channels into
stance flags and then, in this order:

1. the root follows the stance feet: the whole body is shifted each frame by
   the mean horizontal slide of the points in stance, so the body travels as
   far as its planted feet push it instead of gliding over them, but no faster
   than the network's own root walks (`root_speed_cap`);
2. each stance run of each point is locked: its position is the run's mean
   (after step 1, the residual slide is small) at the point's floor height,
   blended in over `blend_s` before touch-down and out over `blend_s` after
   lift-off, leaving and reaching the floor at an angle (`clearance`), leaving it
   no higher than the free motion and reaching it no higher than the free swing's peak;
   a point out of stance never goes below its floor;
3. the pelvis is lowered (smoothly) wherever a leg could not reach its locked
   ankle, as the synthetic generator does (`feet.reach_limited_height`);
4. the legs are solved again by the generator's two-link IK
   (`emosim.data.synth.feet.leg_ik`), the knee bending the way the generated
   knee bends; the foot is a rigid ankle-ball pair, pivoting about a locked
   ball at heel-off. Every bone keeps its length exactly.

A stand whose channels say both feet are down throughout keeps both planted.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.constants import BONES, FOOT_INDICES, JOINT_INDEX
from emosim.contact import drop_short_runs, true_runs
from emosim.data.clip import Clip
from emosim.data.metrics import STANCE_MIN_S
from emosim.data.skeleton import heading_vectors
from emosim.data.synth._maths import soft_lower
from emosim.data.synth.feet import leg_ik, pull_in
from emosim.errors import ConfigError, ShapeError

__all__ = ["FootLockConfig", "stance_flags", "lock_feet", "lock_clip", "swing_overshoot_m"]

_J = JOINT_INDEX
# (hip, knee, ankle, toe) joints and the heel / ball contact channels (FOOT_INDICES order) of each leg
_LEGS = ((("RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe"), (0, 1)),
         (("LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe"), (2, 3)))


@dataclasses.dataclass(frozen=True)
class FootLockConfig:
    """Settings of `lock_feet`.

    Attributes:
        threshold: a contact channel above this is in stance.
        min_stance_s: shorter stance runs are dropped (flicker); the stance labels'
            own minimum (`emosim.data.metrics.STANCE_MIN_S`).
        min_gap_s: shorter gaps between two stance runs of a point are filled (a
            channel dipping under the threshold for a frame is not a step).
        bridge_s: a stretch no longer than this with no point in stance, between two that
            have one, keeps the points of its frame before in stance: a walk has no flight,
            the trailing toe stays down until the leading heel lands. Generated midpoints
            hand over with one or two frames where every channel is under the threshold
            (Bandai seed 0, joy+anger at 30 Hz: 21 % of frames had no point in stance, feet
            on the floor moving 0.5-1 m/s unlocked). A clip does not begin or end in
            flight either: frames before its first stance take that stance's points, frames
            after its last the last's (the same midpoint's first 0.2 s, the transient from
            its borrowed start pose, had both feet on the floor and no channel over the
            threshold: 93 % of its 11 cm/s skate after retargeting). 0 turns all of it off.
        blend_s: the lock is blended in over this before touch-down and out over
            this after lift-off.
        root_follow: shift the body by the stance feet's slide (step 1).
        root_speed_cap: the root follows its stance feet only as far as keeps the body's
            smoothed horizontal speed (box filter `smooth_s`) at most the network's own root
            speed, or this (m/s), whichever is higher; the rest of the feet's slide is left to
            the legs (a lock holds its foot either way). None: the body follows all of it. A
            network whose stance feet slide backwards steps faster than its root channel
            walks, and the followed body took the feet's speed: Case 1 seed 0's sadness+fear
            midpoint walked 1.156 m/s, over both its parents (0.89, 1.131), and failed the
            midpoint check. The floor keeps a stand, whose root barely moves, following its
            feet as before (the 75 stands of seeds 0-4 are the same to 1e-15 m with 0.3 and
            None; with 0 the round trip of seed 1's stands fell to 0.8). Measured on the
            cached networks, None -> 0.3: Case 1 walk midpoints 49/50 -> 50/50 (seeds 0-4),
            round trip unchanged; contact study, lock on: trained-PB walks' root residual at
            most 0.096 -> 0.099 BW (25 of 25 <= 0.1), skate 0.33-0.70 -> 0.35-0.70 cm/s;
            midpoints' skate at most 0.74 -> 1.01 (synthetic) and Bandai seed 2's 3.19 -> 2.95
            (anger+pride, the one over 3); Case 1 seed 0 walks in physics (balance, 4 s): anger
            43.8 -> 34.0 mm root-relative, midpoints 6 -> 7 of 10 complete.
        smooth_s: width of the box filter (applied twice) on the root shift's
            per-frame steps, so the body takes up the stance feet's drift but not
            their frame-to-frame jitter (the legs absorb that). Synthetic walks,
            seed 0, after retargeting, with 0.07 s (and `lower_s` 0.12 s): the
            midpoints' pelvis accelerated 14-17 m/s^2 sideways (1.7 unlocked) and
            their inverse-dynamics root residual was 0.24-0.49 BW; with 0.5 s
            (and `lower_s` 0.5 s) it was 0.03-0.15 BW, trained PBs 0.00-0.11.
        clearance: a point leaving or reaching its lock is at least this times its
            horizontal distance from the lock above its floor (m per m), so it lifts off
            and lands at an angle: a toe released flat would skim the floor while it
            catches up with the generated swing (humanoid toe boxes then slid at 1-4 m/s
            in the frames after lift-off). After lift-off the lift stops at the free point's
            own height: a lock released while the network's point is already ahead of it and
            low (its channel held it down late) would otherwise have a target twice its
            catching-up distance above the floor, and the near-vertical foot of heel-off
            carries the ankle up with it (the demo's joy walk: ankles 27-28 cm for a few
            frames at each lift-off, 21-22 cm at the unlocked swing peak;
            `swing_overshoot_m`). Before touch-down the cone stops at the free point's peak
            of that swing instead (`landing_min_m`): capped at the free point's height of each
            frame there too, the 25 synthetic trained-PB walks' root residual rose to 0.104 BW
            (2 over 0.1) and one Bandai walk's skate to 2.4 cm/s, the retargeted toe boxes
            brushing the floor as the feet came in low.
        reach: fraction of thigh + shank a leg may stretch to before the pelvis
            is lowered.
        lower_s: the pelvis is lowered by a smooth envelope of the reach deficit this
            wide (`emosim.data.synth._maths.soft_lower`); a narrow one bounces the
            whole body (see `smooth_s`).
        swing_reach: a free ankle's target is pulled towards its hip so that the
            hip-ankle distance saturates smoothly below this fraction of thigh +
            shank (`emosim.data.synth.feet.pull_in`), weighted by how free the foot
            is (1 - its lock weight), as the synthetic generator does for its
            airborne feet: near full extension the two-link IK moves the knee by
            centimetres for a millimetre of the ankle (the swing knee of a generated
            walk accelerated 25-32 mm/frame^2 just before landing at reach 0.98,
            5-8 without the lock), and the retargeted pelvis took it as single-frame
            sideways jolts. Synthetic Case 1 trained-PB walks, seeds 0-4, mean root
            residual after retargeting: 0.000-0.109 BW (3 of 25 over 0.1) with 0,
            0.000-0.107 (1) with 0.99 (the generator's own value), 0.000-0.093 (0)
            with 0.95; skate and floating as before (README). 0 turns it off.
        landing_min_m: before touch-down the cone lifts a point no higher than the free point's
            own peak over that swing (at least this over its floor); None leaves the cone whole.
            A foot the network barely lifts between two locks far apart (a shuffle, or a lock,
            the run's mean, well past where the free foot lands) was lifted twice its distance
            from the landing lock: the generated midpoints' heels and toes rose up to 19 cm over
            their free swing for a few frames (synthetic seed 3 joy+sadness: the ball 24 cm
            over a 6-frame gap while its heel stayed down; Bandai seed 0 sadness+fear: a heel
            24 cm whose free swing peaked at 8 cm). With 0 (lock on, cached networks, before ->
            after): swing overshoot max, synthetic seeds 0-4 trained 3.00 -> 1.66 cm, midpoints
            18.96 -> 1.25; Bandai seeds 0 / 1 / 2 midpoints 16.70 / 12.51 / 8.42 -> 2.20 / 1.04 /
            1.24; trained-PB walks' root residual at most 0.094 -> 0.096 BW (25 of 25 <= 0.1),
            midpoints' 0.164 -> 0.149; skate and floating within their bounds as before (Bandai
            seed 2 anger+pride, a swing toe counted as contact, 3.37 -> 3.19 cm/s).
    """

    threshold: float = 0.5
    min_stance_s: float = STANCE_MIN_S
    min_gap_s: float = 0.07
    bridge_s: float = 0.07
    blend_s: float = 0.1
    root_follow: bool = True
    root_speed_cap: float | None = 0.3
    smooth_s: float = 0.5
    clearance: float = 2.0
    reach: float = 0.995
    lower_s: float = 0.5
    swing_reach: float = 0.95
    landing_min_m: float | None = 0.0

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ConfigError(f"foot lock threshold {self.threshold}: expected a value in (0, 1)")
        if not 0.0 < self.reach <= 1.0:
            raise ConfigError(f"foot lock reach {self.reach}: expected a value in (0, 1]")
        if not 0.0 <= self.swing_reach <= 1.0:
            raise ConfigError(f"foot lock swing_reach {self.swing_reach}: expected 0 (off) or a value in (0, 1]")
        if self.landing_min_m is not None and not self.landing_min_m >= 0:
            raise ConfigError(f"foot lock landing_min_m={self.landing_min_m}: expected None (off) or a value >= 0")
        if self.root_speed_cap is not None and not self.root_speed_cap >= 0:
            raise ConfigError(f"foot lock root_speed_cap={self.root_speed_cap}: expected None (off) or a speed >= 0 (m/s)")
        for name in ("min_stance_s", "min_gap_s", "bridge_s", "blend_s", "smooth_s", "lower_s", "clearance"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"foot lock {name}={getattr(self, name)}: expected a value >= 0")


def _frames(seconds: float, fps: float) -> int:
    return int(round(seconds * fps))


def stance_flags(values: np.ndarray, fps: float, config: FootLockConfig = FootLockConfig()) -> np.ndarray:
    """(T, 4) stance flags from contact channels (T, 4): thresholded, short gaps filled, short runs dropped,
    short flights bridged."""
    flags = np.asarray(values) > config.threshold
    gap = _frames(config.min_gap_s, fps)
    if gap > 1:  # a gap is a run of False: fill those shorter than `gap` that lie between two runs
        inner = ~drop_short_runs(~flags, gap)
        edges = np.cumsum(flags, axis=0)
        inside = (edges > 0) & (edges < edges[-1:])  # after the first True and before the last
        flags = flags | (inner & inside)
    flags = drop_short_runs(flags, max(1, _frames(config.min_stance_s, fps)))
    bridge = _frames(config.bridge_s, fps)
    if bridge > 0 and flags.any():
        for s, e in true_runs(~flags.any(axis=1)):
            if s == 0:  # the clip does not begin in flight: the first feet down were down before
                flags[:e] |= flags[e]
            elif e == len(flags):  # ... nor end in it
                flags[s:] |= flags[s - 1]
            elif e - s <= bridge:
                flags[s:e] |= flags[s - 1]
    return flags


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _box2(x: np.ndarray, width: int) -> np.ndarray:
    """Two passes of a centred box filter of `width` frames along axis 0 (edges held)."""
    half = width // 2
    if half < 1:
        return x
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    for _ in range(2):
        pad = np.pad(x, ((half, half),) + ((0, 0),) * (x.ndim - 1), mode="edge")
        x = np.apply_along_axis(lambda c: np.convolve(c, kernel, mode="valid"), 0, pad)
    return x


def _root_follow(pos: np.ndarray, flags: np.ndarray, smooth: int, speed_cap: float | None = None) -> np.ndarray:
    """Shift the body by minus the mean horizontal slide of the points in stance at both ends of each step
    (with `speed_cap`, only as far as keeps the body's smoothed speed at most the network's own or
    `speed_cap` m/s per frame's worth, whichever is higher)."""
    pts = pos[:, list(FOOT_INDICES), :2]
    step = np.diff(pts, axis=0)  # (T-1, 4, 2)
    w = (flags[1:] & flags[:-1]).astype(np.float64)
    n = w.sum(axis=1, keepdims=True)
    slide = (w[..., None] * step).sum(axis=1) / np.maximum(n, 1.0)
    follow = -_box2(slide, smooth)
    if speed_cap is not None:
        own = _box2(np.diff(pos[:, _J["Pelvis"], :2], axis=0), smooth)
        body = own + follow
        speed, limit = np.linalg.norm(body, axis=1), np.maximum(np.linalg.norm(own, axis=1), speed_cap)
        follow = body * np.minimum(1.0, limit / np.maximum(speed, 1e-12))[:, None] - own
    shift = np.concatenate([np.zeros((1, 2)), np.cumsum(follow, axis=0)])
    out = pos.copy()
    out[:, :, :2] += shift[:, None, :]
    return out


def _locks(points: np.ndarray, flags: np.ndarray, floor: np.ndarray) -> list[tuple[list[tuple[int, int]], np.ndarray]]:
    """Per point, its stance runs and where each is locked: the run's mean position, at the point's floor."""
    out = []
    for p in range(points.shape[1]):
        runs = true_runs(flags[:, p])
        locks = np.array([[*points[s:e, p, :2].mean(axis=0), floor[p]] for s, e in runs]).reshape(-1, 3)
        out.append((runs, locks))
    return out


def _rigid_feet(locks: list, foot_m: tuple[float, float]) -> None:
    """Move each ball lock to a foot's length from the heel lock its run overlaps most (in place).

    While heel and ball are both locked the rigid foot must span them exactly, or
    one of the two would slide.
    """
    for (heel, ball), foot in zip(((0, 1), (2, 3)), foot_m):
        h_runs, h_locks = locks[heel]
        b_runs, b_locks = locks[ball]
        for i, (s, e) in enumerate(b_runs):
            overlap = [max(0, min(e, he) - max(s, hs)) for hs, he in h_runs]
            if not overlap or max(overlap) == 0:
                continue
            h = h_locks[int(np.argmax(overlap))]
            dz = b_locks[i, 2] - h[2]
            flat = np.sqrt(max(foot ** 2 - dz ** 2, 0.0))
            d = b_locks[i, :2] - h[:2]
            b_locks[i, :2] = h[:2] + flat * d / max(float(np.linalg.norm(d)), 1e-12)


def _targets(points: np.ndarray, locks: list, floor: np.ndarray, blend: int, clearance: float,
             landing_min: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Targets (T, 4, 3) and lock weights (T, 4): the locks inside their runs, blended over `blend` frames outside.

    Near a lock, a point is at least `clearance` times its horizontal distance from the
    lock above its floor: after lift-off no higher than the free point, before touch-down
    (unless `landing_min` is None) no higher than the free point's peak over that swing or
    `landing_min` over its floor, whichever is higher.
    """
    T = points.shape[0]
    free = points.copy()
    free[..., 2] = np.maximum(free[..., 2], floor)  # out of stance, never below the floor
    target = free.copy()
    weight = np.zeros((T, points.shape[1]))
    t = np.arange(T)
    ramp = (lambda d: _smoothstep(1.0 - d / (blend + 1.0))) if blend > 0 else (lambda d: (d <= 0).astype(float))
    for p, (runs, lock) in enumerate(locks):
        if not runs:
            continue
        starts = np.array([s for s, _ in runs])
        ends = np.array([e for _, e in runs])
        # the run before and after each frame (a frame inside a run is its own "before")
        before = np.searchsorted(starts, t, side="right") - 1
        after = before + 1
        has_b, has_a = before >= 0, after < len(runs)
        dist_b = t - (ends[np.clip(before, 0, None)] - 1)  # <= 0 inside the run
        dist_a = starts[np.clip(after, None, len(runs) - 1)] - t
        w_b = np.where(has_b, np.where(dist_b <= 0, 1.0, ramp(np.maximum(dist_b, 0).astype(float))), 0.0)
        w_a = np.where(has_a, ramp(np.maximum(dist_a, 0).astype(float)), 0.0)
        total = w_b + w_a
        scale = np.where(total > 1.0, 1.0 / np.maximum(total, 1e-12), 1.0)
        w_b, w_a = w_b * scale, w_a * scale
        lb = lock[np.clip(before, 0, None)]
        la = lock[np.clip(after, None, len(runs) - 1)]
        target[:, p] = free[:, p] + w_b[:, None] * (lb - free[:, p]) + w_a[:, None] * (la - free[:, p])
        weight[:, p] = w_b + w_a
        if clearance > 0:  # leave and reach the floor at an angle, not skimming it
            near = np.where((w_b >= w_a)[:, None], lb, la)
            away = np.linalg.norm(target[:, p, :2] - near[:, :2], axis=-1)
            # ... but after lift-off never above the free point: the cone is met by the generated path,
            # not left above it; before touch-down the foot lands at an angle, but no higher than it swings
            cap = np.where(w_b >= w_a, free[:, p, 2], np.inf)
            if landing_min is not None:  # the free point's own peak over the swing that ends at run a
                peak = np.full(T, np.inf)
                for a in range(len(runs)):
                    s0 = ends[a - 1] if a > 0 else 0
                    if starts[a] > s0:
                        peak[s0:starts[a]] = free[s0:starts[a], p, 2].max()
                peak = np.maximum(peak, floor[p] + landing_min)
                cap = np.where(w_b >= w_a, cap, peak)
            lifted = np.maximum(target[:, p, 2], np.minimum(floor[p] + clearance * away, cap))
            target[:, p, 2] = np.where(weight[:, p] > 0, lifted, target[:, p, 2])
    return target, weight


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _bone_length(lengths_m: np.ndarray, parent: str, child: str) -> float:
    return float(lengths_m[BONES.index((_J[parent], _J[child]))])


def lock_feet(positions: np.ndarray, contact_values: np.ndarray, fps: float, bone_lengths_m: np.ndarray,
              floor_m: np.ndarray, config: FootLockConfig = FootLockConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Lock the feet of a 26-joint motion (T, 26, 3) to its contact channels (T, 4); see the module docstring.

    Args:
        positions: joint positions, metres, Z up, with the legs' bones at `bone_lengths_m`.
        contact_values: the network's contact channels in label units (> threshold: stance),
            RightFoot, RightToe, LeftFoot, LeftToe.
        fps: frame rate.
        bone_lengths_m: (25,) bone lengths in `BONES` order (thigh, shank and foot are used).
        floor_m: (4,) height of each contact point when it stands on the floor.
        config: settings.
    Returns:
        (positions (T, 26, 3), stance flags (T, 4) bool).
    """
    pos = np.array(positions, dtype=np.float64)
    values = np.asarray(contact_values, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (len(_J), 3):
        raise ShapeError("positions to lock", "(T, 26, 3)", pos.shape)
    if values.shape != (pos.shape[0], len(FOOT_INDICES)):
        raise ShapeError("contact values", f"({pos.shape[0]}, {len(FOOT_INDICES)})", values.shape)
    floor = np.asarray(floor_m, dtype=np.float64).reshape(len(FOOT_INDICES))
    flags = stance_flags(values, fps, config)
    if config.root_follow and pos.shape[0] > 1:
        cap = None if config.root_speed_cap is None else config.root_speed_cap / fps
        pos = _root_follow(pos, flags, _frames(config.smooth_s, fps), cap)
    feet = pos[:, list(FOOT_INDICES)]
    locks = _locks(feet, flags, floor)
    _rigid_feet(locks, tuple(_bone_length(bone_lengths_m, n[2], n[3]) for n, _ in _LEGS))
    target, weight = _targets(feet, locks, floor, _frames(config.blend_s, fps), config.clearance, config.landing_min_m)

    legs = []
    for names, (heel, ball) in _LEGS:
        hip, knee, ankle, toe = (_J[n] for n in names)
        thigh = _bone_length(bone_lengths_m, names[0], names[1])
        shank = _bone_length(bone_lengths_m, names[1], names[2])
        foot = _bone_length(bone_lengths_m, names[2], names[3])
        direction = _unit(pos[:, toe] - pos[:, ankle])
        a_free = pos[:, ankle].copy()
        a_free[:, 2] = np.maximum(a_free[:, 2], floor[heel])
        # a locked ball with a free heel is the pivot of heel-off: the ankle hangs off it
        a_pivot = target[:, ball] - foot * direction
        bh, bt = weight[:, heel:heel + 1], weight[:, ball:ball + 1]
        a_des = bh * target[:, heel] + (1.0 - bh) * (bt * a_pivot + (1.0 - bt) * a_free)
        a_des[:, 2] = np.maximum(a_des[:, 2], floor[heel])
        # the ankle a foot's length from the ball's target, as far as the ball is locked: else the
        # rigid foot would drag a planted ball along while the heel blends in or out
        t_free = pos[:, toe].copy()
        t_free[:, 2] = np.maximum(t_free[:, 2], floor[ball])
        t_des = bt * target[:, ball] + (1.0 - bt) * t_free
        # (by bt (1 - bh) / (1 - bh bt): all of it at heel-off, none while a locked heel waits for the ball)
        pull = bt * (1.0 - bh) / np.maximum(1.0 - bh * bt, 1e-9)
        pull = np.where((bh > 1.0 - 1e-9) & (bt > 1.0 - 1e-9), 1.0, pull)
        a_des = a_des + pull * (t_des + foot * _unit(a_des - t_des) - a_des)
        # an ankle that came out under its floor goes up along that sphere (the ball stays a foot away)
        low = a_des[:, 2] < floor[heel]
        if low.any():
            dz = floor[heel] - t_des[low, 2]
            flat = np.sqrt(np.maximum(foot ** 2 - dz ** 2, 0.0))
            away = a_des[low, :2] - t_des[low, :2]
            a_des[low, :2] = t_des[low, :2] + flat[:, None] * _unit(away)
            a_des[low, 2] = floor[heel]
        free = 1.0 - np.maximum(bh, bt)
        legs.append((hip, knee, ankle, toe, thigh, shank, foot, a_des, t_des, ball, free))

    # lower the pelvis where a leg cannot reach its ankle (the whole body above the feet moves down)
    deficit = np.zeros(pos.shape[0])
    for hip, _, _, _, thigh, shank, _, a_des, _, _, _ in legs:
        reach = config.reach * (thigh + shank)
        dxy2 = ((a_des[:, :2] - pos[:, hip, :2]) ** 2).sum(-1)
        z_max = a_des[:, 2] + np.sqrt(np.maximum(reach ** 2 - dxy2, 0.0))
        deficit = np.maximum(deficit, pos[:, hip, 2] - z_max)
    lower = soft_lower(np.maximum(deficit, 0.0), _frames(config.lower_s, fps) | 1)
    pos[:, :, 2] -= lower[:, None]

    fwd2 = heading_vectors(pos)
    heading = np.concatenate([fwd2, np.zeros((len(fwd2), 1))], axis=1)
    for hip, knee, ankle, toe, thigh, shank, foot, a_des, t_des, ball, free in legs:
        if config.swing_reach > 0:  # a free leg never stretches straight (locked ankles are left where they are)
            a_des = a_des + free * (pull_in(pos[:, hip], a_des, config.swing_reach * (thigh + shank)) - a_des)
        # bend the knee the way the generated knee bends (a small forward part keeps a straight leg defined)
        pole = pos[:, knee] - 0.5 * (pos[:, hip] + pos[:, ankle]) + 0.05 * heading
        k, a = leg_ik(pos[:, hip], a_des, _unit(pole), thigh, shank)
        t_floor = floor[ball]
        t = a + foot * _unit(t_des - a)
        low = t[:, 2] < t_floor  # keep the ball above its floor, the foot's length unchanged
        if low.any():
            dz = t_floor - a[low, 2]
            flat = np.sqrt(np.maximum(foot ** 2 - dz ** 2, 0.0))
            horiz = _unit(np.concatenate([(t_des - a)[low, :2], np.zeros((int(low.sum()), 1))], axis=1))
            t[low] = a[low] + flat[:, None] * horiz
            t[low, 2] = a[low, 2] + np.clip(dz, -foot, foot)
        pos[:, knee], pos[:, ankle], pos[:, toe] = k, a, t
    return pos, flags


def lock_clip(clip: Clip, contact_values: np.ndarray, bone_lengths_m: np.ndarray, floor_m: np.ndarray,
              config: FootLockConfig = FootLockConfig()) -> Clip:
    """`lock_feet` on a 26-joint clip; the result carries the stance flags as its `contacts`."""
    pos, flags = lock_feet(clip.positions, contact_values, clip.fps, bone_lengths_m, floor_m, config)
    return clip.replace(positions=pos, contacts=flags)


def swing_overshoot_m(locked: np.ndarray, free: np.ndarray, flags: np.ndarray, floor_m: np.ndarray | None = None) -> float:
    """How far a locked foot rises above the network's own swing: the largest, over the four contact points
    and each of their swings (runs out of stance, `flags` (T, 4) the lock's stance, with stance on both
    sides), of the point's highest locked position minus its highest free one in that swing (m; 0 without
    a swing). A run cut by the clip's start or end is left out: its peak is not in the clip, and one that
    ends the clip mid heel-off compares a heel pivoting up about a locked ball with a free foot whose ball
    is under the floor (synthetic seed 1, sadness+pride: 7 cm "over" that way).

    Args:
        locked, free: (T, 26, 3) the same motion locked (`lock_feet`) and not (its free joints).
        flags: (T, 4) the lock's stance flags.
        floor_m: (4,) the points' floors, if given: a free point under its floor counts as at it (the lock's
            own rule; lifting a foot out of the floor is no overshoot).
    Returns:
        metres; negative where every locked swing stays under its free one. A lift-off that flicks the foot
        up (the locked ankle 5-6 cm over its unlocked swing peak for a few frames) shows here and in no
        skate, floating or residual figure.
    """
    z = np.asarray(free)[:, list(FOOT_INDICES), 2]
    if floor_m is not None:
        z = np.maximum(z, np.asarray(floor_m, dtype=np.float64).reshape(1, len(FOOT_INDICES)))
    worst = None
    for p, j in enumerate(FOOT_INDICES):
        for s, e in true_runs(~np.asarray(flags)[:, p]):
            if s == 0 or e == len(z):
                continue
            over = float(locked[s:e, j, 2].max() - z[s:e, p].max())
            worst = over if worst is None else max(worst, over)
    return 0.0 if worst is None else worst
