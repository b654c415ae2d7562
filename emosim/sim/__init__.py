"""Physics: a reference tracked in MuJoCo (kinematic playback, pd, assist, and the balance controller)."""

from emosim.sim.config import MODES, PHYSICS_MODES, Push, TrackConfig
from emosim.sim.rollout import Rollout
from emosim.sim.tracker import assist_model, model_and_spec, reference_keypoints, track, track_arrays

__all__ = ["MODES", "PHYSICS_MODES", "Push", "Rollout", "TrackConfig", "assist_model", "model_and_spec",
           "reference_keypoints", "track", "track_arrays"]
