"""The perception-action loop: perceive another's emotion (Eq. 1), answer with one's own motion (Eq. 2).

observed clip -> RNNPB posterior P(S_other | A) -> policy (mirror, contrast,
a context table) -> own state P(S_self) -> PB (the mixture of centroids)
-> generated stand / walk -> retarget -> physics -> side-by-side video
(observed | response) captioned with the posterior, and a JSON summary.
The response is recognised again by the network that made it, so the
summary says whether it expresses the state the policy asked for.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
import typing
from typing import Any, Literal

import numpy as np

from emosim.data.clip import Clip
from emosim.config_check import check_choices
from emosim.errors import ConfigError, DataError
from emosim.io import atomic_write_json
from emosim.sim.config import Mode

__all__ = ["MirrorConfig", "run_mirror", "DEFAULT_MODE", "STATE_PBS", "MIN_UPRIGHT_S", "guess_behaviour",
           "upright_frames"]

#: Physics mode of the response (`emosim.sim.TrackConfig.mode`).
DEFAULT_MODE = "balance"

#: How a state distribution becomes the answer's PB (`MirrorConfig.state_pb`).
StatePb = Literal["mean", "map", "sample"]
Behaviour = Literal["stand", "walk"]
STATE_PBS: tuple[str, ...] = typing.get_args(StatePb)

#: Below this mean root speed a clip counts as standing.
WALK_SPEED_MPS = 0.3

#: The shortest upright stretch of the simulated response that is recognised (seconds).
MIN_UPRIGHT_S = 0.5


@dataclasses.dataclass(frozen=True)
class MirrorConfig:
    """How the loop answers.

    Attributes:
        policy: "mirror", "contrast" or the path of a context table whose
            labels are perceived emotions (`emosim.model.mixture.respond`).
        mode: physics mode of the response.
        behaviour: "stand" / "walk" of the observed clip (None: its label, else from its speed).
        response_behaviour: what the humanoid does (None: the observed behaviour).
        seconds: length of the response (None: the observed clip's, within 2-10 s).
        prior: P(S) of the observed person ("joy:0.4,..."; None uniform).
        sim_fps: rate of the retargeted response in physics.
        cell_size: (width, height) of each half of the video.
        video_fps: video frame rate.
        fast_retarget: few retargeting iterations (tests, previews).
        state_pb: how the state becomes one PB: "mean" (the barycentre of the
            emotions' centroids, `mixture_pb`: the answer blends as the state
            does), "map" (the most probable emotion's centroid) or "sample"
            (an emotion drawn from the state with `seed`: one draw of the
            mixture P(A) = sum_s P(A|s) P(s)). The target is that emotion
            for "sample", the most probable one otherwise.
        seed: the draw of "sample".
    """

    policy: str = "mirror"
    mode: Mode = DEFAULT_MODE
    behaviour: Behaviour | None = None
    response_behaviour: Behaviour | None = None
    seconds: float | None = None
    prior: str | None = None
    sim_fps: float = 60.0
    cell_size: tuple[int, int] = (400, 300)
    video_fps: float = 30.0
    fast_retarget: bool = False
    state_pb: StatePb = "mean"
    seed: int = 0

    def __post_init__(self) -> None:
        check_choices(self)
        if self.seconds is not None and not (np.isfinite(self.seconds) and 0 < self.seconds <= 60):
            raise ConfigError(f"seconds={self.seconds}: expected a length in (0, 60]")
        if not (self.sim_fps > 0 and self.video_fps > 0):
            raise ConfigError(f"sim_fps={self.sim_fps}, video_fps={self.video_fps}: expected positive rates")


def guess_behaviour(clip: Clip) -> str:
    """The clip's behaviour label, else "walk" when its root moves faster than `WALK_SPEED_MPS` on average."""
    if clip.behaviour in ("stand", "walk"):
        return clip.behaviour
    from emosim.data.metrics import emotion_features

    return "walk" if emotion_features(clip)["speed_mps"] > WALK_SPEED_MPS else "stand"


def _policy(policy: str):
    from emosim.model.context import load_context_table
    from emosim.model.mixture import POLICIES

    if policy in POLICIES:
        return policy
    if Path(policy).suffix.lower() == ".json":
        return load_context_table(policy)
    raise ConfigError(f"unknown policy {policy!r}; expected one of {', '.join(POLICIES)} or a context table .json")


def _fmt_pb(pb: np.ndarray, digits: int) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in pb)


def _probs(p: np.ndarray, names) -> dict[str, float]:
    return {e: float(v) for e, v in zip(names, p)}


def upright_frames(roll) -> int:
    """Frames of a rollout before its fall (all of them when it did not fall).

    The frames after a fall show a body on the ground, not the answer's
    motion: recognising them would report the emotion of lying down.
    """
    if not roll.fell or roll.time_to_fall_s is None:
        return roll.n_frames
    return int(min(roll.n_frames, max(0, round(roll.time_to_fall_s * roll.fps))))


def _state_pb(model, state: np.ndarray, config: MirrorConfig) -> tuple[np.ndarray, str]:
    """(PB (P,), target emotion) of a state distribution over `model.emotion_names` (`MirrorConfig.state_pb`)."""
    from emosim.model.mixture import mixture_pb

    names, cents = model.centroids()
    if config.state_pb == "sample":
        k = int(np.random.default_rng(config.seed).choice(len(names), p=state))
        return cents[k], names[k]
    k = int(np.argmax(state))
    return (mixture_pb(model, state) if config.state_pb == "mean" else cents[k]), names[k]


def run_mirror(clip_path: str | os.PathLike, out_dir: str | os.PathLike, config: MirrorConfig = MirrorConfig(),
               model=None, response_model=None, progress: bool = True) -> dict[str, Any]:
    """Run the loop on one observed clip; write mirror.mp4, mirror.json and the response clip to out_dir.

    Args:
        clip_path: any clip file `emosim.data.loaders.load_clip` reads (.npz, .bvh, .mvnx, .csv).
        out_dir: output folder.
        config: the loop's settings.
        model: the perceiving network (a `TrainedRNNPB` of the observed
            behaviour, 26-joint view), or an `emosim.model.ensemble.Ensemble`
            of such networks (its posterior; its first member answers when the
            behaviours agree); default the cached synthetic one.
        response_model: the network that answers (default `model` when the
            behaviours agree, else the cached synthetic one).
        progress: stage lines on stderr.
    Returns:
        The summary written to mirror.json.
    """
    from retarget import RetargetConfig, retarget

    from emosim.data.loaders import load_clip
    from emosim.model.cached import synthetic_model
    from emosim.model.context import as_distribution, format_distribution
    from emosim.model.generate import generate
    from emosim.model.mixture import respond
    from emosim.model.posterior import emotion_posterior
    from emosim.progress import stage
    from emosim.render import GridCell, render_grid, select_gl_backend

    say = stage if progress else (lambda _msg: None)
    policy = _policy(config.policy)
    select_gl_backend()  # before mujoco loads: EGL, else OSMesa with a message
    from emosim.sim import TrackConfig, model_and_spec, track

    track_config = TrackConfig(mode=config.mode, stop_on_fall=False)  # a bad mode fails here, not after generating
    out = Path(out_dir)
    observed = load_clip(clip_path)
    if observed.view != "full":
        raise DataError(f"{clip_path}: a {observed.view!r} clip; the loop retargets 26-joint clips to the humanoid")
    behaviour = config.behaviour or guess_behaviour(observed)
    answer = config.response_behaviour or behaviour
    from emosim.model.ensemble import Ensemble, ensemble_posterior

    perceiver = model if isinstance(model, Ensemble) else None
    if perceiver is not None:
        model = perceiver.members[0]
    if model is None:
        say(f"perceiving network: synthetic {behaviour} (cached after the first run)")
        model = synthetic_model(behaviour, progress=progress)
    if response_model is None:
        response_model = model if answer == (model.behaviour or behaviour) else synthetic_model(answer, progress=progress)
    names = model.emotion_names
    if list(response_model.emotion_names) != list(names):
        raise ConfigError(f"the perceiving network knows {names}, the answering one {response_model.emotion_names}; "
                          "expected the same emotions")

    say(f"Eq. 1: posterior of {Path(clip_path).name} ({observed.n_frames} frames, {behaviour})")
    prior = as_distribution(config.prior, names)
    seen = (ensemble_posterior(perceiver, [observed], prior) if perceiver is not None
            else emotion_posterior(model, [observed], prior))
    perceived = seen.posterior[0]
    state = respond(response_model, perceived, policy)
    pb, target = _state_pb(response_model, state, config)

    seconds = config.seconds or float(np.clip(observed.duration_s, 2.0, 10.0))
    say(f"Eq. 2: {answer} for {seconds:.1f} s from state {format_distribution(state, names, top=3)}")
    response = generate(response_model, pb, seconds, out_fps=config.sim_fps, emotion=target)
    response = response.replace(source=f"mirror {config.policy} of {Path(clip_path).name} pb=({_fmt_pb(pb, 3)})")
    response.save(out / "response.npz")
    again = emotion_posterior(response_model, [response])

    say("retargeting observed and response, tracking the response in physics")
    rcfg = RetargetConfig.fast() if config.fast_retarget else RetargetConfig()
    shown = observed.resample(config.video_fps) if observed.fps > config.video_fps else observed
    ref_obs = retarget(shown, config=rcfg)
    ref_resp = retarget(response, config=rcfg)
    ref_resp.save(out / "response_ref.npz")
    body, spec = model_and_spec(ref_resp)
    roll = track(ref_resp, track_config, model=body, spec=spec)
    upright = upright_frames(roll)  # the body on the ground after a fall is not the answer's motion
    felt = None
    if upright >= max(3, MIN_UPRIGHT_S * roll.fps):
        simulated = Clip(positions=roll.keypoints_world_m[:upright], fps=roll.fps, behaviour=answer,
                         source="mirror simulated, before any fall")
        felt = emotion_posterior(response_model, [simulated])

    say("rendering observed | response")
    policy_name = config.policy if isinstance(policy, str) else Path(config.policy).stem
    by = f" ({len(perceiver.members)} networks)" if perceiver is not None else ""
    cap_obs = f"observed {behaviour}, P(S|A){by}:\n" + format_distribution(perceived, names, top=3)
    cap_resp = (f"response ({policy_name}): {answer}\nstate {format_distribution(state, names, top=2)}\n"
                f"PB ({_fmt_pb(pb, 2)}) | {config.mode}")
    cells = [[GridCell(ref_obs.model(), ref_obs.qpos, ref_obs.fps, label=cap_obs, skeleton=ref_obs.target_positions_m),
              GridCell(body, roll.qpos, roll.fps, label=cap_resp, skeleton=ref_resp.target_positions_m[:roll.n_frames])]]
    video = render_grid(out / "mirror.mp4", cells, cell_size=config.cell_size, out_fps=config.video_fps,
                        show_progress=progress)

    summary = {
        "observed": {"file": str(clip_path), "frames": observed.n_frames, "fps": observed.fps,
                     "behaviour": behaviour, "label": observed.emotion},
        "prior": _probs(np.exp(seen.log_prior[0]), names),
        "posterior": _probs(perceived, names),
        "log_likelihood": _probs(seen.log_likelihood[0], names),
        "map": seen.labels[0],
        "temperature": seen.temperature, "pb_mode": seen.pb_mode,
        "perceived_by": perceiver.names if perceiver is not None else "one network",
        "policy": config.policy,
        "state": _probs(state, names),
        "target": target, "state_pb": config.state_pb,
        "response": {"behaviour": answer, "seconds": seconds, "pb": pb.tolist(), "clip": str(out / "response.npz"),
                     "recognised": again.labels[0], "posterior": _probs(again.posterior[0], names),
                     "matches_target": again.labels[0] == target},
        "physics": {"mode": roll.mode, "frames": ref_resp.n_frames, "frames_simulated": roll.n_frames,
                    "fell": roll.fell, "time_to_fall_s": roll.time_to_fall_s, "stop_reason": roll.stop_reason,
                    # recognised on the frames before the fall only; null when under MIN_UPRIGHT_S
                    "simulated_upright_s": upright / roll.fps,
                    "simulated_recognised": felt.labels[0] if felt is not None else None,
                    "simulated_posterior": _probs(felt.posterior[0], names) if felt is not None else None,
                    "simulated_matches_target": felt.labels[0] == target if felt is not None else None},
        "video": str(video),
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()},
    }
    atomic_write_json(out / "mirror.json", summary)
    say(f"done: {video}")
    return summary
