"""Sampled corrections over the balance controller: rewind before a failure, try perturbed targets.

The balance controller is feedback: when a walk drifts over a long single support, nothing it
does at the moment of the fall can bring the body back, and where the next foot lands was
decided a step earlier. This wraps it in a search in the manner of sampling-based motion
reconstruction (SAMCON, Liu et al. 2010), much reduced: the rollout runs the controller alone
until the outcome rule (fell, or lost tracking over a window) fails at frame k, or, earlier, a
trigger trips (`trigger_mm` over the window, the centre of mass `trigger_com_m` off); it rewinds
to a checkpoint `backtracks_s` before k and tries `samples` random corrections of the
controller's targets over that stretch (a horizontal offset of the centre-of-mass target and one
of the swing foot's landing point, piecewise linear between knots `segment_s` apart), each
simulated in full physics until `lookahead_s` after k. The candidate that gets there without
failing and tracks best is kept, the rollout goes on from it with the controller alone, and the
same happens at the next failure. If no candidate at any backtrack gets there, the pass ends in
the failure the controller alone had.

A pass that does not complete, or completes further off the reference than `accept_mm` and
`accept_global_mm`, is
followed by another from the first frame with other settings of the controller
(`settings`: by default a softer centre-of-mass task, then stiffer swing feet), each with its
own candidates: of the Bandai walks the defaults lose, some need one and some the other.
Rollout.search_settings names the settings of the pass kept.

Nothing is added to the physics: the corrections only move targets the controller tracks with
the humanoid's own torques, so the outcome and the errors are judged as for any rollout
(`completed` by the same rule, errors against the unmodified reference). The search's cost is
counted: Rollout.search_candidates, search_sim_s (simulated seconds of candidates, every pass), and its wall
time is in the rollout's realtime factor. The same seed gives the same rollout.
"""

from __future__ import annotations

import copy
import dataclasses
import os

import mujoco
import numpy as np

from emosim.config_check import check_range
from emosim.errors import ConfigError
from emosim.sim.rollout import per_frame_error_mm, tracking_outcome

__all__ = ["CorrectionSearch", "SearchConfig"]

