"""`RetargetConfig`: every knob of the whole-sequence retargeter, typed and frozen."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal

from emosim.config_check import check_choices, check_range

__all__ = ["RetargetConfig", "CALIBRATION_MODES", "CalibrationMode"]

#: "model": scale the humanoid's bones to the performer's (emosim.humanoid.scaled_model);
#: "none": keep the stock 1.75 m humanoid.
CalibrationMode = Literal["model", "none"]
SwingClearance = Literal["auto", "on", "off"]
CALIBRATION_MODES: tuple[str, ...] = typing.get_args(CalibrationMode)


@dataclasses.dataclass(frozen=True)
class RetargetConfig:
    """Settings of `retarget.retarget`.

    Cost weights are dimensionless: each term is normalised by a natural scale first
    (keypoints by 1 cm, accelerations by 100 rad/s^2 or 10 m/s^2, ...), so a weight
    of 1 means "one of these units costs as much as a 1 cm keypoint miss".

    Attributes:
        joint_map: "full", "upper" (packaged maps) or a path to a JSON map; None picks
            by the clip's view.
        calibrate: one of CALIBRATION_MODES.
        iterations: most Levenberg-Marquardt iterations of the whole-sequence solve (it
            stops early once an iteration lowers the cost by less than 0.01 % and no sole
            corner is more than 1 mm below the floor; 8 left a few mm of penetration on
            some Bandai walks, where the one-sided floor rows converge slowly).
        warm_iterations: frame-by-frame Levenberg-Marquardt iterations of the warm start.
        warm_fps: frame rate of the warm start and calibration (every k-th frame, then
            interpolated); 0 uses every frame.
        repair_threshold_m: after the warm start, frames whose worst keypoint misses by more
            than this restart from their nearest good neighbour's pose (escapes local minima;
            a restart that ends with a higher cost than the frame had is undone). 0.04 (0.06
            before): on the Bandai gestures with an arm raised overhead, the shoulder's three
            hinges pass near their singularity (abduction 90 degrees) and frames fell into the
            other branch, a 115-157 degree jump between two frames with 12-14 cm misses at the
            elbow (bye proud, respond normal); at 0.04 no hinge of those two moves more than
            19 degrees a frame and no keypoint misses by more than 3.7 cm. 0.03 leaves bye
            proud's jump at 61 degrees.
        offset_rounds: Gauss-Newton steps on the calibration offsets after the warm start,
            each followed by two more frame-by-frame iterations.
        w_keypoint: weight of keypoint position errors (per 1 cm, map weights inside).
        w_smooth: weight of joint and root accelerations.
        w_posture: weight of the pull toward the neutral standing pose (per rad).
        w_contact: weight of stance-foot height above the floor (per 1 cm).
        w_slide: weight of stance-foot horizontal motion between frames (per 2 cm/s).
        w_floor: weight of sole points below the floor (per 1 cm).
        w_foot_level: weight of the height difference across each sole (per 1 cm): keeps
            the feet from rolling about their long axis, which the keypoints leave free.
        w_sole_flat: weight of the sole corner heights of flat stance feet (per 1 cm): while
            both the heel and the toe of a foot are planted, all eight bottom corners of its
            foot and toe boxes are pulled down onto the floor (one-sided: none is pushed
            below it, the floor rows hold that). The contact rows hold only the heel edge and
            the toe, which leaves the foot free to pitch between them; a pitched foot rocks
            flat in physics and tips the body.
        w_swing_clearance: weight of swing-foot sole corners below their clearance (per 1 cm,
            one-sided): while neither the heel nor the toe of a foot is in stance, the eight
            bottom corners of its foot and toe boxes stay above a height that rises at
            `swing_lift_mps` from the nearest stance frame up to `swing_clearance_m`. Without
            it a retargeted toe box can brush the floor at toe-off and landing while moving
            at walking speed (the report counts a corner within 5 mm of the floor as touching).
        swing_clearance: when the clearance rows are on: "auto" (default) where the clip brings its
            own stance labels (a generated clip's, which its feet were locked to), not where the
            retargeter detects stance itself (raw mocap: the rows lower its foot skate, but on the
            Bandai walks they moved which walks the balance controller completes: 15/28 against 17);
            "on" or "off" everywhere.
        swing_clearance_m: the swing-foot clearance held away from stance (m).
        swing_lift_mps: how fast that clearance rises from the nearest stance frame (m/s).
        fit_offsets: also solve for the performer's bone offset vectors (one set for the
            whole clip, left/right mirrored), on top of the bone-length scaling; the
            Reference records them and its model() carries them.
        w_offset: weight of offset changes (per 2 cm, summed over offsets).
        contact_height_m: a foot point is in stance when within this of the floor.
        contact_speed_mps: ... and slower than this horizontally.
        min_stance_frames: shorter stance runs are ignored (flicker).
        ground_percentile: percentile of the lowest foot points taken as the floor.
    """

    joint_map: str | None = None
    calibrate: CalibrationMode = "model"
    iterations: int = 16
    warm_iterations: int = 6
    offset_rounds: int = 3
    warm_fps: float = 30.0
    repair_threshold_m: float = 0.04
    w_keypoint: float = 1.0
    w_smooth: float = 0.05
    w_posture: float = 0.01
    w_contact: float = 1.0
    w_slide: float = 5.0
    w_floor: float = 10.0
    w_foot_level: float = 1.0
    w_sole_flat: float = 1.0
    w_swing_clearance: float = 3.0
    swing_clearance: SwingClearance = "auto"
    swing_clearance_m: float = 0.01
    swing_lift_mps: float = 0.4
    fit_offsets: bool = True
    w_offset: float = 0.1
    contact_height_m: float = 0.03
    contact_speed_mps: float = 0.25
    min_stance_frames: int = 3
    ground_percentile: float = 2.0

    def __post_init__(self) -> None:
        check_choices(self, {"calibrate": "calibration mode", "swing_clearance": "swing_clearance"})
        for name in ("iterations", "warm_iterations", "offset_rounds", "min_stance_frames"):
            check_range(name, getattr(self, name), ge=0, integer=True)
        for name in ("w_keypoint", "w_smooth", "w_posture", "w_contact", "w_slide", "w_floor", "w_offset", "w_foot_level",
                     "w_sole_flat", "w_swing_clearance", "swing_clearance_m", "swing_lift_mps", "contact_height_m",
                     "contact_speed_mps", "warm_fps", "repair_threshold_m"):
            check_range(name, getattr(self, name), ge=0)
        check_range("ground_percentile", self.ground_percentile, ge=0, le=100)

    @classmethod
    def fast(cls, **changes: Any) -> "RetargetConfig":
        """A few iterations only: for tests and previews."""
        return cls(**{"iterations": 2, "warm_iterations": 4, "offset_rounds": 1, **changes})

    def replace(self, **changes: Any) -> "RetargetConfig":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The resolved settings, JSON-ready (written beside outputs)."""
        return dataclasses.asdict(self)
