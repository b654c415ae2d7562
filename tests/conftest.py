"""Shared fixtures: the real-data folder (read in place, never copied) and small clips."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS / torch thread per test process: the suite runs as `pytest -n 2` on 2 cores, and two threads
# per worker oversubscribe them (recognize on six toy clips: 10 s with one thread, 38 s with two, on a busy
# machine). Set before torch or numpy load their thread pools; an explicit setting in the environment wins.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# No progress bars: tests read the CLI's stderr (one error line on bad input), as .ci/run has it; the
# README's test command runs without that variable (a progress bar made 3 stderr lines of one error).
os.environ.setdefault("EMOSIM_NO_PROGRESS", "1")

import pytest  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    """../shared/data beside the checkout, or $EMOSIM_SHARED_DATA."""
    return Path(os.environ.get("EMOSIM_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def bandai_dir() -> Path:
    """The Bandai Namco subset; tests that need it skip when it is not beside the checkout."""
    path = shared_data_dir() / "bandai-namco-1" / "data"
    if not path.is_dir():
        pytest.skip(f"real Bandai data not found at {path} (set EMOSIM_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def short_reference_path(tmp_path_factory) -> Path:
    """A 1 s synthetic stand clip at 30 fps, retargeted (fast settings) and saved once per session."""
    from retarget import RetargetConfig, retarget

    from emosim.data.synth import synth_clip

    clip = synth_clip("pride", "stand", duration_s=1.0, fps=30.0)
    folder = tmp_path_factory.mktemp("reference")
    clip.save(folder / "pride_stand.npz")
    ref = retarget(clip, config=RetargetConfig.fast())
    return ref.save(folder / "pride_stand_ref.npz")


@pytest.fixture(scope="session")
def tiny_net():
    """A small RNNPB (three emotions, 1 s synthetic stands at 30 fps) trained once per session: Express-v0's recogniser."""
    from emosim.data.synth import synth_clip
    from emosim.model import get_preset, train

    clips = [synth_clip(e, "stand", duration_s=1.0, fps=30.0) for e in ("joy", "sadness", "fear")]
    return train(clips, get_preset("fast").with_(epochs=20, hidden=16)).model
