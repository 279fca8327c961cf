"""Fast single-sequence LSTM for CPU training: forward loop + manual BPTT.

Drop-in for a 1-layer, unidirectional, *unbatched* ``torch.nn.LSTM`` over one sequence (the
Bütepage et al. TDM and HRI dynamics run one over every training trajectory). Weights use the
nn.LSTM layout and gate order (i, f, g, o)::

    i_t = sigmoid(W_ii x_t + b_ii + W_hi h_{t-1} + b_hi)
    f_t = sigmoid(W_if x_t + b_if + W_hf h_{t-1} + b_hf)
    g_t =    tanh(W_ig x_t + b_ig + W_hg h_{t-1} + b_hg)
    o_t = sigmoid(W_io x_t + b_io + W_ho h_{t-1} + b_ho)
    c_t = f_t * c_{t-1} + i_t * g_t
    h_t = o_t * tanh(c_t)

with ``weight_ih = [W_ii; W_if; W_ig; W_io]`` (4H, I), ``weight_hh`` (4H, H), ``bias_ih``,
``bias_hh`` (4H,).

Why: the TDM / HRI stages run an LSTM over a whole trajectory per optimizer step. Measured on
this project's CPU (one thread, torch 2.13), nn.LSTM's forward + backward over a 273-step
sequence (22 -> 42) costs 2.4-5.5 ms depending on load, i.e. it is NOT the bottleneck it is for
nn.GRU; these loops are on par with it (within ~10 %, a little faster on short sequences). The
gate nonlinearities are scalar libm calls that do not vectorise; tanh from one exp
(``_tanh_exp``) cut the forward loop by about a third. Kept because it is exact, tested against
nn.LSTM, and has the same interface as ``FastGRU``.

Backends for the two loops (same scheme as ``fast_gru``):
  * ``"numba"``: scalar loops JIT-compiled with ``numba.njit(cache=True)`` (optional dependency);
  * ``"numpy"``: per-step vectorised numpy (fallback when numba is missing);
  * ``"torch"``: reference path through ``torch._VF.lstm`` (what nn.LSTM runs; any device).
``"auto"`` picks numba if importable, else numpy; for non-CPU or non-float32/64 tensors, torch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

from moveint.models import jit
from moveint.models.jit import HAVE_NUMBA, Backend, numba  # noqa: F401  (HAVE_NUMBA re-exported)


# ----------------------------------------------------------------------------------------------
# Sequential loops. Shapes: T steps, H hidden; all arrays C-contiguous and of one float dtype.
#   forward_loop(gx (T,4H) = x W_ih^T + b_ih + b_hh, h0 (H,), c0 (H,), w_hh (4H,H))
#       -> out (T,H) = h_1..h_T, cell (T,H) = c_1..c_T,
#          acts (T,5H) = [i, f, g, o, tanh(c)] after their nonlinearities
#   backward_loop(d_out (T,H), d_hT (H,), d_cT (H,), c0, cell, acts, w_hh)
#       -> dpre (T,4H) = dL/d(gate pre-activations), dh0 (H,), dc0 (H,)
# ----------------------------------------------------------------------------------------------
def _tanh_exp(x: float) -> float:
    """tanh from one exp (numba's libm tanh costs ~3x an exp); a series near 0, rel. err < 1e-14."""
    a = abs(x)
    if a < 0.004:
        a2 = a * a
        r = a * (1.0 - a2 * (1.0 / 3.0 - a2 * (2.0 / 15.0 - a2 * (17.0 / 315.0))))
    else:
        e = math.exp(-2.0 * a)
        r = (1.0 - e) / (1.0 + e)
    return r if x >= 0 else -r


def _forward_loop_scalar(gx: np.ndarray, h0: np.ndarray, c0: np.ndarray, w_hh: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scalar-loop forward (numba kernel)."""
    T, H = gx.shape[0], h0.shape[0]
    out = np.empty((T, H), dtype=gx.dtype)
    cell = np.empty((T, H), dtype=gx.dtype)
    acts = np.empty((T, 5 * H), dtype=gx.dtype)
    w_hh_t = np.ascontiguousarray(w_hh.T)  # (H, 4H): the matvec below vectorises over k
    h = h0.copy()
    c = c0.copy()
    pre = np.empty(4 * H, dtype=gx.dtype)
    for t in range(T):
        pre[:] = gx[t]
        for j in range(H):
            hj = h[j]
            for k in range(4 * H):
                pre[k] += w_hh_t[j, k] * hj
        for j in range(H):
            i = 1.0 / (1.0 + math.exp(-pre[j]))
            f = 1.0 / (1.0 + math.exp(-pre[H + j]))
            g = _tanh_exp(pre[2 * H + j])
            o = 1.0 / (1.0 + math.exp(-pre[3 * H + j]))
            cj = f * c[j] + i * g
            tc = _tanh_exp(cj)
            acts[t, j], acts[t, H + j], acts[t, 2 * H + j], acts[t, 3 * H + j] = i, f, g, o
            acts[t, 4 * H + j] = tc
            cell[t, j] = cj
            out[t, j] = o * tc
        h[:] = out[t]
        c[:] = cell[t]
    return out, cell, acts


def _backward_loop_scalar(d_out: np.ndarray, d_hT: np.ndarray, d_cT: np.ndarray,
                          c0: np.ndarray, cell: np.ndarray, acts: np.ndarray, w_hh: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scalar-loop BPTT (numba kernel): dh, dc = dL/dh_t, dL/dc_t through later steps."""
    T, H = cell.shape
    dpre = np.empty((T, 4 * H), dtype=cell.dtype)
    dh = d_hT.copy()
    dc = d_cT.copy()
    for t in range(T - 1, -1, -1):
        for j in range(H):
            gh = dh[j] + d_out[t, j]
            i, f, g, o = acts[t, j], acts[t, H + j], acts[t, 2 * H + j], acts[t, 3 * H + j]
            tc = acts[t, 4 * H + j]
            c_prev = cell[t - 1, j] if t > 0 else c0[j]
            dcj = dc[j] + gh * o * (1 - tc * tc)
            dpre[t, j] = dcj * g * i * (1 - i)
            dpre[t, H + j] = dcj * c_prev * f * (1 - f)
            dpre[t, 2 * H + j] = dcj * i * (1 - g * g)
            dpre[t, 3 * H + j] = gh * tc * o * (1 - o)
            dc[j] = dcj * f
            dh[j] = 0.0
        for k in range(4 * H):  # dh = W_hh^T dpre_t
            dk = dpre[t, k]
            for j in range(H):
                dh[j] += w_hh[k, j] * dk
    return dpre, dh, dc


def _sigmoid(x: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):  # exp overflow -> inf -> 0, which is the right limit
        return 1 / (1 + np.exp(-x))


def _forward_loop_numpy(gx: np.ndarray, h0: np.ndarray, c0: np.ndarray, w_hh: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step vectorised numpy forward."""
    T, H = gx.shape[0], h0.shape[0]
    out = np.empty((T, H), dtype=gx.dtype)
    cell = np.empty((T, H), dtype=gx.dtype)
    acts = np.empty((T, 5 * H), dtype=gx.dtype)
    h, c = h0, c0
    for t in range(T):
        pre = gx[t] + w_hh @ h  # (4H,)
        a = acts[t]
        a[: 2 * H] = _sigmoid(pre[: 2 * H])  # i, f
        a[2 * H : 3 * H] = np.tanh(pre[2 * H : 3 * H])  # g
        a[3 * H : 4 * H] = _sigmoid(pre[3 * H :])  # o
        c = cell[t] = a[H : 2 * H] * c + a[:H] * a[2 * H : 3 * H]
        a[4 * H :] = np.tanh(c)
        h = out[t] = a[3 * H : 4 * H] * a[4 * H :]
    return out, cell, acts


def _backward_loop_numpy(d_out: np.ndarray, d_hT: np.ndarray, d_cT: np.ndarray,
                         c0: np.ndarray, cell: np.ndarray, acts: np.ndarray, w_hh: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step vectorised BPTT; the step-independent factors are computed for all t at once."""
    T, H = cell.shape
    i, f, g, o, tc = np.split(acts, 5, axis=1)  # (T, H) each
    c_prev = np.concatenate([c0[None], cell[:-1]])  # (T, H)
    k_c = o * (1 - tc * tc)  # dc_t / dh_t (direct path)
    k_i, k_f, k_g = g * i * (1 - i), c_prev * f * (1 - f), i * (1 - g * g)
    k_o = tc * o * (1 - o)
    dpre = np.empty((T, 4 * H), dtype=cell.dtype)
    dh, dc = d_hT, d_cT
    for t in range(T - 1, -1, -1):
        gh = dh + d_out[t]
        dct = dc + gh * k_c[t]
        row = dpre[t]
        row[:H], row[H : 2 * H], row[2 * H : 3 * H] = dct * k_i[t], dct * k_f[t], dct * k_g[t]
        row[3 * H :] = gh * k_o[t]
        dc = dct * f[t]
        dh = row @ w_hh  # (H,) = W_hh^T dpre_t
    return dpre, np.asarray(dh, dtype=cell.dtype), np.asarray(dc, dtype=cell.dtype)


_LOOPS = {"numpy": (_forward_loop_numpy, _backward_loop_numpy)}
if numba is not None:
    _tanh_exp = numba.njit(cache=True, inline="always")(_tanh_exp)  # the kernels call this
    _LOOPS["numba"] = (
        numba.njit(cache=True)(_forward_loop_scalar),
        numba.njit(cache=True)(_backward_loop_scalar),
    )


# ----------------------------------------------------------------------------------------------
# autograd.Function
# ----------------------------------------------------------------------------------------------
def _np(t: Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy())


class LSTMSequenceFunction(torch.autograd.Function):
    """Exact nn.LSTM forward + manual BPTT for one sequence (see module docstring).

    apply(x (T, I), h0 (H,), c0 (H,), weight_ih (4H, I), weight_hh (4H, H), bias_ih (4H,),
    bias_hh (4H,), backend "numba" | "numpy") -> (out (T, H), h_T (H,), c_T (H,)).
    Not twice differentiable.
    """

    @staticmethod
    def forward(ctx: Any, x: Tensor, h0: Tensor, c0: Tensor, weight_ih: Tensor, weight_hh: Tensor,
                bias_ih: Tensor, bias_hh: Tensor, backend: str) -> tuple[Tensor, Tensor, Tensor]:
        gx = torch.addmm(bias_ih + bias_hh, x, weight_ih.t())  # (T, 4H)
        out, cell, acts = _LOOPS[backend][0](_np(gx), _np(h0), _np(c0), _np(weight_hh))
        out_t, cell_t = torch.from_numpy(out), torch.from_numpy(cell)  # (T, H) each
        ctx.backend, ctx.acts, ctx.cell = backend, acts, cell  # numpy (T, 5H), (T, H)
        ctx.save_for_backward(x, h0, c0, weight_ih, weight_hh, out_t)
        return out_t, out_t[-1].clone(), cell_t[-1].clone()

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, d_out: Tensor, d_hT: Tensor, d_cT: Tensor) -> tuple[Tensor | None, ...]:
        x, h0, c0, w_ih, w_hh, out = ctx.saved_tensors
        dpre, dh0, dc0 = _LOOPS[ctx.backend][1](
            _np(d_out), _np(d_hT), _np(d_cT), _np(c0), ctx.cell, ctx.acts, _np(w_hh))
        dpre_t = torch.from_numpy(dpre)  # (T, 4H)
        need = ctx.needs_input_grad
        db = dpre_t.sum(0) if need[5] or need[6] else None  # (4H,), same for both biases
        return (
            dpre_t @ w_ih if need[0] else None,  # (T, I)
            torch.from_numpy(dh0) if need[1] else None,  # (H,)
            torch.from_numpy(dc0) if need[2] else None,  # (H,)
            dpre_t.t() @ x if need[3] else None,  # (4H, I)
            dpre_t.t() @ torch.cat([h0[None], out[:-1]]) if need[4] else None,  # (4H, H)
            db if need[5] else None,
            db.clone() if need[6] and db is not None else None,
            None,
        )


def _lstm_sequence_torch(x: Tensor, h0: Tensor, c0: Tensor, weight_ih: Tensor, weight_hh: Tensor,
                         bias_ih: Tensor, bias_hh: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Reference path: the op nn.LSTM(num_layers=1) runs for unbatched input (as (T, 1, I))."""
    out, h_T, c_T = torch._VF.lstm(
        x.unsqueeze(1), (h0.view(1, 1, -1), c0.view(1, 1, -1)),
        [weight_ih, weight_hh, bias_ih, bias_hh],
        True, 1, 0.0, True, False, False,  # has_biases, layers, dropout, train, bidir, b_first
    )
    return out.squeeze(1), h_T.view(-1), c_T.view(-1)


def resolve_backend(backend: Backend, x: Tensor) -> str:
    """Concrete backend for `x`: "auto" -> numba | numpy on CPU float32/64, else torch."""
    return jit.resolve_backend(backend, x, _LOOPS)


def lstm_sequence(x: Tensor, state: tuple[Tensor, Tensor] | None, weight_ih: Tensor,
                  weight_hh: Tensor, bias_ih: Tensor, bias_hh: Tensor, backend: Backend = "auto"
                  ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
    """Run a 1-layer LSTM (nn.LSTM weight layout) over one sequence.

    x (T, I), state (h0 (H,), c0 (H,)) or None (zeros), weight_ih (4H, I), weight_hh (4H, H),
    bias_ih (4H,), bias_hh (4H,), all one dtype -> out (T, H) = h_1..h_T, (h_T (H,), c_T (H,)).
    Differentiable w.r.t. every tensor argument (once).
    """
    if x.dim() != 2:
        raise ValueError(f"x must be (T, I) (unbatched), got shape {tuple(x.shape)}")
    if x.shape[0] == 0:
        raise ValueError("x must have at least one time step")
    H = weight_hh.shape[1]
    h0, c0 = (x.new_zeros(H), x.new_zeros(H)) if state is None else state
    tensors = (x, h0, c0, weight_ih, weight_hh, bias_ih, bias_hh)
    if any(t.dtype != x.dtype for t in tensors):
        raise TypeError(f"dtype mismatch: {[t.dtype for t in tensors]}")
    if (h0.shape != (H,) or c0.shape != (H,) or weight_ih.shape != (4 * H, x.shape[1])
            or bias_ih.shape != (4 * H,) or weight_hh.shape != (4 * H, H)
            or bias_hh.shape != (4 * H,)):
        raise ValueError(f"bad shapes: {[tuple(t.shape) for t in tensors]}")
    backend = resolve_backend(backend, x)
    if backend == "torch":
        out, h_T, c_T = _lstm_sequence_torch(*tensors)
    else:
        out, h_T, c_T = LSTMSequenceFunction.apply(*tensors, backend)
    return out, (h_T, c_T)


# ----------------------------------------------------------------------------------------------
# Module
# ----------------------------------------------------------------------------------------------
class FastLSTM(nn.Module):
    """nn.LSTM(input_size, hidden_size) replacement for unbatched sequences (T, I).

    Same parameter names, shapes, creation order and init as nn.LSTM(num_layers=1), so state
    dicts are interchangeable and `torch.manual_seed(s)` gives identical initial weights.
    `backend` ("auto" | "numba" | "numpy" | "torch") can be changed at any time.
    """

    def __init__(self, input_size: int, hidden_size: int, backend: Backend = "auto",
                 device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> None:
        super().__init__()
        kw = {"device": device, "dtype": dtype}
        self.input_size, self.hidden_size, self.backend = input_size, hidden_size, backend
        self.weight_ih_l0 = nn.Parameter(torch.empty(4 * hidden_size, input_size, **kw))
        self.weight_hh_l0 = nn.Parameter(torch.empty(4 * hidden_size, hidden_size, **kw))
        self.bias_ih_l0 = nn.Parameter(torch.empty(4 * hidden_size, **kw))
        self.bias_hh_l0 = nn.Parameter(torch.empty(4 * hidden_size, **kw))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """uniform(-1/sqrt(H), 1/sqrt(H)) over the parameters in order, as nn.LSTM."""
        stdv = 1.0 / math.sqrt(self.hidden_size) if self.hidden_size > 0 else 0.0
        for weight in self.parameters():
            nn.init.uniform_(weight, -stdv, stdv)

    def forward(self, x: Tensor, state: tuple[Tensor, Tensor] | None = None
                ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        """x (T, I), state (h0, c0) each (H,) or None -> out (T, H), (h_T, c_T)."""
        return lstm_sequence(x, state, self.weight_ih_l0, self.weight_hh_l0, self.bias_ih_l0,
                             self.bias_hh_l0, backend=self.backend)

    def zero_state(self) -> tuple[Tensor, Tensor]:
        w = self.weight_hh_l0
        return w.new_zeros(self.hidden_size), w.new_zeros(self.hidden_size)

    def step(self, x_t: Tensor, state: tuple[Tensor, Tensor]) -> tuple[Tensor, Tensor]:
        """One step without autograd (online control): x_t (I,), (h, c) -> (h_new, c_new)."""
        h, c = state
        with torch.no_grad():
            h_new, c_new = torch.lstm_cell(x_t[None], (h[None], c[None]), self.weight_ih_l0,
                                           self.weight_hh_l0, self.bias_ih_l0, self.bias_hh_l0)
        return h_new[0], c_new[0]

    def extra_repr(self) -> str:
        return f"{self.input_size}, {self.hidden_size}, backend={self.backend!r}"


__all__ = ["HAVE_NUMBA", "FastLSTM", "LSTMSequenceFunction", "lstm_sequence", "resolve_backend"]
