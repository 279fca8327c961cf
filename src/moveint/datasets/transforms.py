"""Per-frame transforms of PROTOCOL.md §2: velocities and resampling."""

from __future__ import annotations

import numpy as np


def velocity(x: np.ndarray) -> np.ndarray:
    """First difference along time; the first frame's velocity is zero.

    ``x``: (T, D) -> (T, D). Equivalent to differencing against a copy of the first frame.
    """
    x = np.asarray(x, dtype=np.float64)
    return np.diff(x, axis=0, prepend=x[:1])


def with_velocity(x: np.ndarray) -> np.ndarray:
    """``[pos, vel]`` per frame: (T, D) -> (T, 2D)."""
    return np.concatenate([x, velocity(x)], axis=-1)


def resample(x: np.ndarray, factor: float = 0.2) -> np.ndarray:
    """Linear resampling to ``floor(factor * T)`` frames (PROTOCOL.md §2).

    Frame ``i`` of the output is the linear interpolation of ``x`` at time
    ``i (T - 1) / (floor(factor T) - 1)`` (in input frames), ``i = 0 .. floor(factor T) - 1``.
    ``x``: (T, D) -> (floor(factor T), D).
    """
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    n = int(np.floor(factor * T))
    if n < 2:
        return x[:n].copy()
    t = np.arange(n) * (T - 1) / (n - 1)
    src = np.arange(T)
    return np.stack([np.interp(t, src, x[:, d]) for d in range(x.shape[1])], axis=1)
