"""Sliding windows of PROTOCOL.md §2: input = w human frames, target = the next w robot frames."""

from __future__ import annotations

import numpy as np

WINDOW = 5


def num_windows(T: int, w: int = WINDOW) -> int:
    """``T + 1 - 2w`` samples per trajectory (0 when it is shorter than two windows)."""
    return max(T + 1 - 2 * w, 0)


def windows(x: np.ndarray, w: int, start: int, count: int) -> np.ndarray:
    """Rows ``k = 0..count-1`` hold frames ``start+k .. start+k+w-1`` concatenated frame after frame.

    ``x``: (T, D) -> (count, w * D).
    """
    if count <= 0:
        return np.zeros((0, w * x.shape[1]), dtype=x.dtype)
    view = np.lib.stride_tricks.sliding_window_view(x, w, axis=0)  # (T-w+1, D, w)
    view = view[start : start + count].transpose(0, 2, 1)  # (count, w, D)
    return np.ascontiguousarray(view).reshape(count, w * x.shape[1])


def make_samples(human: np.ndarray, robot: np.ndarray, w: int = WINDOW
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(input, target) windows of one trajectory.

    Sample ``k`` (``k = 0 .. T-2w``): input = human frames ``k .. k+w-1``, target = robot frames
    ``k+w .. k+2w-1``. ``human`` (T, Dh), ``robot`` (T, Dr) -> (K, w Dh), (K, w Dr), K = T+1-2w.
    """
    n = num_windows(len(human), w)
    return windows(human, w, 0, n), windows(robot, w, w, n)
