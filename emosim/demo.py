"""`emosim demo`: the whole pipeline on the embedded synthetic data (or a mocap folder).

synthesise (or load) -> train stand and walk RNNPBs (cached by data + config
hash) -> recognition table (Case 2) -> generate every trained PB and the
midpoints -> retarget -> track (balance, pd, assist) -> plausibility report ->
grid videos and single clips of the balance controller's physics -> plots -> one
static index.html linking everything.

Each stage is a function returning a frozen record (`DataStage`, `TrainedNet`,
`RecognitionResult`, `GenerationStage`, `PhysicsStage`, `VideoStage`); `build_page`
only formats those records. The networks' training, the physics of each motion
(retarget + report) and each video cell and clip run in `DemoConfig.workers`
processes, one torch thread each; the source clips' physics, which needs no network,
starts while the networks train. The videos draw the bodies alone by default
(`video_quality="fast"`; "full" adds shadows, the floor's reflection and
anti-aliasing at about 10x the rendering cost on a software renderer). A network,
a motion's reference, report and balance rollout, each recognition and each
rendered video are cached under $EMOSIM_CACHE keyed by everything that changes
them, so a rerun skips them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import html
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Literal, Sequence

import numpy as np

from emosim.config_check import check_choices
from emosim.constants import EMOTIONS
from emosim.data.clip import Clip
from emosim.data.metrics import emotion_features
from emosim.errors import ConfigError, DataError
from emosim.io import atomic_write_json, atomic_write_text
from emosim.demo_motion import MotionJob, run_motion
from emosim.model.cached import clips_digest, train_cached
from emosim.progress import stage

__all__ = ["DemoConfig", "DemoResult", "build_page", "run_demo", "train_cached"]

_DEMO_VERSION = 1
_VIDEO_CACHE_VERSION = 2  # bump when rendering changes (2: RenderQuality in the key; one GL context per worker)

#: The synthetic performer's takes: the networks learn from these; the others are unseen (the test).
TRAIN_TAKES: tuple[int, ...] = (0, 1)
#: Behaviours the demo trains a network for, in page order (the grid's columns).
BEHAVIOURS: tuple[str, ...] = ("stand", "walk")


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """What the demo runs.

    Attributes:
        out_dir: output folder (index.html goes there).
        data: None for the embedded synthetic data, else a folder of mocap files.
        quick: the ~1-minute version (one subject, short clips, small videos,
            trained PBs only in physics).
        seed: seed of every random step.
        cache: reuse trained networks, physics rollouts and videos from the cache ($EMOSIM_CACHE).
        workers: processes for the training, the physics and the videos (None: the CPUs this process may use,
            at most 4);
            they are spawned, so a script calling run_demo with more than one needs the
            `if __name__ == "__main__":` guard.
        clip_seconds: length of synthetic and generated clips (None: 2 s quick, 4 s full).
        emotions: the emotions of the run (at least two of emosim.constants.EMOTIONS).
        preset_changes: (setting, value) pairs changed in the fast preset (Preset.with_), e.g.
            (("epochs", 20), ("max_iterations", 20)) for a smoke run.
        video_quality: "fast" draws the bodies alone (no shadows, floor reflection or anti-aliasing; about
            10x cheaper a frame on a software renderer), "full" the model's whole look
            (emosim.render.RenderQuality).
        search: run the balance rollouts with the correction search (emosim.sim.search: at each
            failure, rewind and try corrections of the controller's targets; the body stays on its own
            actuators); slower where a motion fails, the same elsewhere. On by default: the controller
            alone loses a walk or two of the 40 in some runs (which ones differs between machines, whose
            trained networks differ in their float results); False runs it alone.
    """

    out_dir: Path = Path("renders/demo")
    data: Path | None = None
    quick: bool = False
    seed: int = 0
    cache: bool = True
    workers: int | None = None
    clip_seconds: float | None = None
    emotions: tuple[str, ...] = EMOTIONS
    preset_changes: tuple[tuple[str, Any], ...] = ()
    video_quality: Literal["fast", "full"] = "fast"
    search: bool = True

    def __post_init__(self) -> None:
        check_choices(self, {"video_quality": "demo video_quality"})
        bad = [e for e in self.emotions if e not in EMOTIONS]
        if bad or len(set(self.emotions)) < 2:
            raise ConfigError(f"demo emotions {self.emotions}: expected at least two of {', '.join(EMOTIONS)}")
        if self.workers is not None and self.workers < 1:
            raise ConfigError(f"demo workers {self.workers}: expected at least 1")
        if self.clip_seconds is not None and not 0.5 <= self.clip_seconds <= 60.0:
            raise ConfigError(f"demo clip_seconds {self.clip_seconds}: expected 0.5 to 60")

    @property
    def seconds(self) -> float:
        """Length of synthetic and generated clips."""
        if self.clip_seconds is not None:
            return float(self.clip_seconds)
        return 2.0 if self.quick else 4.0

    @property
    def sim_fps(self) -> float:
        """Frame rate at which generated clips are retargeted and tracked."""
        return 30.0 if self.quick else 60.0

    @property
    def cell_size(self) -> tuple[int, int]:
        """Grid video cell size (width, height)."""
        return (128, 96) if self.quick else (240, 180)

    @property
    def video_size(self) -> tuple[int, int]:
        """Single-clip video size (width, height)."""
        return (320, 240) if self.quick else (640, 480)

    @property
    def render_quality(self):
        """What the videos' frames draw (emosim.render.RenderQuality), from `video_quality`."""
        from emosim.render import RenderQuality

        return RenderQuality.fast() if self.video_quality == "fast" else RenderQuality()

    @property
    def test_takes(self) -> tuple[int, ...]:
        """The synthetic performer's unseen takes."""
        return (2,) if self.quick else (2, 3)

    @property
    def n_workers(self) -> int:
        """Processes for physics and videos."""
        if self.workers is not None:
            return self.workers
        try:
            cpus = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            cpus = os.cpu_count() or 1
        return max(1, min(cpus, 4))


