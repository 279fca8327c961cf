"""The optional numba fast path shared by the recurrent kernels (FastGRU, FastLSTM)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import torch

try:
    import numba
except ImportError:  # optional: the numpy loops are the fallback
    numba = None

HAVE_NUMBA: bool = numba is not None

Backend = Literal["auto", "numba", "numpy", "torch"]


def resolve_backend(backend: Backend, x: torch.Tensor, loops: Mapping[str, object]) -> str:
    """Concrete backend for ``x``: "auto" -> numba | numpy on CPU float32/64, else torch.

    ``loops`` holds the loop kernels a module registered ("numpy", and "numba" when importable).
    """
    fast_ok = x.device.type == "cpu" and x.dtype in (torch.float32, torch.float64)
    if backend == "auto":
        return ("numba" if HAVE_NUMBA else "numpy") if fast_ok else "torch"
    if backend == "torch":
        return backend
    if backend not in loops:
        raise ValueError(f"backend {backend!r} unavailable (numba installed: {HAVE_NUMBA})")
    if not fast_ok:
        raise ValueError(f"backend {backend!r} needs CPU float32/float64, got {x.device} "
                         f"{x.dtype}")
    return backend
