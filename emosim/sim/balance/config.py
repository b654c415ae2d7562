"""`BalanceConfig`: every gain, weight and threshold of the balance controller, typed and frozen."""

from __future__ import annotations

import dataclasses
import difflib
import math
from typing import Any, Sequence

from emosim.errors import ConfigError

__all__ = ["BalanceConfig", "PASSIVE_DAMPING", "control_substeps", "parse_balance_settings"]

#: Passive joint damping (N m s/rad) of the motor-driven model variant, per joint group (the
#: joint classes of assets/humanoid.xml). The stock model's damping (20-150 N m s/rad on the
#: legs and trunk) is the derivative gain of its position servos; with torques from the
#: controller it would cost 600-1200 N m at the knee and ankle of a 1.5 m/s swing, beyond the
#: actuators' 300-400 N m, so the motor variant keeps only a small passive part.
PASSIVE_DAMPING: dict[str, float] = {
    "spine": 5.0, "neck": 1.0, "clavicle": 1.0, "shoulder": 1.0, "elbow": 0.5,
    "wrist": 0.2, "hip": 5.0, "knee": 5.0, "ankle": 2.0, "toe": 0.5,
}


@dataclasses.dataclass(frozen=True)
class BalanceConfig:
    """The inverse-dynamics balance controller's settings.

    Desired accelerations are reference acceleration + kp * error + kd * velocity error;
    each task's squared residual is weighted (accelerations in m/s^2 or rad/s^2).

    Attributes:
        control_hz: QP solves per second (torques are held between solves); the physics rate divided
            by a whole number (500, 250, ... Hz with the humanoid's 2 ms step; `control_substeps`).
        cutoff_hz: low-pass cut-off (2nd-order Butterworth, zero phase) of the reference before
            it is differentiated: retargeted mocap carries frame-to-frame jitter whose second
            differences reach hundreds of rad/s^2.
        resample_hz: references slower than this are first resampled to it by cubic splines.
        joint_kp, joint_kd, w_joint: posture task on the 40 hinges.
        orient_kp, orient_kd, w_orient: pelvis and thorax orientation in the world frame.
        com_kp, com_kd, w_com: centre-of-mass acceleration, reached through the contact forces.
        com_max_feedback: the centre-of-mass feedback's horizontal part is capped at this (m/s^2).
        dcm_gain: 0 (off) or the rate (1/s) at which the divergent component of motion (capture
            point) error decays: the horizontal centre-of-mass acceleration then comes from a
            centre of pressure p_ref + (1 + dcm_gain / w) (xi - xi_ref), moved, where it is
            outside the hull of the contact points, onto the hull and dcm_margin_m inward,
            instead of com_kp / com_kd feedback, so it never asks for more than the feet can
            give (ComTask.dcm_horizontal). Measured on the 28 Bandai walks: 10 complete within
            the bounds with dcm_gain 10 (17 with it off); the global error grows (60-500 mm).
        com_clip_cop: keep the com_kp / com_kd acceleration, but where its inverted-pendulum
            centre of pressure c - a / w^2 lies outside the support, use the one clipped into it
            (dcm_margin_m inside): the PD gains where the feet can give them, no more elsewhere.
            Measured: the centre of mass then drifts off the reference (global MPJPE 76-124 mm on
            the Bandai walks that complete), so it is off.
        angmom_gain, w_angmom: the contact forces' moment about the centre of mass asks
            dL/dt = angmom_gain * (L_ref - L) (per unit mass).
        com_follows_feet: the centre-of-mass target moves by this fraction of the mean offset of
            the feet on the floor from their reference footprints (low-passed, com_follow_tau_s):
            the support is where the feet landed, not where the reference put them.
        com_plan: track a re-planned centre of mass whose zero-moment point stays inside the
            scheduled support shrunk by `com_margin_m` (emosim.sim.balance.complan) instead of
            the reference's own, which may ask for a centre of pressure at the sole's edge.
        com_plan_angmom: the plan's zero-moment point includes the reference's own rate of
            angular momentum about its centre of mass, (-Ldot_y, Ldot_x) / (m (g + zdd)), not only the
            cart-table part; off, the plan reads the reference as a point mass. On four Bandai walks
            (left sad, back happy, back tired, forwards normal) that part of the ZMP is 2-10 cm on
            average per axis and up to 39 cm: more than the 2 cm margin.
            Measured on the 28 Bandai walks, controller alone: 20 within the bounds (17 off): left
            tired, right sad and forwards proud complete; none is lost. Alone, without the plan's
            slack fallback (complan's w_slack), left happy's first window had no feasible path,
            kept the reference's own centre of mass and fell: 19. The 36 synthetic clips: 36 either way.
        swing_kp, swing_kd, w_swing: swing foot position and orientation.
        w_stance_orient: stance foot orientation (kept flat when the reference foot is flat;
            rolls with it at heel and toe off).
        w_landing: corners of a landed foot that the reference has down but that do not touch
            yet, pulled onto the floor (swing gains).
        contact_kd, w_contact: stance contact points held still (their velocity damped).
        w_force, w_torque, w_qdd: regularisation of pyramid coefficients (N), torques (N m),
            accelerations.
        mu: friction coefficient of the pyramids (the floor's is 1.0; less leaves a margin).
        touch_m: a corner of a stance box lower than this over the floor carries force.
        stance_height_m, stance_speed_mps: besides the reference's stance flags, a box is
            scheduled down when its lowest reference corner is within stance_height_m of the
            floor and its foot moves slower than stance_speed_mps (mocap stance detection
            misses the first frames of a heel strike).
        stance_gap_s: a box let go for less than this between two stances keeps its stance (on the
            corners it had down) through the gap (0: off): mocap heels that rise a few mm mid-stance
            leave the body on one toe box for 0.05-0.14 s (back happy, five times). Measured (0.15 s):
            back happy still falls (at 70 of 215 frames, against 69), left sad too (its one 0.03 s
            gap comes after its fall); no other Bandai walk has a stance gap under 0.25 s, so their
            schedules are unchanged: 17 of 28 as with it off.
        release_height_m: ... and a corner carries force only while the reference holds it lower
            than this (the heel corners of a foot rolling onto its toes are released, or holding
            them down fights the roll); bridge_flight: a frame where no box would be in stance
            while a corner of the reference is still on the floor keeps those boxes in stance
            (off: on the 28 Bandai walks it completes as many, 17, but not the same ones);
            release_lead_s: so much ahead of the reference (the
            corner unloads before it has to lift).
        phase_gain: reference phase adaptation (0: off): while the body's centre of mass leads
            the reference's by lead seconds along the reference's path, the reference clock runs
            1 + phase_gain * lead times as fast, at most 1 + phase_max_rate; while it lags (lead
            < 0) it runs slower only with phase_slow_rate > 0, down to 1 - phase_slow_rate. The
            clock stays within phase_max_lead_s of simulation time, ahead or behind (below
            phase_min_speed_mps of reference speed the lead is not measured). Past the
            reference's end the last pose is held at rest.
            How a warped rollout is judged: frame k is recorded when the clock reaches the
            reference's frame k, so the rollout covers the whole reference (it takes up to
            phase_max_lead_s more or less simulation time), and its errors, tracking rule and
            stop reason are judged at the tracked reference time; Rollout.sim_time_s keeps each
            frame's simulation time, and the error against the reference at simulation time
            (Rollout.error_sim_time_mm), the clock's lag, lead and mean rate are reported beside
            it (emosim.evaluate.report.clock_summary, `emosim track --json`).
            Measured on the 28 Bandai walks (17 within the bounds with the clock off; "at sim
            time": also within the error bounds against the reference at simulation time):
            gain 2, faster only (last stop, judged at simulation time): 15 (forwards proud completes
            at 41 mm root-relative; back angry and back not-confident fall); gain 2,
            phase_slow_rate 0.3 and phase_max_rate 0.3: 17 (16 at sim time; forwards happy
            completes, lag up to 0.125 s, 33.5 / 20.2 mm, but
            151 / 67 mm at simulation time; back angry falls at 239 of 256 frames, its clock at
            the 0.3 s lead cap); gain 2, slower only (phase_max_rate 0, phase_slow_rate 0.3): 16
            (forwards happy completes; left happy and left not-confident fall); gain 2,
            phase_slow_rate 0.3, phase_max_rate 0.3, phase_max_lead_s 0.15: 18, none lost
            (forwards happy completes at 20.2 mm root-relative, its clock up to 0.125 s behind),
            but only 16 within the error bounds at simulation time (back angry 52.9 mm and
            forwards happy 67.1 mm root-relative there), and on the 36 synthetic clips 36 at the
            tracked time but 19 at simulation time (the walks' clocks drift to the 0.15 s cap:
            see phase_return_rate); the same with phase_return_rate 1.0: 17, 17 at simulation
            time (forwards happy completes, left not-confident falls at 155 of 242 frames); with
            0.5: 16, 16 (left happy and left not-confident fall); with 0.3: 17, 15 at simulation
            time (left happy loses tracking). So the clock stays off:
            its one gain holds only when the errors are taken after the time warp.
        phase_slow_rate: how much slower than real time the clock may run (0: never slower; < 1).
        phase_return_rate: the clock's rate is lowered by this (1/s) times its lead over simulation
            time (raised while it lags), so a warp follows a disturbance and then returns instead of
            integrating a small lasting lead: without it the 10 s synthetic walks run the clock
            steadily ahead (the body walks ~2 % faster than its reference) to the 0.15 s cap, where
            they are 90-208 mm off the reference at simulation time (17 of 18 walks outside the
            bounds there) though 16-38 mm off at the tracked time. With 1.0 the synthetic neutral
            and anger s1 walks lead by at most 0.04 s (55 / 75 mm at simulation time).
        phase_wait_landing: while a foot the schedule has down does not touch yet (a late landing),
            the clock runs at its slowest rate, 1 - phase_slow_rate (which must be > 0), so the
            reference waits for the foot. Measured (phase_slow_rate 0.3, no phase_gain): 15 of 28
            Bandai walks within the bounds (13 at sim time): left tired completes; back
            not-confident, right not-confident and forwards tired fall.
        late_depth_m: a foot the schedule has down that does not touch yet (a late landing) is
            aimed this far below its reference height, so it reaches the floor in finite time
            (a PD target on the floor is approached ever more slowly: landings 0.1-0.2 s late
            are seen on the Bandai walks). Measured: 0.01 / 0.02 / 0.04 m give 15 / 16 / 14 of
            28 Bandai walks within the bounds, against 17 with it off.
        landing_speed_mps: a foot the schedule has down that does not touch yet comes down at least
            as fast as a velocity servo at this touch-down speed asks (the lower of its vertical
            acceleration and the floor-height target's; 0: off). Measured on the 28 Bandai walks:
            0.1 m/s gives 16 within the bounds (left tired completes; back not-confident and left
            not-confident fall), 0.2 m/s 13 (back not-confident, left happy, left not-confident and
            right not-confident fall); a pure velocity servo at 0.2 m/s (no height target) gave 13.
        sensed_landing: a swing foot whose box touches the floor (a corner within touch_m) after
            `sensed_phase` of its scheduled swing is landed at once, before the schedule says so:
            its touching corners carry force, the rest of that box's sole is pulled down, and the
            swing task lets go (the schedule's own stance flags are unchanged; a foot the
            schedule puts down that does not touch yet is still swing).
        sensed_phase: the swing phase in [0, 1] from which a touch counts as a landing (earlier,
            a scuffing toe would plant the foot mid-swing). Measured on the 28 Bandai walks:
            phase 0.6 gives 14 within the bounds, 0.85 and 0.95 give 17 (left tired completes,
            left happy falls 3-4 frames before its end), as many as off, so it stays off.
        clearance_m: extra swing-foot height at mid-swing (half a sine over the swing), so a
            toe that the reference lifts 1 cm does not scuff.
        place_lat_pos, place_lat_vel: lateral foot placement: the swing foot target moves by
            these gains times the centre-of-mass position (m) and velocity (m/s) error.
        place_fwd_pos, place_fwd_vel: the same along the heading.
        drift_tau_s, drift_max_m: the lasting centre-of-mass error (the drift): a leaky integrator,
            d += dt / drift_tau_s * (e - d), of the horizontal error e = com - com target (the
            reference's, moved by com_follows_feet where that is on), so a wobble that changes
            sign from step to step averages out and a slow drift that lasts a second or more does
            not. Each use of it below is capped at drift_max_m.
        place_int_lat, place_int_fwd: integral foot placement (0: off): the swing foot target
            moves by these gains times the drift across / along the heading (on top of place_*).
        com_int: the centre-of-mass target moves against the drift by this fraction of it (0: off),
            so the stance leg pushes harder against an error that lasts.
            Measured on the 28 Bandai walks (17 within the bounds with all off; tau 1.5 s, cap
            0.05 m unless said): every setting completes left tired (but com_follows_feet alone) and
            forwards proud (but com_int), and loses two to five of back angry, back not-confident,
            left happy, left not-confident, right not-confident and forwards tired: place_int_lat
            1.0: 15, 0.5: 14, 1.0 with cap 0.02 m: 15; place_int_fwd 1.0: 16, with cap 0.02 m: 16,
            tau 0.5 s: 15, tau 3 s: 16 (with cap 0.02 m: 16), with place_int_lat 1.0: 14; com_int
            0.5: 15; com_follows_feet 0.2 alone: 14, with place_int_fwd 1.0: 16, with place_int_lat
            1.0: 15. So they stay off. Why: the drift does not tell the falls from the walks that
            complete (tau 1.5 s, default gains). Up to 1 s before the fall it stays under 2.5 cm in
            right proud, back proud, left sad and right sad (forwards proud: 7 cm across), while
            walks that complete carry a lasting error of 3-6 cm (back angry 3.7 cm along, left
            not-confident 4.1 and back not-confident 6.2 cm across); the falls' error grows in their
            last second, faster than an integrator of 0.5-3 s acts, and no dead band separates the
            two. The feet do land off their reference footprints, by 0.4-1.0 (mostly 0.8-1.0) of the
            centre-of-mass error across (right proud at 1.4 / 2.4 s: foot 3.0 / 12.7 cm, centre of
            mass 3.0 / 15.4 cm; forwards proud at 3.6 / 4.5 / 5.1 s: 2.6 / 10.0 / 19.2 cm against
            6.6 / 12.0 / 23.9 cm), the support following the body; left sad falls forward instead
            (the centre of mass 21 cm ahead at 1.1 s, its foot 4 cm).
        step_max_m: capture-point stepping (0: off): the swing foot's landing target moves, by at
            most this, so that its sole at touch-down holds the body's predicted capture point
            where the reference's sole holds the reference's (SwingFootTask.capture_step; on top
            of the place_* feedback). step_margin_m: the sole is shrunk by this for that test;
            step_tau_s: the adjustment is re-planned every control step and low-passed so;
            step_deadband_m: the first this much of it is dropped (the step-to-step wobble of a
            tracked walk: its capture point is 5-15 cm off the reference's at times in walks that
            complete); step_inward_max_m: its part toward the other foot (across the pelvis) is
            capped at this (a crossing step; 1.0: no cap); step_sole: False drops the sole test,
            the step is then the predicted error xi_td - xi_ref_td itself; step_horizon_s: the
            prediction's swing time left is at most this (1.0: the whole swing).
            Measured on the 28 Bandai walks (17 within the bounds with it off), step_max_m 0.15:
            no dead band: 5 of the first 8 that complete without it are lost (back angry,
            not-confident, sad, left happy, not-confident; stopped at 11 of 28); the same with
            com_follows_feet 1.0: 5 of the first 9 (left normal instead of left happy; stopped at
            13). Dead band 0.05 m: 16 (forwards proud completes; back angry and left
            not-confident fall); 0.08 m: 17, not the same 17 (left tired and forwards proud
            complete; back and left not-confident fall); 0.10 m: 15 (left tired completes; back
            angry loses tracking, back and left not-confident fall); 0.08 m with
            step_inward_max_m 0: the same 17 as without that cap; 0.08 m with step_sole False: 15
            (left tired completes; back angry, back and left not-confident fall); 0.08 m with
            hip_edge_m 0.005 and hip_weight_scale 0.5: 16 (left tired, right proud and forwards
            proud complete; back angry, back and left not-confident and left happy fall); 0.08 m
            with step_horizon_s 0.15: 16 (left tired and forwards proud complete; back angry, back
            and left not-confident fall); step_max_m 0.08 with dead band 0.08 m: 16 (left tired
            completes; back and left not-confident fall).
            Pushes for 0.1 s at 2 s on the synthetic neutral s1 walk (its first 5 s): 200 N
            (~0.3 BW) to the left: off, lost tracking at 4.4 s; 0.15 m with dead band 0.05 m,
            completed (52 mm root-relative, over the 40 mm bound); 150 N forward: both complete
            (23 / 27 mm). Without a dead band, of 200 N left, 120 N left, 150 N right, 150 N
            forward and back it rescued only the push to the right and lost two that complete
            off. In the Bandai falls it does not catch, the capture point is already 13-20 cm
            off across the path when the step reaches its cap, and the next steps saturate too;
            the back and left not-confident walks, lost by every variant, carry 11-15 cm capture-
            point errors that they recover from without it.
        hip_edge_m: a trunk strategy (0: off): while the last solve's centre of pressure lies within
            this of its support's edge (BalanceController.cop_at_edge), the pelvis and thorax
            orientation weights are w_orient * hip_weight_scale, so the QP may turn the trunk to
            get the horizontal force the sole cannot give. The centre of pressure is at the edge
            in 81-86 % of the solves of walks that complete (forwards normal, left angry) and in
            73-100 % around the failures, so this is close to a lower w_orient throughout.
            Measured on the 28 Bandai walks: hip_edge_m 0.005 with scale 0.1 loses back angry,
            not-confident, sad and left not-confident within the first 11 (stopped at 24 of 28,
            none gained); with 0.5: 15 (left tired, right proud and forwards proud complete; back
            angry, back not-confident, left happy, left not-confident and forwards tired fall).
        fall_height_ratio, tilt_limit_deg: fall criteria (as in TrackConfig).
    """

    control_hz: float = 500.0
    cutoff_hz: float = 7.0
    resample_hz: float = 120.0
    joint_kp: float = 200.0
    joint_kd: float = 28.0
    w_joint: float = 1.0
    orient_kp: float = 100.0
    orient_kd: float = 20.0
    w_orient: float = 10.0
    com_kp: float = 100.0
    com_kd: float = 20.0
    w_com: float = 300.0
    com_max_feedback: float = 1.0e9
    dcm_gain: float = 0.0
    dcm_margin_m: float = 0.01
    com_clip_cop: bool = False
    angmom_gain: float = 10.0
    w_angmom: float = 0.0
    com_follows_feet: float = 0.0
    com_follow_tau_s: float = 0.1
    com_plan: bool = True
    com_plan_angmom: bool = True
    com_margin_m: float = 0.02
    swing_kp: float = 200.0
    swing_kd: float = 28.0
    w_swing: float = 20.0
    w_stance_orient: float = 100.0
    w_landing: float = 100.0
    contact_kd: float = 30.0
    w_contact: float = 1.0e4
    bridge_flight: bool = False
    w_force: float = 1.0e-5
    w_torque: float = 1.0e-5
    w_qdd: float = 1.0e-6
    mu: float = 0.7
    touch_m: float = 0.003
    stance_height_m: float = 0.02
    stance_speed_mps: float = 0.75
    release_height_m: float = 0.008
    release_lead_s: float = 0.0
    stance_gap_s: float = 0.0
    late_depth_m: float = 0.0
    phase_gain: float = 0.0
    phase_max_rate: float = 0.3
    phase_max_lead_s: float = 0.3
    phase_min_speed_mps: float = 0.1
    phase_slow_rate: float = 0.0
    phase_return_rate: float = 0.0
    phase_wait_landing: bool = False
    landing_speed_mps: float = 0.0
    sensed_landing: bool = False
    sensed_phase: float = 0.6
    clearance_m: float = 0.04
    place_lat_pos: float = 1.0
    place_lat_vel: float = 0.5
    place_fwd_pos: float = 0.5
    place_fwd_vel: float = 0.2
    step_max_m: float = 0.0
    step_margin_m: float = 0.0
    step_tau_s: float = 0.03
    step_deadband_m: float = 0.0
    step_inward_max_m: float = 1.0
    step_sole: bool = True
    step_horizon_s: float = 1.0
    hip_edge_m: float = 0.0
    hip_weight_scale: float = 0.1
    drift_tau_s: float = 1.5
    drift_max_m: float = 0.05
    place_int_lat: float = 0.0
    place_int_fwd: float = 0.0
    com_int: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) and f.type != "bool" or value != value or value < 0:
                raise ConfigError(f"BalanceConfig.{f.name} = {value!r}: expected a non-negative number")
        if self.control_hz <= 0 or self.cutoff_hz <= 0 or self.resample_hz <= 0:
            raise ConfigError("BalanceConfig: control_hz, cutoff_hz and resample_hz must be > 0")
        if self.phase_max_rate > 1:
            raise ConfigError(f"BalanceConfig.phase_max_rate = {self.phase_max_rate!r}: expected at most 1 (twice real time)")
        if self.phase_slow_rate >= 1:
            raise ConfigError(f"BalanceConfig.phase_slow_rate = {self.phase_slow_rate!r}: expected less than 1 (a clock that stops)")
        if self.phase_wait_landing and self.phase_slow_rate <= 0:
            raise ConfigError("BalanceConfig.phase_wait_landing = True needs phase_slow_rate > 0: the rate the clock "
                              "runs at while a landing is late")
        if self.sensed_phase > 1:
            raise ConfigError(f"BalanceConfig.sensed_phase = {self.sensed_phase!r}: expected a swing phase in [0, 1]")
        if not 0 < self.mu <= 2:
            raise ConfigError(f"BalanceConfig.mu = {self.mu!r}: expected a friction coefficient in (0, 2]")

    def replace(self, **changes: Any) -> "BalanceConfig":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The resolved settings, JSON-ready."""
        return dataclasses.asdict(self)

    @classmethod
    def from_settings(cls, items: Sequence[str], where: str = "--balance") -> "BalanceConfig":
        """The defaults with `parse_balance_settings(items, where)` applied; a value the config
        refuses (mu 3, say) is reported with `where` in front."""
        changes = parse_balance_settings(items, where)
        try:
            return cls(**changes)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None


def control_substeps(control_hz: float, timestep_s: float) -> int:
    """Physics steps per controller solve: 1 / (control_hz * timestep), which must be a whole number
    (a rate above the physics', or between two of its divisors, would be rounded silently)."""
    ratio = 1.0 / (float(control_hz) * float(timestep_s))
    if ratio < 1.0 - 1e-6 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        rates = ", ".join(f"{1.0 / (k * timestep_s):g}" for k in range(1, 5))
        raise ConfigError(f"BalanceConfig.control_hz = {control_hz:g}: the physics steps at {1.0 / timestep_s:g} Hz "
                          f"(timestep {timestep_s:g} s) and the controller solves once every whole number of steps; "
                          f"expected one of {rates}, ...")
    return int(round(ratio))


def parse_balance_settings(items: Sequence[str], where: str = "--balance") -> dict[str, float | bool]:
    """{field: value} of `BalanceConfig` from "KEY=VALUE" texts (the CLI's repeatable --balance).

    A number field takes a finite number >= 0, a switch true/false (also 1/0, on/off, yes/no).
    An unknown key, a key given twice or a value of the wrong kind is a ConfigError naming `where`,
    the text and what was expected.
    """
    fields = {f.name: f for f in dataclasses.fields(BalanceConfig)}
    out: dict[str, float | bool] = {}
    for item in items:
        item = item if isinstance(item, str) else "".join(map(str, item))  # argparse reads `--balance=--` as []
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise ConfigError(f"{where} {item!r}: expected KEY=VALUE, e.g. {where} com_margin_m=0.03")
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=3)
            hint = f"did you mean {', '.join(close)}?" if close else f"expected one of {', '.join(fields)}"
            raise ConfigError(f"{where} {item!r}: {key!r} is not a BalanceConfig setting; {hint}")
        if key in out:
            raise ConfigError(f"{where} {item!r}: {key} is set twice")
        default = fields[key].default
        if fields[key].type == "bool":
            word = text.lower()
            if word not in ("true", "false", "1", "0", "on", "off", "yes", "no"):
                raise ConfigError(f"{where} {item!r}: {key} is a switch; expected true or false (default {default})")
            out[key] = word in ("true", "1", "on", "yes")
            continue
        try:
            value = float(text) if len(text) < 64 else math.nan
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{where} {item!r}: {key} takes a finite number >= 0 (default {default})")
        out[key] = value
    return out
