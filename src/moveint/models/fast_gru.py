"""Fast single-sequence GRU for CPU training: forward loop + manual BPTT.

Drop-in for a 1-layer, unidirectional, *unbatched* ``torch.nn.GRU`` over one sequence.
Weights use the nn.GRU layout and gate order (r, z, n)::

    r_t = sigmoid(W_ir x_t + b_ir + W_hr h_{t-1} + b_hr)
    z_t = sigmoid(W_iz x_t + b_iz + W_hz h_{t-1} + b_hz)
    n_t = tanh(W_in x_t + b_in + r_t * (W_hn h_{t-1} + b_hn))
    h_t = (1 - z_t) * n_t + z_t * h_{t-1}

with ``weight_ih = [W_ir; W_iz; W_in]`` (3H, I), ``weight_hh = [W_hr; W_hz; W_hn]`` (3H, H),
``bias_ih = [b_ir; b_iz; b_in]`` (3H,), ``bias_hh = [b_hr; b_hz; b_hn]`` (3H,).

Why: autograd unrolls nn.GRU into thousands of tiny ops, so its backward is ~10x its forward.
Here only the recurrences are sequential (a forward loop over h_t and a backward loop over
dL/dh_t, each a small kernel); everything else is a handful of batched (T, 3H) tensor ops.

Backends for the two loops:
  * ``"numba"``: scalar loops JIT-compiled with ``numba.njit(cache=True)`` (optional dependency;
    first call per dtype compiles, or loads the on-disk cache).
  * ``"numpy"``: per-step vectorised numpy; the backward loop is one (H, H) matvec per step.
  * ``"torch"``: reference path through ``torch._VF.gru`` (plain autograd, any device).
``"auto"`` picks numba if importable, else numpy; for non-CPU or non-float32/64 tensors, torch.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

from moveint.models import jit
from moveint.models.jit import HAVE_NUMBA, Backend, numba  # noqa: F401  (HAVE_NUMBA re-exported)


# ----------------------------------------------------------------------------------------------
# Sequential loops. Shapes: T steps, H hidden; all arrays C-contiguous and of one float dtype.
#   forward_loop(gi (T,3H) = x W_ih^T + b_ih, h0 (H,), w_hh (3H,H), b_hh (3H,))
#       -> out (T,H) = h_1..h_T, gates (T,4H) = [r, z, n, W_hn h_{t-1} + b_hn]
#   backward_loop(d_out (T,H), d_hT (H,), h0, out, gates, w_hh)
#       -> dgi (T,3H) = dL/d(x W_ih^T + b_ih), dgh (T,3H) = dL/d(h W_hh^T + b_hh), dh0 (H,)
# ----------------------------------------------------------------------------------------------
def _forward_loop_scalar(gi: np.ndarray, h0: np.ndarray, w_hh: np.ndarray,
                         b_hh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scalar-loop forward (numba kernel)."""
    T, H = gi.shape[0], h0.shape[0]
    out = np.empty((T, H), dtype=gi.dtype)
    gates = np.empty((T, 4 * H), dtype=gi.dtype)
    w_hh_t = np.ascontiguousarray(w_hh.T)  # (H, 3H): the matvec below vectorises over k
    h = h0.copy()
    gh = np.empty(3 * H, dtype=gi.dtype)  # W_hh h + b_hh
    for t in range(T):
        gh[:] = b_hh
        for j in range(H):
            for k in range(3 * H):
                gh[k] += w_hh_t[j, k] * h[j]
        for j in range(H):
            r = 1.0 / (1.0 + math.exp(-(gi[t, j] + gh[j])))
            z = 1.0 / (1.0 + math.exp(-(gi[t, H + j] + gh[H + j])))
            n = math.tanh(gi[t, 2 * H + j] + r * gh[2 * H + j])
            gates[t, j], gates[t, H + j], gates[t, 2 * H + j] = r, z, n
            gates[t, 3 * H + j] = gh[2 * H + j]
            out[t, j] = (h[j] - n) * z + n
        h[:] = out[t]
    return out, gates


