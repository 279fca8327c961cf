"""Shared harness of test_fast_gru.py and test_fast_lstm.py: the fast RNNs against torch.nn."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from moveint.models.fast_gru import HAVE_NUMBA

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not HAVE_NUMBA, reason="numba not installed"))]
TOL = {torch.float64: 1e-10, torch.float32: 1e-5}


def pair(ref_cls: type[torch.nn.Module], fast_cls: type[torch.nn.Module], n_in: int, n_hidden: int,
         dtype: torch.dtype, backend: str, seed: int = 0) -> tuple[torch.nn.Module, torch.nn.Module]:
    """A torch.nn reference and the fast module with the same (seeded) weights."""
    torch.manual_seed(seed)
    ref = ref_cls(n_in, n_hidden).to(dtype)
    fast = fast_cls(n_in, n_hidden, backend=backend).to(dtype)
    fast.load_state_dict(ref.state_dict())
    return ref, fast


def assert_close(got: list[torch.Tensor], want: list[torch.Tensor], tol: float) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        # relative to the tensor's scale (param grads sum over T steps)
        torch.testing.assert_close(a, b, rtol=tol, atol=tol * max(1.0, b.abs().max().item()))


def check_fallback_without_numba(module: str, fast_cls: str, ref_cls: str) -> None:
    """In a fresh interpreter with numba not importable, ``moveint.models.<module>`` imports,
    picks numpy, and ``fast_cls`` still matches ``torch.nn.<ref_cls>``."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import torch\n"
        f"from moveint.models import {module} as f\n"
        "assert not f.HAVE_NUMBA and f.resolve_backend('auto', torch.zeros(1, 1)) == 'numpy'\n"
        f"torch.manual_seed(0); ref = torch.nn.{ref_cls}(3, 2).double(); m = f.{fast_cls}(3, 2).double()\n"
        "m.load_state_dict(ref.state_dict()); x = torch.randn(5, 3, dtype=torch.float64)\n"
        "a, _ = m(x); b, _ = ref(x); assert torch.allclose(a, b, atol=1e-12, rtol=0)\n"
        "print('ok')\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