# ---------------------------------------------------------------- utilities
def _array_digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return html.escape("" if v is None else str(v))


def _html_table(rows: Sequence[dict[str, Any]]) -> str:
    if not rows:
        return "<p>(no rows)</p>"
    keys = list(rows[0])
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(k))}</td>" for k in keys) + "</tr>" for r in rows)
    return f'<div class="wide"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _md_table(rows: Sequence[dict[str, Any]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>emosim demo</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.85em; margin: 1em 0; }}
.wide {{ overflow-x: auto; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
th {{ background: #f3f3f3; }} img, video {{ max-width: 100%; }} figure {{ margin: 1em 0; }}
figcaption {{ font-size: 0.85em; color: #555; }} .grid {{ display: flex; flex-wrap: wrap; gap: 1em; }}
.grid figure {{ flex: 1 1 300px; }} code {{ background: #f3f3f3; padding: 0 0.2em; }}
</style></head><body>
<h1>emosim demo</h1>
<p>Data: {data}. {mode} run, seed {seed}. Generated {when} in {seconds:.0f} s.
Pipeline: clip (T, 26, 3) &rarr; RNNPB &rarr; clip &rarr; retarget &rarr; reference qpos &rarr; physics (balance controller) &rarr; report / video.</p>
{sections}
<p id="media-status" data-state="pending">Checking that every image and video loads&hellip;</p>
<script>
// Marks the page with how many images and videos loaded; tests read data-state.
window.addEventListener("load", function () {{
  var imgs = Array.from(document.images), vids = Array.from(document.querySelectorAll("video"));
  var failed = imgs.filter(function (i) {{ return !(i.complete && i.naturalWidth > 0); }}).map(function (i) {{ return i.src; }});
  var pending = vids.length;
  function done() {{
    var el = document.getElementById("media-status");
    el.dataset.state = failed.length ? "failed" : "ok";
    el.dataset.failed = failed.join(" ");
    el.textContent = (imgs.length - failed.filter(function (f) {{ return !f.endsWith(".mp4"); }}).length) + " of " + imgs.length +
      " images and " + (vids.length - failed.filter(function (f) {{ return f.endsWith(".mp4"); }}).length) + " of " + vids.length + " videos loaded";
  }}
  if (!pending) {{ done(); return; }}
  vids.forEach(function (v) {{
    function settle(ok) {{ if (v.dataset.settled) return; v.dataset.settled = "1"; if (!ok) failed.push(v.currentSrc || v.src); if (--pending === 0) done(); }}
    if (v.readyState >= 1) {{ settle(v.videoWidth > 0); return; }}
    v.addEventListener("loadedmetadata", function () {{ settle(v.videoWidth > 0); }});
    v.addEventListener("error", function () {{ settle(false); }});
    v.load();
  }});
}});
</script>
</body></html>
"""


def _outcome(roll) -> str:
    """A rollout's outcome in a few words: completed, or what stopped it."""
    if roll.completed:
        return "completed"
    if roll.fell:
        from emosim.sim.fall import fall_summary

        return f"fell {fall_summary(roll)['fall_direction']} at {roll.time_to_fall_s:.1f} s"
    return roll.stop_reason


def _figure(src: str, caption: str, video: bool = False) -> str:
    media = (f'<video src="{html.escape(src)}" controls loop muted playsinline></video>' if video
             else f'<img src="{html.escape(src)}" alt="{html.escape(caption)}">')
    return f"<figure>{media}<figcaption>{html.escape(caption)}</figcaption></figure>"


# ------------------------------------------------------- worker processes
def _timed_call(fn: Callable[[Any], Any], item: Any) -> tuple[Any, float]:
    start = time.process_time()
    result = fn(item)
    return result, time.process_time() - start


def _worker_init() -> None:
    """One thread per worker process: the pool already fills the cores."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    import torch

    torch.set_num_threads(1)


class _Pool:
    """Runs independent jobs in worker processes (inline with one worker) and sums the workers' CPU seconds.

    `map` has the builtin's signature and keeps the order of its items; `submit` starts one job now and
    returns a `_Pending` whose `result()` waits for it (a job's CPU seconds count when its result is taken).
    """

    def __init__(self, workers: int):
        self.workers = workers
        self.worker_cpu_s = 0.0
        self._executor: ProcessPoolExecutor | None = None

    def _started(self) -> ProcessPoolExecutor:
        if self._executor is None:
            import multiprocessing

            # spawn, not fork: the parent holds torch's thread pool and GL state, which do not survive a fork.
            self._executor = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_worker_init)
        return self._executor

    def submit(self, fn: Callable[[Any], Any], item: Any) -> "_Pending":
        """Start fn(item) in a worker (with one worker: run it when its result is asked for, here)."""
        if self.workers <= 1:
            return _Pending(self, call=lambda: fn(item))
        return _Pending(self, future=self._started().submit(_timed_call, fn, item))

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        items = list(items)
        if len(items) <= 1:
            return iter([fn(x) for x in items])
        pending = [self.submit(fn, x) for x in items]
        return iter([p.result() for p in pending])

    def close(self) -> None:
        """Stop the workers; jobs not yet started are dropped (after an error, the run stops without them)."""
        if self._executor is not None:
            self._executor.shutdown(cancel_futures=True)
            self._executor = None


class _Pending:
    """A job started by `_Pool.submit`: `result()` waits for it once and adds its CPU seconds to the pool's."""

    _UNSET = object()

    def __init__(self, pool: _Pool, future=None, call: Callable[[], Any] | None = None):
        self._pool, self._future, self._call, self._value = pool, future, call, self._UNSET

    def result(self) -> Any:
        if self._value is self._UNSET:
            if self._future is None:
                self._value = self._call()
            else:
                self._value, cpu = self._future.result()
                self._pool.worker_cpu_s += cpu
        return self._value


@dataclasses.dataclass(frozen=True)
class StageTime:
    """How long a stage took: wall seconds, this process's CPU seconds and its workers' CPU seconds."""

    stage: str
    wall_s: float
    cpu_s: float
    workers_cpu_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "wall_s": self.wall_s, "cpu_s": self.cpu_s, "workers_cpu_s": self.workers_cpu_s}


class _Clock:
    """Times each stage (wall and CPU, `time.process_time`, plus the pool's workers) and logs it."""

    def __init__(self, pool: _Pool):
        self.pool = pool
        self.times: list[StageTime] = []

    def run(self, name: str, fn: Callable[[], Any]) -> Any:
        wall, cpu, workers = time.perf_counter(), time.process_time(), self.pool.worker_cpu_s
        result = fn()
        t = StageTime(name, round(time.perf_counter() - wall, 2), round(time.process_time() - cpu, 2),
                      round(self.pool.worker_cpu_s - workers, 2))
        self.times.append(t)
        stage(f"    {name}: {t.wall_s:.1f} s wall, {t.cpu_s:.1f} s CPU here + {t.workers_cpu_s:.1f} s in workers")
        return result


# ------------------------------------------------------------------ records
@dataclasses.dataclass(frozen=True, eq=False)
class DataStage:
    """The clips the demo runs on.

    Attributes:
        train, test: full-body clips the networks learn from, and the held-out ones.
        kinect_train, kinect_test: the upper-body Kinect-like clips (synthetic data only).
        feature_rows: per-clip features (data_features.md).
        source_strip: the source-walk strip image, or None if there are no walks.
    """

    train: tuple[Clip, ...]
    test: tuple[Clip, ...]
    kinect_train: tuple[Clip, ...]
    kinect_test: tuple[Clip, ...]
    feature_rows: tuple[dict[str, Any], ...]
    source_strip: str | None


@dataclasses.dataclass(frozen=True, eq=False)
class TrainedNet:
    """A network of the demo and how it was obtained (summary.json "training")."""

    name: str
    net: Any
    cached: bool
    checkpoint: str
    train_seconds: float
    final_loss: float | None
    min_pb_distance: float | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {"cached": self.cached, "checkpoint": self.checkpoint, "train_seconds": self.train_seconds,
               "final_loss": self.final_loss}
        if self.min_pb_distance is not None:
            out["min_pb_distance"] = self.min_pb_distance
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class TrainingStage:
    """The behaviour networks (those with at least two emotions) and the upper-body one (synthetic data)."""

    behaviours: dict[str, TrainedNet]
    upper: TrainedNet | None

    def to_dict(self) -> dict[str, Any]:
        out = {b: t.to_dict() for b, t in self.behaviours.items()}
        if self.upper is not None:
            out["upper"] = self.upper.to_dict()
        return out


@dataclasses.dataclass(frozen=True)
class RecognitionResult:
    """Case 2 on one set of unseen clips: Table 2 (files `stem`.csv/.md/.png) and the PB space plot."""

    stem: str
    title: str
    accuracy: float
    iterations_mean: float
    labels: tuple[str, ...]
    truth: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"title": self.title, "accuracy": self.accuracy, "iterations_mean": self.iterations_mean,
                "labels": list(self.labels), "truth": list(self.truth)}


@dataclasses.dataclass(frozen=True, eq=False)
class GeneratedMotion:
    """A clip generated from one PB target of a behaviour's network (saved as generated/<behaviour>_<name>.npz)."""

    behaviour: str
    target: Any  # emosim.model.PBTarget
    clip: Clip


@dataclasses.dataclass(frozen=True, eq=False)
class GenerationStage:
    motions: tuple[GeneratedMotion, ...]
    feature_rows: tuple[dict[str, Any], ...]


Origin = Literal["generated", "source"]


@dataclasses.dataclass(frozen=True, eq=False)
class MotionPhysics:
    """One motion in physics: its reference, its plausibility report and the balance controller's rollout.

    Attributes:
        origin: "generated" (from a PB target) or "source" (a training clip).
        behaviour: stand or walk.
        name: the PB target's name (an emotion, "a+b") or the source clip's emotion.
        kind: the PB target's kind ("trained", "midpoint", "mixture"); None for a source.
        pb: the PB point (generated) or None.
    """

    origin: Origin
    behaviour: str
    name: str
    kind: str | None
    pb: np.ndarray | None
    reference: Any  # retarget.Reference
    report: Any  # emosim.evaluate.PlausibilityReport
    balance: Any  # emosim.sim.Rollout


@dataclasses.dataclass(frozen=True, eq=False)
class PhysicsStage:
    """Every motion in physics, in report order, the page's table and plot, and the contact-path comparison."""

    motions: tuple[MotionPhysics, ...]
    key_rows: tuple[dict[str, Any], ...]
    bars_figure: str | None
    contact: Any  # emosim.demo_contacts.ContactPath or None (no walk network)

    def find(self, origin: Origin, behaviour: str, name: str) -> MotionPhysics | None:
        return next((m for m in self.motions if (m.origin, m.behaviour, m.name) == (origin, behaviour, name)), None)


@dataclasses.dataclass(frozen=True)
class Video:
    file: str
    caption: str


@dataclasses.dataclass(frozen=True)
class VideoStage:
    videos: tuple[Video, ...]


@dataclasses.dataclass(frozen=True, eq=False)
class DemoResult:
    """Everything the page shows."""

    config: DemoConfig
    data: DataStage
    training: TrainingStage
    recognition: tuple[RecognitionResult, ...]
    generation: GenerationStage
    physics: PhysicsStage
    videos: VideoStage
    times: tuple[StageTime, ...]


# ------------------------------------------------------------------- stages
def _load_data(config: DemoConfig) -> tuple[list[Clip], list[Clip], list[Clip]]:
    """(train clips, held-out clips, kinect train+test clips) for the demo."""
    if config.data is None:
        from emosim.data.synth import synth_clip, synth_kinect_clip

        # One performer, as in the paper's personalised setting; unseen takes are the test.
        make = lambda takes: [synth_clip(e, b, subject="s2", take=k, seed=config.seed, duration_s=config.seconds)  # noqa: E731
                              for b in ("walk", "stand") for e in config.emotions for k in takes]
        train, test = make(TRAIN_TAKES), make(config.test_takes)
        kinect = [synth_kinect_clip(e, "stand", subject="s2", take=k, seed=config.seed, duration_s=config.seconds)
                  for e in config.emotions for k in TRAIN_TAKES + config.test_takes]
        return train, test, kinect
    from emosim.data.dataset import Dataset

    clips = [c for c in Dataset.from_dir(config.data, pattern="**/*") if c.emotion in config.emotions
             and c.behaviour in BEHAVIOURS and c.view == "full"]
    if not clips:
        raise DataError(f"{config.data}: no 26-joint clips labelled with one of {', '.join(config.emotions)} and stand/walk")
    train, test = [], []
    for key in sorted({(c.behaviour, c.emotion) for c in clips}):
        group = sorted((c for c in clips if (c.behaviour, c.emotion) == key), key=lambda c: c.take)
        if len(group) > 1:
            train += group[:-1]
            test.append(group[-1])
        else:
            train += group
    return train, test, []


def data_stage(config: DemoConfig, out: Path) -> DataStage:
    """Load or synthesise the clips; write data_features.md and the source-walk strip."""
    from emosim.plots import plot_skeleton_strip

    train, test, kinect = _load_data(config)
    rows = tuple({"behaviour": c.behaviour, "emotion": c.emotion, "take": c.take, "held_out": held_out,
                  **{k: round(v, 3) for k, v in emotion_features(c).items()}}
                 for clips, held_out in ((train, False), (test, True)) for c in clips)
    atomic_write_text(out / "data_features.md", _md_table(rows))
    firsts = [next(c for c in train if c.behaviour == "walk" and c.emotion == e) for e in config.emotions
              if any(c.behaviour == "walk" and c.emotion == e for c in train)]
    strip = None
    if firsts:
        strip = "source_walks.png"
        plot_skeleton_strip(firsts, out / strip)
    return DataStage(tuple(train), tuple(test), tuple(c for c in kinect if c.take in TRAIN_TAKES),
                     tuple(c for c in kinect if c.take not in TRAIN_TAKES), rows, strip)


def _preset(config: DemoConfig):
    from emosim.model import get_preset

    return get_preset("fast").with_(**dict(config.preset_changes))


@dataclasses.dataclass(frozen=True, eq=False)
class TrainJob:
    """Train (or load from the cache) one of the demo's networks: a worker's job."""

    name: str
    clips: tuple[Clip, ...]
    preset: Any  # emosim.model.Preset
    view: str | None
    use_cache: bool

    def run(self) -> dict[str, Any]:
        """train_cached's info (the checkpoint holds the network)."""
        return train_cached(list(self.clips), self.preset, view=self.view, use_cache=self.use_cache,
                            name=f"demo_{self.name}")[1]


def _train_job(job: TrainJob) -> dict[str, Any]:
    return job.run()


def start_training(config: DemoConfig, data: DataStage, pool: _Pool) -> list[tuple[TrainJob, "_Pending"]]:
    """Start the demo's networks in the pool: one RNNPB per behaviour with at least two emotions, and the
    upper-body one on the Kinect clips (synthetic data), each trained or read from the cache."""
    preset = _preset(config)
    jobs = [TrainJob(b, tuple(c for c in data.train if c.behaviour == b), preset, None, config.cache)
            for b in _network_behaviours(data)]
    if data.kinect_train:
        jobs.append(TrainJob("upper", data.kinect_train, preset, "upper", config.cache))
    return [(job, pool.submit(_train_job, job)) for job in jobs]


def training_stage(config: DemoConfig, data: DataStage, pool: _Pool,
                   started: list[tuple[TrainJob, "_Pending"]] | None = None) -> TrainingStage:
    """The networks `start_training` started (None: started here), loaded from their checkpoints.

    They train side by side in the pool, one torch thread each: the same weights as on more threads, bit
    for bit, for a fifth of the CPU (measured; tests/test_demo.py checks the weights)."""
    from emosim.model.checkpoint import load_checkpoint

    nets = {}
    for job, pending in start_training(config, data, pool) if started is None else started:
        info = pending.result()
        net, _ = load_checkpoint(info["checkpoint"])
        nets[job.name] = TrainedNet(job.name, net, bool(info["cached"]), str(info["checkpoint"]),
                                    float(info["train_seconds"]),
                                    None if info["final_loss"] is None else float(info["final_loss"]),
                                    float(net.min_pb_distance()) if job.view is None else None)
    upper = nets.pop("upper", None)
    return TrainingStage(nets, upper)


def _recognize_cached(trained: TrainedNet, clips: Sequence[Clip], use_cache: bool):
    """Batch recognition of `clips` by the network, from the cache when this network recognised these clips before."""
    from emosim.cache import cache_dir, cache_key
    from emosim.io import atomic_save_npz
    from emosim.model import recognize
    from emosim.model.recognize import Recognition

    key = cache_key("demo-recognition", _DEMO_VERSION, Path(trained.checkpoint).name, clips_digest(list(clips)))
    path = cache_dir("demo-recognition") / f"{trained.name}_{key}.npz"
    arrays = ("pb", "rho", "distances", "confidence", "iterations", "converged")
    if use_cache and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return Recognition(labels=[str(v) for v in z["labels"]], emotions=[str(v) for v in z["emotions"]],
                                   **{name: z[name] for name in arrays})
        except (OSError, ValueError, KeyError):
            pass  # a damaged entry: recognise again
    rec = recognize(trained.net, clips)
    atomic_save_npz(path, labels=np.array(rec.labels), emotions=np.array(rec.emotions),
                    **{name: getattr(rec, name) for name in arrays})
    return rec


def recognition_stage(config: DemoConfig, out: Path, data: DataStage,
                      training: TrainingStage) -> tuple[RecognitionResult, ...]:
    """Case 2: recognise the unseen clips; write Table 2 (csv, md, png) and the PB space of each case."""
    from emosim.model.case_studies import table_csv, table_markdown
    from emosim.plots import plot_distance_table, plot_pb_space
    from emosim.model.recognize import distance_table

    if training.upper is not None:
        cases = [("upper-body stand (Kinect-like, 30 Hz)", training.upper, data.kinect_test, "table2")]
    else:
        cases = [(f"{b} (held-out takes)", t, [c for c in data.test if c.behaviour == b], f"table2_{b}")
                 for b, t in training.behaviours.items() if any(c.behaviour == b for c in data.test)]
    results = []
    for title, trained, clips, stem in cases:
        net = trained.net
        rec = _recognize_cached(trained, clips, config.cache)
        truth = [c.emotion for c in clips]
        names, table = distance_table(net, rec, truth)
        atomic_write_text(out / f"{stem}.csv", table_csv(names, table))
        atomic_write_text(out / f"{stem}.md", table_markdown(names, table, title))
        plot_distance_table(names, table, out / f"{stem}.png", title)
        plot_pb_space(net, out / f"{stem}_pb_space.png", rec.pb, rec.labels)
        results.append(RecognitionResult(stem, title, rec.accuracy(truth), float(rec.iterations.mean()),
                                         tuple(rec.labels), tuple(truth)))
    return tuple(results)


def generation_stage(config: DemoConfig, out: Path, training: TrainingStage) -> GenerationStage:
    """Generate every trained PB and every midpoint of each behaviour network; save them under generated/."""
    from emosim.model import generate, pb_points

    motions = []
    for behaviour, trained in training.behaviours.items():
        net = trained.net
        for target in pb_points(net, "trained") + pb_points(net, "midpoints"):
            pb = target.pb
            clip = generate(net, pb, config.seconds, out_fps=config.sim_fps)
            clip = clip.replace(source=f"rnnpb {behaviour} {target.name} pb=({pb[0]:.3f}, {pb[1]:.3f})")
            clip.save(out / "generated" / f"{behaviour}_{target.name}.npz")
            motions.append(GeneratedMotion(behaviour, target, clip))
    rows = tuple({"behaviour": m.behaviour, "pb_point": m.target.name, "pb": f"({m.target.pb[0]:.2f}, {m.target.pb[1]:.2f})",
                  **{k: round(v, 3) for k, v in emotion_features(m.clip).items()}} for m in motions)
    atomic_write_text(out / "generated_features.md", _md_table(rows))
    return GenerationStage(tuple(motions), rows)


def _network_behaviours(data: DataStage) -> tuple[str, ...]:
    """The behaviours the demo trains a network for: those with clips of at least two emotions."""
    return tuple(b for b in BEHAVIOURS if len({c.emotion for c in data.train if c.behaviour == b}) >= 2)


#: SearchConfig.budget_s of the demo's search: simulated seconds of candidates per pass (the anger walk
#: of the trained PB, the one the controller alone loses on this project's machine, used 85 s in all).
DEMO_SEARCH_BUDGET_S = 120.0


def _physics_settings(config: DemoConfig):
    """(retarget.RetargetConfig, emosim.evaluate.ReportConfig) of the demo's physics."""
    from retarget import RetargetConfig

    from emosim.evaluate import ReportConfig
    from emosim.sim import TrackConfig
    from emosim.sim.search import SearchConfig

    rcfg = RetargetConfig.fast() if config.quick else RetargetConfig()
    # Whole rollouts (not stopped at a fall), so the videos show what happened.
    track = TrackConfig(stop_on_fall=False)
    if config.search:  # ReportConfig runs the search in its balance mode only
        # A third of the default budget: a walk no correction saves costs at most ~1 min per pass here.
        track = track.replace(mode="balance", search=SearchConfig(budget_s=DEMO_SEARCH_BUDGET_S))
    report_config = ReportConfig(modes=("balance", "pd") if config.quick else ("balance", "pd", "assist"),
                                 self_collision=not config.quick, track=track)
    return rcfg, report_config


Spec = tuple[Origin, str, str, "str | None", "np.ndarray | None"]  # origin, behaviour, name, kind, pb


def start_source_physics(config: DemoConfig, data: DataStage, pool: _Pool) -> list[tuple[Spec, "_Pending"]]:
    """Start the physics of each behaviour's source clips (one per emotion) in the pool: they need no network,
    so they run while the networks train; `physics_stage` takes their results."""
    rcfg, report_config = _physics_settings(config)
    started = []
    for behaviour in ("walk",) if config.quick else _network_behaviours(data):
        for e in config.emotions:
            src = next((c for c in data.train if c.behaviour == behaviour and c.emotion == e), None)
            if src is None:
                continue
            src = src.resample(config.sim_fps) if src.fps > config.sim_fps else src
            job = MotionJob(f"{behaviour} {e} (source)", src, rcfg, report_config, config.cache)
            started.append((("source", behaviour, e, None, None), pool.submit(run_motion, job)))
    return started


def physics_stage(config: DemoConfig, out: Path, data: DataStage, training: TrainingStage,
                  generation: GenerationStage, pool: _Pool,
                  sources: list[tuple[Spec, "_Pending"]] | None = None) -> PhysicsStage:
    """Retarget + track + report every generated motion (midpoints only in the full run) and each source clip
    (`sources`: as `start_source_physics` started them; None: started here); write plausibility.json / .md,
    the per-emotion walk plot and the contact-path comparison."""
    from emosim.evaluate import report_markdown
    from emosim.plots import plot_feature_bars

    rcfg, report_config = _physics_settings(config)
    if sources is None:
        sources = start_source_physics(config, data, pool)
    started: list[tuple[Spec, _Pending]] = []
    for m in generation.motions:
        if m.target.kind == "trained" or not config.quick:
            job = MotionJob(f"{m.behaviour} {m.target.name}", m.clip, rcfg, report_config, config.cache)
            started.append((("generated", m.behaviour, m.target.name, m.target.kind, m.target.pb),
                            pool.submit(run_motion, job)))
    started += sources
    motions = tuple(MotionPhysics(origin, behaviour, name, kind, pb, *pending.result())
                    for (origin, behaviour, name, kind, pb), pending in started)
    reports = [m.report for m in motions]
    atomic_write_json(out / "plausibility.json", [r.to_dict() for r in reports])
    atomic_write_text(out / "plausibility.md", report_markdown(reports))

    bars = {}
    for m in motions:
        if m.origin == "generated" and m.kind == "trained" and m.behaviour == "walk":
            r = m.report
            bars[m.name] = {
                "balance root-relative MPJPE (mm)": r.balance.mpjpe_root_relative_mm,
                "required residual (BW)": r.reference.required_residual_bw_mean,
                "pd time to fall (s)": r.pd.time_to_fall_s if r.pd.fell else r.duration_s,
                "foot skate (cm/s)": r.reference.foot_skate_cm_s_mean,
            }
    if bars:
        plot_feature_bars(bars, out / "plausibility_walk.png", title="generated walks: plausibility per emotion")
    key_rows = tuple({"motion": r.name, "balance": r.balance.stop_reason,
                      "balance_mpjpe_mm": r.balance.mpjpe_mm,
                      "balance_root_rel_mm": r.balance.mpjpe_root_relative_mm}
                     | ({"balance_search_candidates": r.balance.search_candidates,
                         "balance_search_settings": r.balance.search_settings or "-"} if config.search else {})
                     | {"required_residual_bw": r.reference.required_residual_bw_mean,
                        "pd": r.pd.stop_reason,
                        "assist": r.assist.stop_reason if r.assist else None,
                        "assist_force_bw": r.assist.external_force_bw_mean if r.assist else None,
                        "ref_root_residual_bw": r.reference.root_residual_force_bw_mean,
                        "ref_foot_skate_cm_s": r.reference.foot_skate_cm_s_mean,
                        "ref_penetration_mm_max": r.reference.penetration_mm_max,
                        "ref_joint_limit_frac": r.reference.joint_limit_violation_frac}
                     for r in reports)
    contact = None
    if "walk" in training.behaviours:  # issue 13: the contact path on / off beside each other, and a foot-trace plot
        from emosim.demo_contacts import contact_path

        walks = {m.name: m for m in motions if m.origin == "generated" and m.behaviour == "walk" and m.kind == "trained"}
        contact = contact_path(out, training.behaviours["walk"].net, config.seconds, config.sim_fps,
                               {n: m.report.reference for n, m in walks.items()},
                               {m.target.name: m.clip for m in generation.motions if m.behaviour == "walk"},
                               list(data.train), rcfg, pool.map, use_cache=config.cache)
    return PhysicsStage(motions, key_rows, "plausibility_walk.png" if bars else None, contact)


@dataclasses.dataclass(frozen=True, eq=False)
class SingleVideoJob:
    """Render one motion's balance rollout beside its skeleton ghost to `path` (a worker's job)."""

    path: Path
    model: Any  # mujoco.MjModel
    qpos: np.ndarray
    fps: float
    size: tuple[int, int]
    skeleton: np.ndarray
    caption: str
    quality: Any  # emosim.render.RenderQuality


def render_single(job: SingleVideoJob) -> Path:
    from emosim.render import render_video

    return render_video(job.path, job.model, job.qpos, fps=job.fps, width=job.size[0], height=job.size[1],
                        skeleton=job.skeleton, ghost_offset_m=(0.0, -0.9, 0.0), captions=job.caption,
                        quality=job.quality, show_progress=False)


def _render_job(job: Any) -> Any:
    """A video stage job in a worker: a single clip (its path) or a grid cell (its frames)."""
    from emosim.render import render_cell

    return render_single(job) if isinstance(job, SingleVideoJob) else render_cell(job)


def _video_cache_path(path: Path, key_items: Sequence[Any]) -> Path:
    """Where the cache keeps the video `path` made from `key_items` (everything that changes its frames)."""
    from emosim.cache import cache_dir, cache_key

    return cache_dir("demo-videos") / f"{path.stem}_{cache_key('demo-video', _VIDEO_CACHE_VERSION, *key_items)}{path.suffix}"


def _copy_atomic(src: Path, dst: Path) -> None:
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def _motion_digest(m: MotionPhysics) -> str:
    ref = m.reference
    return _array_digest(m.balance.qpos, ref.target_positions_m, ref.bone_scales, ref.body_pos_m, ref.site_pos_m)


def video_stage(config: DemoConfig, out: Path, physics: PhysicsStage, pool: _Pool) -> VideoStage:
    """Grid videos (rows emotions, columns stand / walk; the midpoint walks) and single clips of the balance
    controller's rollouts, with the skeleton ghost beside; every grid cell and clip not in the cache is
    rendered in one pass over the pool (single clips first: they take longest)."""
    from emosim.render import GridCell, plan_grid

    quality = config.render_quality
    videos: list[Video] = []
    plans: list[tuple[Any, Path]] = []  # GridPlan, its cache path

    def cell(m: MotionPhysics | None) -> GridCell | None:
        if m is None or m.balance is None:
            return None
        ref, roll = m.reference, m.balance
        return GridCell(ref.model(), roll.qpos, ref.fps, label=f"{m.name} {m.behaviour} | {_outcome(roll)}",
                        skeleton=ref.target_positions_m[:roll.n_frames])

    def grid(file: str, motions: list[list[MotionPhysics | None]]) -> None:
        rows = [[cell(m) for m in row] for row in motions]
        key = [[(_motion_digest(m), c.label, c.fps) if c is not None else None for m, c in zip(mr, cr)]
               for mr, cr in zip(motions, rows)]
        cached = _video_cache_path(out / file, [key, config.cell_size, quality.to_dict()])
        if config.cache and cached.is_file():
            _copy_atomic(cached, out / file)
        else:
            plans.append((plan_grid(out / file, rows, cell_size=config.cell_size, quality=quality), cached))

    rows_gen = [[physics.find("generated", b, e) for b in BEHAVIOURS] for e in config.emotions]
    if any(cell(m) for r in rows_gen for m in r):
        grid("grid_trained.mp4", rows_gen)
        videos.append(Video("grid_trained.mp4", "Generated from each trained PB, executed in physics by the balance "
                                                "controller: rows emotions, columns stand / walk (skeleton ghost "
                                                "beside, outcome in the label)"))
    if not config.quick:
        mids = [m for m in physics.motions if m.origin == "generated" and m.kind == "midpoint" and m.behaviour == "walk"]
        if mids:
            grid("grid_midpoints_walk.mp4", [[m] for m in mids])
            videos.append(Video("grid_midpoints_walk.mp4",
                                "Walks generated from the ten PB midpoints ('interval' emotions), in physics"))

    singles: list[tuple[MotionPhysics, str, str, str]] = []  # motion, stem, caption, note
    for e in config.emotions[:1] if config.quick else config.emotions:
        m = physics.find("generated", "walk", e)
        if m is not None and m.balance is not None:
            singles.append((m, f"walk_{e}_balance", f"{e} walk | PB ({m.pb[0]:.2f}, {m.pb[1]:.2f})",
                            f"Generated {e} walk"))
    # The mocap the network learned from, in the same physics: what a physically sound walk looks like.
    e = config.emotions[0]
    m = physics.find("source", "walk", e)
    if m is not None and m.balance is not None:
        singles.append((m, f"source_walk_{e}_balance", f"{e} walk | source clip", f"Source {e} walk (training clip)"))
    todo, made = [], []
    for m, stem, caption, note in singles:
        roll = m.balance
        roll.save(out / f"{stem}_rollout.npz")  # what the video shows, frame by frame
        job = SingleVideoJob(out / f"{stem}.mp4", m.reference.model(), roll.qpos, m.reference.fps, config.video_size,
                             m.reference.target_positions_m[:roll.n_frames], f"{caption} | balance: {_outcome(roll)}",
                             quality)
        cached = _video_cache_path(job.path, [_motion_digest(m), job.caption, job.fps, job.size, quality.to_dict()])
        if config.cache and cached.is_file():
            _copy_atomic(cached, job.path)
        else:
            todo.append(job)
            made.append(cached)
        videos.append(Video(f"{stem}.mp4", f"{note} executed in physics by the balance controller ({_outcome(roll)}), "
                                           "skeleton ghost beside"))
    results = iter(pool.map(_render_job, todo + [job for plan, _ in plans for job in plan.jobs]))
    for cached in made:
        _copy_atomic(next(results), cached)
    for plan, cached in plans:
        plan.write([next(results) for _ in plan.jobs])
        _copy_atomic(plan.path, cached)
    return VideoStage(tuple(videos))


# ------------------------------------------------------------------- page
def build_page(result: DemoResult, seconds: float, when: str) -> str:
    """The report page (index.html) of a demo run: formats the stage records, computes nothing."""
    from emosim.demo_contacts import contact_section_html

    config = result.config
    sections: list[str] = []
    if result.data.source_strip is not None:
        sections.append("<h2>1. Source motion</h2>"
                        + _figure(result.data.source_strip, "Source walks, one row per emotion (the 26-point avatar)")
                        + "<p>Per-clip features: <a href=\"data_features.md\">data_features.md</a></p>")
    sections.append("<h2>2. Recognition (Case 2)</h2>" + "".join(
        f"<h3>{html.escape(r.title)}: accuracy {r.accuracy:.0%} over {len(r.truth)} unseen clips, "
        f"{r.iterations_mean:.0f} iterations on average</h3>"
        + '<div class="grid">' + _figure(f"{r.stem}.png", "Table 2: PB distance, rows trained, columns recognised")
        + _figure(f"{r.stem}_pb_space.png", "PB space: o trained, x midpoints, ^ recognised") + "</div>"
        + f'<p><a href="{r.stem}.csv">{r.stem}.csv</a> · <a href="{r.stem}.md">{r.stem}.md</a></p>'
        for r in result.recognition))
    sections.append("<h2>3. Generation</h2><p>Features of every generated clip (trained PBs and midpoints):</p>"
                    + _html_table(result.generation.feature_rows))
    physics = result.physics
    sections.append("<h2>4. Physical plausibility</h2><p>Generated motions (RNNPB) and their source mocap side by side. "
                    "<em>balance</em>: the humanoid executes the motion on its own actuators (inverse-dynamics balance "
                    "controller, no force on the body"
                    + ("; run with the correction search: at each failure the rollout rewound and tried corrections "
                       "of the controller's targets, the body still on its own actuators" if config.search else "")
                    + "); <em>completed</em> means it reached the end without falling and "
                    "kept the root-relative error under 100 mm over every second. <em>required residual</em>: the outside "
                    "force the reference itself needs, by the contact QP. Full report: "
                    "<a href=\"plausibility.md\">plausibility.md</a>, <a href=\"plausibility.json\">plausibility.json</a>.</p>"
                    + (_figure(physics.bars_figure, "Generated walks, per emotion") if physics.bars_figure else "")
                    + _html_table(physics.key_rows))
    if physics.contact is not None:
        sections.append(contact_section_html(physics.contact, _html_table, _figure))
    sections.append("<h2>5. Videos</h2>" + "".join(_figure(v.file, v.caption, video=True) for v in result.videos.videos))
    sections.append("<h2>Timings</h2>" + _html_table([{"stage": t.stage, "seconds": t.wall_s} for t in result.times]))
    return _PAGE.format(data=html.escape(_data_label(config)), mode="Quick" if config.quick else "Full",
                        seed=config.seed, when=when, seconds=seconds, sections="\n".join(sections))


def _data_label(config: DemoConfig) -> str:
    return str(config.data or "embedded synthetic")


def _summary(result: DemoResult) -> dict[str, Any]:
    """summary.json: what ran, the training and recognition figures, the stage times and the videos."""
    config = result.config
    return {"quick": config.quick, "seed": config.seed, "data": _data_label(config),
            "training": result.training.to_dict(),
            "recognition": {r.stem: r.to_dict() for r in result.recognition},
            "timings_s": {t.stage: t.wall_s for t in result.times},
            "stage_times": [t.to_dict() for t in result.times],
            "workers": config.n_workers,
            "videos": [v.file for v in result.videos.videos]}


def run_demo(config: DemoConfig = DemoConfig()) -> Path:
    """Run every stage; returns the path of index.html.

    The cache entries are keyed by the inputs and settings of each step and by emosim's version and
    the cache versions above (bump them when retargeting, the report, the controller or rendering
    change what an entry holds); `DemoConfig(cache=False)` (`--no-cache`) recomputes everything.
    """
    start = time.perf_counter()
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pool = _Pool(config.n_workers)
    clock = _Clock(pool)
    n_stages = 8
    import torch

    threads = torch.get_num_threads()
    # One thread here too (as in the workers): the demo's networks are small, and one thread gives the same
    # weights and recognitions bit for bit as two, for a fifth of the CPU (measured on 2 cores).
    torch.set_num_threads(1)
    try:
        stage(f"1/{n_stages} data: " + ("synthesising emotional stand/walk clips" if config.data is None
                                         else f"loading {config.data}"))
        data = clock.run("data", lambda: data_stage(config, out))
        stage(f"    {len(data.train)} training clips, {len(data.test)} held-out clips")
        stage(f"2/{n_stages} learning mode: one RNNPB per behaviour (fast preset; cached)")
        networks = start_training(config, data, pool)
        # The source clips' physics needs no network: it starts now, in the workers the training leaves free.
        sources = start_source_physics(config, data, pool)
        training = clock.run("training", lambda: training_stage(config, data, pool, networks))
        stage(f"3/{n_stages} recognition mode (Case 2: PB distances between trained and recognised emotions)")
        recognition = clock.run("recognition", lambda: recognition_stage(config, out, data, training))
        stage(f"4/{n_stages} generation mode: every trained PB and the midpoints")
        generation = clock.run("generation", lambda: generation_stage(config, out, training))
        stage(f"5/{n_stages} retarget + track (balance, pd, assist) + plausibility report ({pool.workers} workers)")
        physics = clock.run("physics", lambda: physics_stage(config, out, data, training, generation, pool, sources))
        stage(f"6/{n_stages} videos: grid (rows emotions, columns stand / walk) and single clips, in physics")
        videos = clock.run("videos", lambda: video_stage(config, out, physics, pool))
    finally:
        pool.close()
        torch.set_num_threads(threads)
    stage(f"7/{n_stages} summary")
    result = DemoResult(config, data, training, recognition, generation, physics, videos, tuple(clock.times))
    atomic_write_json(out / "summary.json", _summary(result))
    atomic_write_json(out / "config.json", {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(config).items()})
    stage(f"8/{n_stages} report page")
    index = out / "index.html"
    atomic_write_text(index, build_page(result, time.perf_counter() - start, time.strftime("%Y-%m-%d %H:%M:%S")))
    stage(f"done in {time.perf_counter() - start:.0f} s: {index}")
    return index