_DEBUG = bool(os.environ.get("EMOSIM_SEARCH_DEBUG"))


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Settings of the sampled-correction search over the balance controller (TrackConfig.search).

    Attributes:
        samples: candidates tried at each backtrack.
        backtracks_s: how far before a failure each round of candidates starts, tried in order.
        lookahead_s: a candidate must run this long past the failure's frame without failing.
        segment_s: spacing of the correction knots (and of the checkpoints), s.
        com_sigma_m: standard deviation of each knot's centre-of-mass target offset (x, y), m.
        place_sigma_m: standard deviation of each knot's landing-point offset (x, y), m.
        trigger_mm: the search also starts where the root-relative error over the tracking
            window passes this (mm), before the outcome rule's own threshold; None: only there.
        trigger_com_m: ... or where the centre of mass is this far (horizontally, m) from the
            reference's; None: off.
        rounds: where no candidate at any backtrack gets past a failure, go through the
            backtracks again with new candidates, up to this many times in all. Measured with 2
            on the Bandai walks that still fell (seeds 0 and 1, ten rollouts): none more
            completes (right sad on seed 1 gets from 126 to 203 of 289 frames), at up to twice
            the time, so it is 1.
        restarts: a rollout that does not end completed (within `accept_mm`, `accept_global_mm`) is searched again
            from the start with new candidates, up to this many more times; which pass is kept:
            see accept_mm. Measured with 1 on the Bandai walks that still fell (seeds 0
            and 1, ten rollouts): none completes (back happy on seed 0 gets from 77 to 123 of
            215 frames, back proud on seed 1 from 103 to 139 of 391), so it is 0.
        settings: other settings of the balance controller to try, in order, where the passes with
            TrackConfig.balance itself (the first, and any `restarts`) do not end completed: each a
            tuple of (BalanceConfig field, value) pairs applied on top of TrackConfig.balance, each
            its own pass from the start with the search. Which pass is kept: see accept_mm;
            Rollout.search_settings says which ("" for TrackConfig.balance).
            A walk that completes on the first pass never runs them. Measured on the 28 Bandai walks
            (seeds 0 and 1): see the README's "Physics" section.
        accept_mm, accept_global_mm: the first pass that completes with a mean root-relative
            error of at most accept_mm and a mean global error of at most accept_global_mm (mm;
            the issue's bounds) is kept and ends the search; where none does, the completed pass
            with the lowest tracking cost, else the one that got furthest. None: no bound of that
            kind (both None: the first pass that completes).
        sigma_growth: the standard deviations grow by this fraction at each further backtrack.
        partial: where no candidate gets `lookahead_s` past a failure, keep the one that got
            furthest (if at least one knot past it) and search again from where it failed.
        budget_s: at most this much simulated time (s) of candidates per pass (the first, each
            restart, each of `settings`); then the pass ends at its next failure.
        seed: the random stream of the corrections.
    """

    samples: int = 16
    backtracks_s: tuple[float, ...] = (0.6, 1.0, 1.6)
    lookahead_s: float = 0.8
    segment_s: float = 0.2
    com_sigma_m: float = 0.05
    place_sigma_m: float = 0.08
    trigger_mm: float | None = 60.0
    trigger_com_m: float | None = 0.15
    rounds: int = 1
    restarts: int = 0
    settings: tuple[tuple[tuple[str, float], ...], ...] = ((("w_com", 100.0),), (("swing_kp", 400.0), ("swing_kd", 40.0)))
    accept_mm: float | None = 40.0
    accept_global_mm: float | None = 100.0
    sigma_growth: float = 0.0
    partial: bool = False
    budget_s: float = 360.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise ConfigError(f"SearchConfig.samples {self.samples!r}: expected an integer >= 1")
        if not (isinstance(self.restarts, int) and self.restarts >= 0):
            raise ConfigError(f"SearchConfig.restarts {self.restarts!r}: expected an integer >= 0")
        if not (isinstance(self.rounds, int) and self.rounds >= 1):
            raise ConfigError(f"SearchConfig.rounds {self.rounds!r}: expected an integer >= 1")
        object.__setattr__(self, "settings", _checked_settings(self.settings))
        backs = tuple(float(b) for b in self.backtracks_s)
        if not backs or not all(np.isfinite(b) and b > 0 for b in backs):
            raise ConfigError(f"SearchConfig.backtracks_s {self.backtracks_s!r}: expected one or more positive seconds")
        object.__setattr__(self, "backtracks_s", backs)
        check_range("segment_s", self.segment_s, gt=0)
        for name in ("lookahead_s", "com_sigma_m", "place_sigma_m", "budget_s", "sigma_growth"):
            check_range(name, getattr(self, name), ge=0)
        for name in ("trigger_mm", "trigger_com_m", "accept_mm", "accept_global_mm"):  # None: off
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), gt=0)


def _checked_settings(settings) -> tuple[tuple[tuple[str, float], ...], ...]:
    """SearchConfig.settings as a tuple of tuples of (field, value) pairs; a mapping may stand for a tuple
    of pairs. Refuses a field BalanceConfig does not have, or a value it refuses, naming both."""
    from emosim.sim.balance.config import BalanceConfig

    if isinstance(settings, (dict, str)) or not hasattr(settings, "__iter__"):
        raise ConfigError(f"SearchConfig.settings {settings!r}: expected a tuple of settings, each (field, value) pairs")
    fields = {f.name for f in dataclasses.fields(BalanceConfig)}
    out = []
    for i, item in enumerate(settings):
        try:
            pairs = tuple(item.items()) if isinstance(item, dict) else tuple(item)
            pairs = tuple((str(k), v) for k, v in pairs)
        except (TypeError, ValueError):
            raise ConfigError(f"SearchConfig.settings[{i}] {item!r}: expected (BalanceConfig field, value) pairs") from None
        for k, _ in pairs:
            if k not in fields:
                raise ConfigError(f"SearchConfig.settings[{i}]: {k!r} is not a BalanceConfig field")
        try:
            BalanceConfig(**dict(pairs))
        except ConfigError as err:
            raise ConfigError(f"SearchConfig.settings[{i}]: {err}") from None
        out.append(pairs)
    return tuple(out)


def _settings_text(pairs) -> str:
    """"KEY=VALUE,KEY=VALUE" for a tuple of (field, value) pairs ("" for none)."""
    return ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in pairs)


class _Checkpoint:
    """The whole simulation at one recorded frame: physics, controller, step count, recorded rows."""

    def __init__(self, owner, frame: int):
        self.frame, self.steps = frame, owner.steps
        self.reference = owner.physics.reference  # the pass's own (SearchConfig.settings may change it)
        self.data = copy.copy(owner.data)
        self.controller = owner.copy_controller(owner.controller)
        self.rows = {k: list(v) for k, v in owner.record.rows.items()}
        self.knots = dict(owner.knots)  # the corrections that led here (the one at this frame acts after it too)

    def restore(self, owner) -> None:
        mujoco.mj_copyData(owner.data, owner.model, self.data)
        owner.physics.reference = self.reference
        owner.physics.controller = owner.copy_controller(self.controller)
        owner.steps, owner.k = self.steps, self.frame + 1
        for key, rows in self.rows.items():
            owner.record.rows[key][:] = rows
        owner.knots = dict(self.knots)


class CorrectionSearch:
    """Runs a balance rollout (the tracker's balance physics) with the search of SearchConfig.

    Args:
        physics: the tracker's balance runner, in its initial state: its data, model, controller,
            fall rule and stepping are used (and its controller replaced at each rewind).
        config: the search's settings.
        keypoints_ref: (T, 26, 3) the reference's keypoint sites, for the tracking rule and the cost.

    Attributes:
        candidates, repairs, candidate_steps: what the search simulated (Rollout.search_*).
    """

    def __init__(self, physics, config: SearchConfig, keypoints_ref: np.ndarray):
        if physics.controller.warped:
            raise ConfigError("TrackConfig.search: the search needs the reference clock unwarped "
                              "(BalanceConfig.phase_gain 0, phase_wait_landing False)")
        self.physics, self.search, self.kp_ref = physics, config, keypoints_ref
        self.rng = np.random.default_rng(config.seed)
        self.seg_frames = max(1, int(round(config.segment_s * physics.fps)))
        self.knots: dict[int, np.ndarray] = {}  # knot index -> (4,) com (x, y), landing (x, y) offsets
        self.candidates = 0
        self.repairs = 0
        self.candidate_steps = 0
        self.pass_start_steps = 0  # candidate_steps when the current pass began (the budget is per pass)
        self.settings = ""  # the kept pass's SearchConfig.settings entry, as text ("": TrackConfig.balance)

    def __getattr__(self, name):
        # The physics' own state and settings (data, model, dt, fps, reference, fall rule ...), read-only here.
        if name == "physics":
            raise AttributeError(name)
        return getattr(self.physics, name)

    def copy_controller(self, controller):
        memo = {id(self.model): self.model, id(self.reference): self.reference, id(controller.config): controller.config}
        return copy.deepcopy(controller, memo)

    # -------------------------------------------------------------- corrections
    def bias_at(self, steps: int) -> np.ndarray:
        """(4,) the correction at physics step `steps`: linear between the knots around it."""
        seg = steps * self.dt * self.fps / self.seg_frames
        i = int(np.floor(seg))
        a = seg - i
        zero = np.zeros(4)
        return (1.0 - a) * self.knots.get(i, zero) + a * self.knots.get(i + 1, zero)

    def step(self, s: int) -> None:
        bias = self.bias_at(s)
        self.controller.com_bias[:] = bias[:2]
        self.controller.place_bias[:] = bias[2:]
        self.physics.step(s)

    # -------------------------------------------------------------- stepping
    def failed(self, k: int, triggers: bool = True) -> str | None:
        """Why frame k (just recorded) fails the outcome rule, or a trigger (with `triggers`), or None.

        A fall is checked only while self.check_fall, the tracking rule and the triggers only while
        self.check_tracking.
        """
        cfg = self.config
        if self.physics.bad_state() is not None:
            return "diverged"
        if not self.check_fall:
            return None
        if self.physics.fallen(k):
            return "fell"
        if not self.check_tracking:
            return None
        n = max(1, int(round(cfg.tracking_window_s * self.fps)))
        if k + 1 >= n:
            kp = np.array(self.record.rows["kp"][k + 1 - n:k + 1])
            err = per_frame_error_mm(kp, self.kp_ref[k + 1 - n:k + 1], root_relative=True).mean()
            if err > cfg.tracking_threshold_mm:
                return "lost tracking"
            if triggers and self.search.trigger_mm is not None and err > self.search.trigger_mm:
                return "tracking error"
        if triggers and self.search.trigger_com_m is not None:
            ref_com = self.reference.com[self.reference.frame(k / self.fps)]
            if np.linalg.norm(self.data.subtree_com[self.pelvis, :2] - ref_com[:2]) > self.search.trigger_com_m:
                return "drift"
        return None

    def advance(self, stop: int, checkpoints: dict | None, triggers: bool = True) -> int | None:
        """Step until frame `stop` (exclusive) is recorded or the rule fails; the failing frame or None.

        Saves a checkpoint at every knot frame into `checkpoints` (when given); `triggers` False
        holds the run to the outcome rule alone (candidates and their replays).
        """
        T = self.qpos_ref.shape[0]
        while self.k < min(stop, T):
            s = self.steps
            push = self.push_now(s)
            self.before_step(s)
            self.step(s)
            self.steps += 1
            if self.steps >= self.record_at[self.k - 1]:
                k = self.k
                self.record(self.data, self.wrench(), push)
                self.k += 1
                if self.failed(k, triggers) is not None:
                    return k
                if checkpoints is not None and k % self.seg_frames == 0:
                    checkpoints[k] = _Checkpoint(self, k)
        return None

    def tracking_cost(self, start: int) -> float:
        """A candidate's cost (mm): mean root-relative plus half the mean global keypoint error of
        frames start.. recorded now, plus the centre of mass's horizontal distance from the
        reference's at the last of them (where the rollout goes on from)."""
        ref_com = self.reference.com[self.reference.frame((self.k - 1) / self.fps)]
        com_mm = 1000.0 * float(np.linalg.norm(self.data.subtree_com[self.pelvis, :2] - ref_com[:2]))
        root_relative, world = self.mean_errors_mm(start)
        return root_relative + 0.5 * world + com_mm

    def mean_errors_mm(self, start: int = 0) -> tuple[float, float]:
        """Mean root-relative and mean global keypoint error (mm) of frames start.. recorded now."""
        kp = np.array(self.record.rows["kp"][start:])
        ref = self.kp_ref[start:start + kp.shape[0]]
        return float(per_frame_error_mm(kp, ref, True).mean()), float(per_frame_error_mm(kp, ref).mean())

    def repair(self, fail: int, checkpoints: dict) -> int | None:
        """Search corrections before failing frame `fail`.

        Returns None when a candidate ran `lookahead_s` past it (the state is then at that
        candidate's end), the later frame where the candidate that got furthest failed (the
        state is there: a partial repair, searched again from there), or `fail` itself when
        no candidate got past it or the budget ran out (the state is then undefined).
        """
        sc, T = self.search, self.qpos_ref.shape[0]
        end = min(T, fail + int(round(sc.lookahead_s * self.fps)) + 1)
        budget = int(sc.budget_s / self.dt)
        furthest: tuple[int, int, dict] | None = None  # (failing frame, start, knots)
        levels = [(r, level, back) for r in range(sc.rounds) for level, back in enumerate(sc.backtracks_s)]
        tried = set()
        for round_, level, back in levels:
            start = max(0, (fail - int(round(back * self.fps))) // self.seg_frames * self.seg_frames)
            start = max((f for f in checkpoints if f <= start), default=0)
            if (round_, start) in tried:
                continue
            tried.add((round_, start))
            first, last = start // self.seg_frames + 1, -(-fail // self.seg_frames)
            sigma = np.array([sc.com_sigma_m] * 2 + [sc.place_sigma_m] * 2) * (1.0 + sc.sigma_growth * level)
            best: tuple[float, dict] | None = None
            for _ in range(sc.samples):
                if self.candidate_steps - self.pass_start_steps >= budget:
                    return fail
                knots = {i: self.rng.normal(0.0, 1.0, 4) * sigma for i in range(first, last + 1)}
                self.start_candidate(checkpoints[start], knots)
                failed = self.advance(end, None, triggers=False)  # a candidate is held to the outcome rule only
                self.candidates += 1
                self.candidate_steps += self.steps - checkpoints[start].steps
                if failed is None:
                    cost = self.tracking_cost(start)
                    if best is None or cost < best[0]:
                        best = (cost, knots)
                elif failed > fail and (furthest is None or failed > furthest[0]):
                    furthest = (failed, start, knots)
            if _DEBUG:
                print(f"search: round {round_} fail {fail} back {back} start {start} end {end} survivors "
                      f"{'none' if best is None else round(best[0], 1)} furthest "
                      f"{None if furthest is None else furthest[0]} candidates {self.candidates}", flush=True)
            if best is not None:
                self.replay(checkpoints, start, best[1], end)
                self.repairs += 1
                return None
        if sc.partial and furthest is not None and furthest[0] >= fail + self.seg_frames:
            failed, start, knots = furthest
            return self.replay(checkpoints, start, knots, end)
        return fail

    def replay(self, checkpoints: dict, start: int, knots: dict, end: int) -> int | None:
        """Run a kept candidate again from its checkpoint (deterministic), saving checkpoints; its failing frame or None."""
        for f in [f for f in checkpoints if f > start]:
            del checkpoints[f]
        self.start_candidate(checkpoints[start], knots)
        return self.advance(end, checkpoints, triggers=False)

    def start_candidate(self, checkpoint: _Checkpoint, knots: dict) -> None:
        checkpoint.restore(self)
        first = min(knots)
        self.knots = {i: v for i, v in checkpoint.knots.items() if i < first}
        self.knots.update(knots)

    def begin(self, record) -> dict:
        """Record frame 0 into `record` and get ready to step; the checkpoints, frame 0's among them."""
        T = self.qpos_ref.shape[0]
        self.record = record
        self.record_at = np.round(np.arange(1, T) / self.fps / self.dt).astype(int)
        record(self.data, self.wrench())
        self.k, self.steps = 1, 0
        self.check_fall = self.check_tracking = True
        return {0: _Checkpoint(self, 0)}

    def attempt(self, checkpoints: dict) -> int | None:
        """One pass of the search from the state in `checkpoints`' latest frame to the end: the frame of
        the failure it ended in (the state is there, or at the end after a tracking failure), or None."""
        T = self.qpos_ref.shape[0]
        fail = self.advance(T, checkpoints)
        while fail is not None:
            at_failure = _Checkpoint(self, fail)
            later = self.repair(fail, checkpoints)
            if later is None:
                fail = self.advance(T, checkpoints)
                continue
            if later > fail:  # the furthest candidate got further: search again from where it failed
                fail = later
                continue
            # No candidate got past it: the rollout is the controller's own from here.
            at_failure.restore(self)
            self.check_tracking = False  # lost tracking is judged on the whole rollout (tracker._rollout)
            if self.failed(fail) != "fell":  # a tracking error or a drift: run on to the end or a fall
                fail = self.advance(T, None)
            self.check_tracking = True
            break
        return fail

    def within_accept(self) -> bool:
        """Whether the frames recorded so far are within SearchConfig.accept_mm (mean root-relative
        keypoint error) and accept_global_mm (mean global error)."""
        sc = self.search
        root_relative, world = self.mean_errors_mm()
        return ((sc.accept_mm is None or root_relative <= sc.accept_mm)
                and (sc.accept_global_mm is None or world <= sc.accept_global_mm))

    def tracked(self) -> bool:
        """Whether the recorded rollout keeps every tracking window's root-relative error under the threshold."""
        cfg, kp = self.config, np.array(self.record.rows["kp"])
        return tracking_outcome(kp, self.kp_ref[:kp.shape[0]], self.fps, cfg.tracking_threshold_mm,
                                cfg.tracking_window_s) is None

    def run(self, record) -> tuple[int, bool, float | None, str]:
        """Steps to the end (or a final failure) with the search; steps done, fell, time to fall, stop reason (as _Physics.run).

        With `restarts` and `settings`, a pass that does not end completed within the accept bounds is
        followed by another from the start with new candidates (and, for `settings`, another
        controller); which pass is kept: SearchConfig.accept_mm.
        """
        T, fps, cfg = self.qpos_ref.shape[0], self.fps, self.config
        checkpoints = self.begin(record)
        first = checkpoints[0]
        best = None  # (score, final state, failing frame, settings)
        passes = [()] * (1 + self.search.restarts) + list(self.search.settings)
        for attempt, settings in enumerate(passes):
            if attempt > 0:
                first.restore(self)
                if settings:  # another controller: its own reference (the plan), its own initial state
                    self.physics.use_settings(cfg.balance.replace(**dict(settings)))
                    self.physics.initial_state()
                for rows in self.record.rows.values():
                    rows.clear()
                checkpoints = self.begin(self.record)
            self.pass_start_steps = self.candidate_steps
            fail = self.attempt(checkpoints)
            done = fail is None and self.k == T and self.tracked()
            accepted = done and self.within_accept()
            score = (done, accepted, self.k if fail is None else fail, -self.tracking_cost(0))
            if best is None or score > best[0]:
                best = (score, _Checkpoint(self, self.k - 1), fail, settings)
            if accepted:
                break
        best[1].restore(self)
        fail = best[2]
        self.settings = _settings_text(best[3])
        self.check_tracking = False
        fell = fail is not None and self.failed(fail) == "fell"
        diverged = fail is not None and not fell
        if fell and not cfg.stop_on_fall:
            self.check_fall = False
            self.advance(T, None)
        if diverged:
            return self.steps, False, None, f"diverged at {fail / fps:.3f} s: non-finite or bad state"
        return self.steps, fell, fail / fps if fell else None, "fell" if fell else "completed"
