"""Feet and legs: footstep planning, the rolling rigid foot, two-link leg IK, pelvis height vs reach."""

from __future__ import annotations

import dataclasses

import numpy as np

from emosim.data.synth._maths import minjerk, soft_lower
from emosim.data.synth.body_spec import BodySpec
from emosim.data.synth.emotion_style import EmotionStyle
from emosim.geometry import axis_rotation, normalize, rotate

__all__ = ["Feet", "GRID_FPS", "foot_vectors", "leg_ik", "pull_in", "reach_limited_height", "walk_feet"]


@dataclasses.dataclass(frozen=True)
class Feet:
    """Planned foot points per side (right, left): ankle (T, 3), toe (T, 3), foot yaw (T,).

    `airborne` (T,) in [0, 1] is nonzero while the foot travels in the air: there
    the ankle may be pulled towards the hip (by this weight) if the leg is nearly
    straight, so a swinging leg flexes rather than over-reaching.
    """

    ankle: tuple[np.ndarray, np.ndarray]
    toe: tuple[np.ndarray, np.ndarray]
    yaw: tuple[np.ndarray, np.ndarray]
    airborne: tuple[np.ndarray, np.ndarray]


def foot_vectors(body: BodySpec, yaw: np.ndarray, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ankle->toe and ankle->heel vectors (T, 3) for a foot at `yaw`, `pitch` (+ = heel up)."""
    r = axis_rotation(2, yaw) @ axis_rotation(1, pitch)
    toe = rotate(r, (body.foot_m, 0.0, -body.ankle_height_m))
    heel = rotate(r, (-body.heel_m, 0.0, -body.ankle_height_m))
    return toe, heel


def leg_ik(hip: np.ndarray, ankle: np.ndarray, forward: np.ndarray, thigh: float, shank: float,
            ) -> tuple[np.ndarray, np.ndarray]:
    """Two-link IK: knee (T, 3) and the reached ankle (T, 3), the knee bending towards `forward`."""
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / np.maximum(d, 1e-9)
    d_c = np.clip(d, abs(thigh - shank) + 1e-6, (thigh + shank) * (1.0 - 1e-9))
    a = (thigh ** 2 - shank ** 2 + d_c ** 2) / (2.0 * d_c)
    h = np.sqrt(np.maximum(thigh ** 2 - a ** 2, 0.0))
    n = forward - (forward * u).sum(-1, keepdims=True) * u
    n = normalize(n)
    knee = hip + a * u + h * n
    ankle_reached = knee + shank * normalize(ankle - knee)
    return knee, ankle_reached


def pull_in(hip: np.ndarray, ankle: np.ndarray, reach: float, knee_from: float = 0.92) -> np.ndarray:
    """Ankle targets (T, 3) moved towards the hip so the distance saturates smoothly below `reach`."""
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    d0 = knee_from * reach
    soft = d0 + (reach - d0) * np.tanh(np.maximum(d - d0, 0.0) / (reach - d0))
    return hip + d_vec * (np.where(d > d0, soft, d) / np.maximum(d, 1e-9))


def reach_limited_height(body: BodySpec, hip_xy_offsets: list[np.ndarray], pelvis_xy: np.ndarray,
                          pelvis_z: np.ndarray, feet: Feet, t: np.ndarray, n_out: int,
                          max_ratio: float = 0.995) -> np.ndarray:
    """Lower the pelvis height (T,) smoothly wherever a leg could not reach its ankle.

    The first `n_out` entries of `t` are the output frames, the rest a fixed
    `GRID_FPS` grid over the same span: the lowering is worked out on the grid
    and interpolated, so it does not depend on the output frame rate.
    """
    reach = max_ratio * body.leg_m
    deficit = np.zeros_like(pelvis_z)
    for off, ankle in zip(hip_xy_offsets, feet.ankle):
        hip_xy = pelvis_xy + off[:, :2]
        dxy2 = ((ankle[:, :2] - hip_xy) ** 2).sum(-1)
        z_max = ankle[:, 2] + np.sqrt(np.maximum(reach ** 2 - dxy2, 0.0)) - off[:, 2]
        deficit = np.maximum(deficit, pelvis_z - z_max)
    deficit = np.maximum(deficit, 0.0)
    grid = soft_lower(deficit[n_out:], int(round(0.12 * GRID_FPS)) | 1)
    out = np.maximum(np.interp(t[:n_out], t[n_out:], grid), deficit[:n_out])
    return pelvis_z - np.concatenate([out, grid])


GRID_FPS = 240.0  # the fixed time grid the pelvis lowering is worked out on (see reach_limited_height)


_LIFT, _PLACE = 0.10, 0.12  # fractions of the swing spent lifting / setting down the foot
_TRAVEL_FROM = 0.6  # the foot starts to travel this far into the lift (1: once the toe is up)
_FOOT_BACK = 0.075  # flat ankle behind the mid-stance hip, fraction of the stride
_LIFT_M, _LIFT_PITCH = 0.03, np.radians(10.0)  # toe rise and foot pitch change while lifting
_PLACE_M = 0.028  # height the ankle drops while the foot is set down
# The foot flattens in the air while it is set down and touches almost flat: rolling over
# the heel on the floor would slide the ankle (the heel is not a joint we can pin)
_CONTACT_DEG = 1.0


def walk_feet(body: BodySpec, style: EmotionStyle, phase: np.ndarray, stride_m: float, width_m: float,
               duty: float, step_jitter: np.ndarray, n0: int, toe_out: float) -> Feet:
    """Footsteps and foot trajectories for both feet from the gait phase (T,) in cycles."""
    ankles, toes, yaws, airborne = [], [], [], []
    hs = -np.radians(_CONTACT_DEG)  # toe-up angle at first contact
    toe_up = -np.radians(style.heel_strike_deg)  # toe-up angle late in the swing
    to = np.radians(style.toe_off_deg)
    load_end, heel_off = 0.09, 0.20  # fractions of the cycle: loading response, heel rise before toe-off
    for side, offset, sign in ((0, 0.0, -1.0), (1, 0.5, 1.0)):
        fp = phase - offset
        n = np.floor(fp).astype(int)
        u = fp - n

        def step(k: np.ndarray):
            """Flat-foot ankle (T, 3) and yaw of footstep k."""
            j = step_jitter[side, k - n0]
            # the flat foot sits a little behind the hip at mid-stance, which balances the
            # reach of the leading leg at heel strike against the trailing leg at toe-off
            x = stride_m * (k + offset + duty / 2.0 - _FOOT_BACK) + j[:, 0]
            y = sign * (width_m / 2.0 + j[:, 1])
            yaw = sign * toe_out + j[:, 2]  # toes turned out
            return np.stack([x, y, np.full_like(x, body.ankle_height_m)], axis=-1), yaw

        a_n, yaw_n = step(n)
        a_next, yaw_next = step(n + 1)
        zero = np.zeros_like(u)
        toe_flat, heel_flat = foot_vectors(body, yaw_n, zero)
        toe_n, heel_n = a_n + toe_flat, a_n + heel_flat
        _, heel_flat_next = foot_vectors(body, yaw_next, zero)
        heel_next = a_next + heel_flat_next

        # loading response: rotate about the heel from toe-up to flat
        s_load = np.clip(u / load_end, 0.0, 1.0)
        pitch_load = hs * (1.0 - minjerk(s_load))
        _, heel_vec = foot_vectors(body, yaw_n, pitch_load)
        ankle_load = heel_n - heel_vec
        # heel-off: rotate about the ball of the foot
        s_ho = np.clip((u - (duty - heel_off)) / heel_off, 0.0, 1.0)
        pitch_ho = to * s_ho ** 2
        toe_vec, _ = foot_vectors(body, yaw_n, pitch_ho)
        ankle_ho = toe_n - toe_vec
        # swing, in three parts: the toe lifts (the heel still rising), the foot travels to
        # above its next footstep, and it is set down straight; so the points near the
        # floor (the toe at lift-off, the ankle at landing) barely slide
        s = np.clip((u - duty) / (1.0 - duty), 0.0, 1.0)
        s_lift = np.clip(s / _LIFT, 0.0, 1.0)
        # the pitch keeps the angular velocity it had at toe-off (cubic Hermite), so the
        # ankle does not jerk when the ball leaves the floor
        rate = float(np.clip(2.0 * to * (1.0 - duty) * _LIFT / (heel_off * _LIFT_PITCH), 0.0, 3.0))
        pitch_lift = to + _LIFT_PITCH * (rate * s_lift + (3.0 - 2.0 * rate) * s_lift ** 2 + (rate - 2.0) * s_lift ** 3)
        toe_vec, _ = foot_vectors(body, yaw_n, pitch_lift)
        toe_lift = toe_n.copy()
        toe_lift[:, 2] += _LIFT_M * body.height_m / 1.75 * minjerk(s_lift)
        ankle_lift = toe_lift - toe_vec
        toe_vec0, _ = foot_vectors(body, yaw_n, np.full_like(u, to + _LIFT_PITCH))
        a0 = toe_n - toe_vec0
        a0[:, 2] += _LIFT_M * body.height_m / 1.75
        _, heel_vec1 = foot_vectors(body, yaw_next, np.full_like(u, hs))
        a1 = heel_next - heel_vec1
        in_lift = s < _LIFT
        # travel: horizontally from half-way through the lift, so the foot never stops
        # between lift-off and travel (the min-jerk start moves the toe well under a
        # millimetre while it is still near the floor); vertically once lifted
        s_h = np.clip((s - _TRAVEL_FROM * _LIFT) / (1.0 - _PLACE - _TRAVEL_FROM * _LIFT), 0.0, 1.0)
        m = minjerk(s_h)
        s_tr = np.clip((s - _LIFT) / (1.0 - _LIFT - _PLACE), 0.0, 1.0)
        place_m = _PLACE_M * body.height_m / 1.75
        ankle_sw = np.where(in_lift[:, None], ankle_lift, a0)
        ankle_sw[:, :2] += (a1 - a0)[:, :2] * m[:, None]
        ankle_sw[:, 2] += ((a1[:, 2] + place_m - a0[:, 2]) * minjerk(s_tr)
                           + style.clearance_m * np.sin(np.pi * s_tr) ** 2)  # sin^2: starts and ends at rest
        # set down: straight down onto the heel, the last `place_m`
        s_pl = np.clip((s - (1.0 - _PLACE)) / _PLACE, 0.0, 1.0)
        ankle_sw[:, 2] -= place_m * minjerk(s_pl)
        pitch_tr = ((to + _LIFT_PITCH) + (toe_up - to - _LIFT_PITCH) * minjerk(s_tr / 0.6)
                    + (hs - toe_up) * minjerk(s_pl))
        pitch_sw = np.where(in_lift, pitch_lift, pitch_tr)
        yaw_sw = yaw_n + (yaw_next - yaw_n) * m

        in_load = u < load_end
        in_ho = (u >= duty - heel_off) & (u < duty)
        in_sw = u >= duty
        ankle = np.where(in_load[:, None], ankle_load, a_n)
        ankle = np.where(in_ho[:, None], ankle_ho, ankle)
        ankle = np.where(in_sw[:, None], ankle_sw, ankle)
        pitch = np.where(in_load, pitch_load, zero)
        pitch = np.where(in_ho, pitch_ho, pitch)
        pitch = np.where(in_sw, pitch_sw, pitch)
        yaw = np.where(in_sw, yaw_sw, yaw_n)
        toe_vec, heel_vec = foot_vectors(body, yaw, pitch)
        # a swinging foot never dips below the floor: lift it by any deficit
        lift = np.maximum(0.0, -np.minimum(ankle[:, 2] + toe_vec[:, 2], ankle[:, 2] + heel_vec[:, 2]))
        ankle[:, 2] += np.where(in_sw, lift, 0.0)
        toe = ankle + toe_vec
        ankles.append(ankle)
        toes.append(toe)
        yaws.append(yaw)
        # how free the leg is to flex towards the foot: 0 at lift-off and set-down, 1 mid-travel
        airborne.append(np.where(in_sw & ~in_lift & (s < 1.0 - _PLACE), np.sin(np.pi * s_tr) ** 2, 0.0))
    return Feet(tuple(ankles), tuple(toes), tuple(yaws), tuple(airborne))
