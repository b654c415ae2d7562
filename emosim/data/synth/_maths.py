"""Small vectorised helpers: easing, band-limited noise, seeding, smooth envelopes (rotations: `emosim.geometry`)."""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["minjerk", "smooth_noise", "keyed_rng", "soft_lower", "deg"]


def minjerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def smooth_noise(rng: np.random.Generator, t: np.ndarray, freq_hz: float, n: int = 1, k: int = 4) -> np.ndarray:
    """Band-limited noise (T, n) with unit standard deviation: `k` sinusoids around `freq_hz`.

    A sum of sinusoids is an analytic function of time, so the motion does
    not depend on the frame rate it is sampled at.
    """
    f = freq_hz * rng.uniform(0.6, 1.6, size=(k, n))
    ph = rng.uniform(0.0, 2.0 * np.pi, size=(k, n))
    amp = rng.uniform(0.5, 1.0, size=(k, n))
    amp /= np.sqrt((amp ** 2).sum(axis=0, keepdims=True) / 2.0)
    return (np.sin(2.0 * np.pi * f[None] * t[:, None, None] + ph[None]) * amp[None]).sum(axis=1)


def keyed_rng(seed: int, *keys) -> np.random.Generator:
    """A generator keyed by the seed and names (stable across runs and platforms)."""
    ints = [int(seed) & 0xFFFFFFFF] + [zlib.crc32(str(k).encode()) for k in keys]
    return np.random.default_rng(np.random.SeedSequence(ints))


def soft_lower(deficit: np.ndarray, window: int) -> np.ndarray:
    """A smooth signal >= `deficit` (T,): a max filter of `window` frames, then two box blurs.

    The two blurs together span no more than the max filter, so every blurred
    value averages values that are all >= the original at that frame.
    """
    half = window // 2
    if half < 2 or not np.any(deficit > 0):
        return deficit
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(deficit, half, mode="edge"), 2 * half + 1)
    out = windows.max(axis=1)
    b = half // 2
    kernel = np.ones(2 * b + 1) / (2 * b + 1)
    for _ in range(2):  # box * box = a triangle kernel: continuous slope
        out = np.convolve(np.pad(out, b, mode="edge"), kernel, mode="valid")
    return np.maximum(out, deficit)


def deg(x) -> np.ndarray:
    """Degrees to radians (scalars or arrays)."""
    return np.radians(x)
