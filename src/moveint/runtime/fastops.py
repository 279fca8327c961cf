"""Small per-frame operations, jitted with numba when available (numpy fallbacks otherwise).

Each numpy call on a 4- or 9-vector costs about half a microsecond of dispatch; these fuse the
handful a frame needs (finiteness checks, the window shift, the command post-processing) into
one call each: ``*_py`` are the scalar loops numba compiles, ``*_np`` the vectorised numpy
fallbacks used without numba (the tests check they agree).
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # optional
    numba = None


def all_finite_py(a: np.ndarray) -> bool:
    """True when every element of ``a`` (1-D) is finite."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


def shift_in_py(win: np.ndarray, frame_dim: int, value: np.ndarray, prev: np.ndarray,
                with_velocity: bool) -> None:
    """Drop the oldest frame of ``win`` (w F,) and append ``value``.

    ``with_velocity``: value is positions (n,) and the frame is ``[value, value - prev]``;
    otherwise value is the whole frame (F,).
    """
    L = win.shape[0]
    for i in range(L - frame_dim):
        win[i] = win[i + frame_dim]
    base = L - frame_dim
    if with_velocity:
        n = value.shape[0]
        for i in range(n):
            win[base + i] = value[i]
            win[base + n + i] = value[i] - prev[i]
    else:
        for i in range(frame_dim):
            win[base + i] = value[i]


def max_joint_step_py(pos: np.ndarray, last: np.ndarray) -> float:
    """Largest Euclidean displacement of one joint (xyz triples) between two frames."""
    best = 0.0
    for j in range(pos.shape[0] // 3):
        d = 0.0
        for k in range(3):
            e = pos[3 * j + k] - last[3 * j + k]
            d += e * e
        best = max(best, d)
    return math.sqrt(best)


def post_command_py(raw: np.ndarray, prev: np.ndarray, has_prev: bool, smoothing: float,
                    max_delta: np.ndarray, lo: np.ndarray, hi: np.ndarray, cmd: np.ndarray
                    ) -> int:
    """cmd = clamp(rate_limit(smooth(raw))); returns flags: 1 = clamped, 2 = rate limited.

    ``max_delta``, ``lo``, ``hi`` of length 0 switch that stage off; ``smoothing`` 0 is off.
    Smoothing: c = s prev + (1 - s) raw; rate limit: |c - prev| <= max_delta per element.
    """
    flags = 0
    for i in range(raw.shape[0]):
        c = raw[i]
        if has_prev:
            if smoothing != 0.0:
                c = smoothing * prev[i] + (1.0 - smoothing) * c
            if max_delta.shape[0] > 0:
                d = c - prev[i]
                if d > max_delta[i]:
                    c, flags = prev[i] + max_delta[i], flags | 2
                elif d < -max_delta[i]:
                    c, flags = prev[i] - max_delta[i], flags | 2
        if lo.shape[0] > 0:
            if c < lo[i]:
                c, flags = lo[i], flags | 1
            elif c > hi[i]:
                c, flags = hi[i], flags | 1
        cmd[i] = c
    return flags


def all_finite_np(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).all())


def max_joint_step_np(pos: np.ndarray, last: np.ndarray) -> float:
    return float(np.sqrt(((pos - last).reshape(-1, 3) ** 2).sum(-1).max(initial=0.0)))


def shift_in_np(win: np.ndarray, frame_dim: int, value: np.ndarray, prev: np.ndarray,
                with_velocity: bool) -> None:
    win[:-frame_dim] = win[frame_dim:]  # overlapping: numpy copies through a buffer
    if with_velocity:
        n = value.shape[0]
        win[-frame_dim:-frame_dim + n] = value
        np.subtract(value, prev, out=win[-frame_dim + n:])
    else:
        win[-frame_dim:] = value


def post_command_np(raw: np.ndarray, prev: np.ndarray, has_prev: bool, smoothing: float,
                    max_delta: np.ndarray, lo: np.ndarray, hi: np.ndarray, cmd: np.ndarray
                    ) -> int:
    c, flags = raw, 0
    if has_prev:
        if smoothing != 0.0:
            c = smoothing * prev + (1.0 - smoothing) * c
        if max_delta.shape[0] > 0:
            d = c - prev
            step = np.minimum(np.maximum(d, -max_delta), max_delta)
            flags |= 2 if (step != d).any() else 0
            c = prev + step
    if lo.shape[0] > 0:
        cc = np.minimum(np.maximum(c, lo), hi)
        flags |= 1 if (cc != c).any() else 0
        c = cc
    cmd[:] = c
    return flags


if numba is not None:
    all_finite = numba.njit(cache=True)(all_finite_py)
    shift_in = numba.njit(cache=True)(shift_in_py)
    post_command = numba.njit(cache=True)(post_command_py)
    max_joint_step = numba.njit(cache=True)(max_joint_step_py)
else:  # pragma: no cover - exercised only without numba
    all_finite, shift_in, post_command = all_finite_np, shift_in_np, post_command_np
    max_joint_step = max_joint_step_np