def _backward_loop_scalar(d_out: np.ndarray, d_hT: np.ndarray, h0: np.ndarray,
                          out: np.ndarray, gates: np.ndarray, w_hh: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scalar-loop BPTT (numba kernel). g = dL/dh_t accumulates d_out_t + the path via h_{t+1}."""
    T, H = out.shape
    dgi = np.empty((T, 3 * H), dtype=out.dtype)
    dgh = np.empty((T, 3 * H), dtype=out.dtype)
    dh = d_hT.copy()  # dL/dh_t through later steps only
    for t in range(T - 1, -1, -1):
        for j in range(H):
            g = dh[j] + d_out[t, j]
            r, z, n, hn = gates[t, j], gates[t, H + j], gates[t, 2 * H + j], gates[t, 3 * H + j]
            h_prev = out[t - 1, j] if t > 0 else h0[j]
            d_n = g * (1 - z) * (1 - n * n)  # dL/d(pre-tanh)
            d_r = d_n * hn * r * (1 - r)  # dL/d(pre-sigmoid r)
            d_z = g * (h_prev - n) * z * (1 - z)  # dL/d(pre-sigmoid z)
            dgi[t, j], dgi[t, H + j], dgi[t, 2 * H + j] = d_r, d_z, d_n
            dgh[t, j], dgh[t, H + j], dgh[t, 2 * H + j] = d_r, d_z, d_n * r
            dh[j] = g * z
        for k in range(3 * H):  # dh += W_hh^T dgh_t
            for j in range(H):
                dh[j] += w_hh[k, j] * dgh[t, k]
    return dgi, dgh, dh


def _forward_loop_numpy(gi: np.ndarray, h0: np.ndarray, w_hh: np.ndarray,
                        b_hh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step vectorised numpy forward."""
    T, H = gi.shape[0], h0.shape[0]
    gi_rz = gi[:, : 2 * H] + b_hh[: 2 * H]  # (T, 2H): b_hr, b_hz folded in
    gi_n, b_hn = gi[:, 2 * H :], b_hh[2 * H :]  # (T, H), (H,)
    out = np.empty((T, H), dtype=gi.dtype)
    gates = np.empty((T, 4 * H), dtype=gi.dtype)
    h = h0
    with np.errstate(over="ignore"):  # exp overflow -> inf -> sigmoid 0, which is correct
        for t in range(T):
            gh = w_hh @ h  # (3H,)
            rz = gates[t, : 2 * H] = 1 / (1 + np.exp(-(gi_rz[t] + gh[: 2 * H])))  # [r, z]
            hn = gates[t, 3 * H :] = gh[2 * H :] + b_hn
            n = gates[t, 2 * H : 3 * H] = np.tanh(gi_n[t] + rz[:H] * hn)
            h = out[t] = (h - n) * rz[H:] + n
    return out, gates


def _backward_loop_numpy(d_out: np.ndarray, d_hT: np.ndarray, h0: np.ndarray,
                         out: np.ndarray, gates: np.ndarray, w_hh: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised BPTT: only g_t = dL/dh_t is sequential, via one (H, H) matvec per step.

    dL/dgi_t = tile(g_t) * c_i_t and dL/dgh_t = tile(g_t) * c_h_t with coefficients (T, 3H)
    known from the forward, so g_{t-1} = d_out_{t-1} + M_t g_t with
    M_t[j, i] = z_t[j] delta_ij + sum_b W_hh[bH + i, j] c_h_t[bH + i]   (T, H, H).
    """
    T, H = out.shape
    r, z, n, hn = np.split(gates, 4, axis=1)  # (T, H) each
    h_prev = np.concatenate([h0[None], out[:-1]])  # (T, H)
    c_n = (1 - z) * (1 - n * n)
    c_r = c_n * hn * r * (1 - r)
    c_z = (h_prev - n) * z * (1 - z)
    c_i = np.concatenate([c_r, c_z, c_n], axis=1)  # (T, 3H)
    c_h = np.concatenate([c_r, c_z, c_n * r], axis=1)  # (T, 3H)
    m = (w_hh.T[None] * c_h[:, None, :]).reshape(T, H, 3, H).sum(2)  # (T, H, H)
    m[:, np.arange(H), np.arange(H)] += z
    g = np.empty_like(out)
    dh = d_hT
    for t in range(T - 1, -1, -1):
        g[t] = dh + d_out[t]
        dh = m[t] @ g[t]
    g3 = np.tile(g, (1, 3))  # (T, 3H)
    return g3 * c_i, g3 * c_h, dh


_LOOPS = {"numpy": (_forward_loop_numpy, _backward_loop_numpy)}
if numba is not None:
    _LOOPS["numba"] = (
        numba.njit(cache=True)(_forward_loop_scalar),
        numba.njit(cache=True)(_backward_loop_scalar),
    )


def compile_numba_kernels(dtypes: tuple[torch.dtype, ...] = (torch.float32, torch.float64)
                          ) -> float:
    """JIT-compile (or load from cache) the numba kernels for `dtypes`; returns seconds taken.

    Optional: the first `gru_sequence` call per dtype does this implicitly. Returns 0.0 when
    numba is not installed.
    """
    if numba is None:
        return 0.0
    t0 = time.perf_counter()
    for dtype in dtypes:
        x, h0 = torch.zeros(2, 1, dtype=dtype), torch.zeros(1, dtype=dtype)  # T=2, I=H=1
        params = [torch.zeros(s, dtype=dtype, requires_grad=True) for s in [(3, 1), (3, 1), 3, 3]]
        out, _ = gru_sequence(x, h0, *params, backend="numba")
        out.sum().backward()
    return time.perf_counter() - t0


# ----------------------------------------------------------------------------------------------
# autograd.Function
# ----------------------------------------------------------------------------------------------
def _np(t: Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy())


class GRUSequenceFunction(torch.autograd.Function):
    """Exact nn.GRU forward + manual BPTT for one sequence (see module docstring).

    apply(x (T, I), h0 (H,), weight_ih (3H, I), weight_hh (3H, H), bias_ih (3H,), bias_hh (3H,),
    backend "numba" | "numpy") -> (out (T, H), h_T (H,)). Not twice differentiable.
    """

    @staticmethod
    def forward(ctx: Any, x: Tensor, h0: Tensor, weight_ih: Tensor, weight_hh: Tensor,
                bias_ih: Tensor, bias_hh: Tensor, backend: str) -> tuple[Tensor, Tensor]:
        gi = torch.addmm(bias_ih, x, weight_ih.t())  # (T, 3H)
        out, gates = _LOOPS[backend][0](_np(gi), _np(h0), _np(weight_hh), _np(bias_hh))
        out = torch.from_numpy(out)  # (T, H)
        ctx.backend, ctx.gates = backend, gates  # gates (T, 4H) numpy
        ctx.save_for_backward(x, h0, weight_ih, weight_hh, out)
        return out, out[-1].clone()

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, d_out: Tensor, d_hT: Tensor) -> tuple[Tensor | None, ...]:
        x, h0, w_ih, w_hh, out = ctx.saved_tensors
        dgi, dgh, dh0 = _LOOPS[ctx.backend][1](
            _np(d_out), _np(d_hT), _np(h0), _np(out), ctx.gates, _np(w_hh))
        dgi, dgh = torch.from_numpy(dgi), torch.from_numpy(dgh)  # (T, 3H)
        need = ctx.needs_input_grad
        return (
            dgi @ w_ih if need[0] else None,  # (T, I)
            torch.from_numpy(dh0) if need[1] else None,  # (H,)
            dgi.t() @ x if need[2] else None,  # (3H, I)
            dgh.t() @ torch.cat([h0[None], out[:-1]]) if need[3] else None,  # (3H, H)
            dgi.sum(0) if need[4] else None,  # (3H,)
            dgh.sum(0) if need[5] else None,  # (3H,)
            None,
        )


def _gru_sequence_torch(x: Tensor, h0: Tensor, weight_ih: Tensor, weight_hh: Tensor,
                        bias_ih: Tensor, bias_hh: Tensor) -> tuple[Tensor, Tensor]:
    """Reference path: the op nn.GRU(num_layers=1) runs for unbatched input (as (T, 1, I)).

    dropout is 0, so train=True changes nothing but lets cuDNN keep what its backward needs.
    """
    out, h_T = torch._VF.gru(
        x.unsqueeze(1), h0.view(1, 1, -1), [weight_ih, weight_hh, bias_ih, bias_hh],
        True, 1, 0.0, True, False, False,  # has_biases, layers, dropout, train, bidir, b_first
    )
    return out.squeeze(1), h_T.view(-1)


def resolve_backend(backend: Backend, x: Tensor) -> str:
    """Concrete backend for `x`: "auto" -> numba | numpy on CPU float32/64, else torch."""
    return jit.resolve_backend(backend, x, _LOOPS)


def gru_sequence(x: Tensor, h0: Tensor | None, weight_ih: Tensor, weight_hh: Tensor,
                 bias_ih: Tensor, bias_hh: Tensor, backend: Backend = "auto"
                 ) -> tuple[Tensor, Tensor]:
    """Run a 1-layer GRU (nn.GRU weight layout) over one sequence.

    x (T, I), h0 (H,) or None (zeros), weight_ih (3H, I), weight_hh (3H, H), bias_ih (3H,),
    bias_hh (3H,), all one dtype -> out (T, H) = h_1..h_T, h_T (H,). Differentiable w.r.t. every
    tensor argument (once).
    """
    if x.dim() != 2:
        raise ValueError(f"x must be (T, I) (unbatched), got shape {tuple(x.shape)}")
    if x.shape[0] == 0:
        raise ValueError("x must have at least one time step")
    H = weight_hh.shape[1]
    if h0 is None:
        h0 = x.new_zeros(H)
    tensors = (x, h0, weight_ih, weight_hh, bias_ih, bias_hh)
    if any(t.dtype != x.dtype for t in tensors):
        raise TypeError(f"dtype mismatch: {[t.dtype for t in tensors]}")
    if (h0.shape != (H,) or weight_ih.shape != (3 * H, x.shape[1]) or bias_ih.shape != (3 * H,)
            or weight_hh.shape != (3 * H, H) or bias_hh.shape != (3 * H,)):
        raise ValueError(f"bad shapes: {[tuple(t.shape) for t in tensors]}")
    backend = resolve_backend(backend, x)
    if backend == "torch":
        return _gru_sequence_torch(*tensors)
    return GRUSequenceFunction.apply(*tensors, backend)


# ----------------------------------------------------------------------------------------------
# Module
# ----------------------------------------------------------------------------------------------
class FastGRU(nn.Module):
    """nn.GRU(input_size, hidden_size) replacement for unbatched sequences (T, I).

    Same parameter names, shapes, creation order and init as nn.GRU(num_layers=1), so state
    dicts are interchangeable and `torch.manual_seed(s)` gives identical initial weights.
    `backend` ("auto" | "numba" | "numpy" | "torch") can be changed at any time; "torch" is the
    nn.GRU-equivalent `torch._VF.gru` path.
    """

    def __init__(self, input_size: int, hidden_size: int, backend: Backend = "auto",
                 device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> None:
        super().__init__()
        kw = {"device": device, "dtype": dtype}
        self.input_size, self.hidden_size, self.backend = input_size, hidden_size, backend
        self.weight_ih_l0 = nn.Parameter(torch.empty(3 * hidden_size, input_size, **kw))
        self.weight_hh_l0 = nn.Parameter(torch.empty(3 * hidden_size, hidden_size, **kw))
        self.bias_ih_l0 = nn.Parameter(torch.empty(3 * hidden_size, **kw))
        self.bias_hh_l0 = nn.Parameter(torch.empty(3 * hidden_size, **kw))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """uniform(-1/sqrt(H), 1/sqrt(H)) over the parameters in order, as nn.GRU."""
        stdv = 1.0 / math.sqrt(self.hidden_size) if self.hidden_size > 0 else 0.0
        for weight in self.parameters():
            nn.init.uniform_(weight, -stdv, stdv)

    def forward(self, x: Tensor, h0: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """x (T, I), h0 (H,) or None -> out (T, H), h_T (H,)."""
        return gru_sequence(x, h0, self.weight_ih_l0, self.weight_hh_l0, self.bias_ih_l0,
                            self.bias_hh_l0, backend=self.backend)

    def step(self, x_t: Tensor, h: Tensor) -> Tensor:
        """One step without autograd (online control): x_t (I,), h (H,) -> h_new (H,)."""
        with torch.no_grad():
            return torch.gru_cell(x_t[None], h[None], self.weight_ih_l0, self.weight_hh_l0,
                                  self.bias_ih_l0, self.bias_hh_l0)[0]

    def extra_repr(self) -> str:
        return f"{self.input_size}, {self.hidden_size}, backend={self.backend!r}"
