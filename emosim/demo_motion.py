"""One motion of the demo through retarget -> plausibility report (+ its balance rollout), cached: a worker's job.

The demo's physics stage and its contact-path table (emosim.demo_contacts) both run these.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from emosim.data.clip import Clip
from emosim.errors import DataError
from emosim.io import atomic_write_json
from emosim.model.cached import clips_digest

__all__ = ["MotionJob", "run_motion"]

_PHYSICS_CACHE_VERSION = 1  # bump when retargeting, the report or the balance controller change what it holds


@dataclasses.dataclass(frozen=True, eq=False)
class MotionJob:
    """Retarget one clip and report on it (a worker's job): the result is cached by everything that changes it."""

    name: str
    clip: Clip
    retarget: Any  # retarget.RetargetConfig
    report: Any  # emosim.evaluate.ReportConfig
    cache: bool = True

    def key(self) -> str:
        from emosim._version import __version__
        from emosim.cache import cache_key

        return cache_key("demo-physics", _PHYSICS_CACHE_VERSION, __version__, clips_digest([self.clip]), self.clip.source,
                         self.retarget.to_dict(), repr(self.report), self.name)


def run_motion(job: MotionJob):
    """(reference, PlausibilityReport, balance Rollout or None) of a job, from the cache when it ran before."""
    from retarget import Reference, retarget

    from emosim.cache import cache_dir
    from emosim.evaluate import PlausibilityReport, report_reference
    from emosim.sim import Rollout

    folder = cache_dir("demo-physics") / job.key()
    done = folder / "report.json"
    if job.cache and done.is_file():
        import json

        try:
            ref = Reference.load(folder / "reference.npz")
            report = PlausibilityReport.from_dict(json.loads(done.read_text()))
            roll = Rollout.load(folder / "balance.npz") if (folder / "balance.npz").is_file() else None
            return ref, report, roll
        except (DataError, OSError, ValueError, KeyError):
            pass  # a damaged entry: compute it again
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the retargeter's small solves: 5x less CPU on one thread than on two (measured)
    try:
        ref = retarget(job.clip, config=job.retarget)
    finally:
        torch.set_num_threads(threads)
    rollouts: dict[str, Any] = {}
    report = report_reference(ref, job.report, name=job.name, rollouts=rollouts)
    roll = rollouts.get("balance")
    ref.save(folder / "reference.npz")  # written even without `cache`: a later run may read it
    if roll is not None:
        roll.save(folder / "balance.npz")
    atomic_write_json(done, report.to_dict())  # last: marks the entry complete
    return ref, report, roll
