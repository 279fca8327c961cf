"""FastLSTM / lstm_sequence must match torch.nn.LSTM: outputs, final states and every gradient."""

from __future__ import annotations

import pytest
import torch
from rnn_harness import BACKENDS, TOL, assert_close, check_fallback_without_numba, pair

from moveint.models.fast_lstm import FastLSTM, LSTMSequenceFunction, lstm_sequence

IN, H = 6, 5


def _pair(dtype: torch.dtype, backend: str, seed: int = 0) -> tuple[torch.nn.Module, FastLSTM]:
    return pair(torch.nn.LSTM, FastLSTM, IN, H, dtype, backend, seed)  # type: ignore[return-value]


def _run(model: torch.nn.Module, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None,
         w: tuple[torch.Tensor, torch.Tensor, torch.Tensor]) -> list[torch.Tensor]:
    """out, h_T, c_T and the gradients of a random linear function of all three w.r.t. x, the
    parameters and (if given) h0, c0."""
    x = x.detach().clone().requires_grad_(True)
    if state is not None:
        state = tuple(s.detach().clone().requires_grad_(True) for s in state)  # type: ignore
    model.zero_grad(set_to_none=True)
    if isinstance(model, torch.nn.LSTM):
        out, (h, c) = model(x, None if state is None else (state[0][None], state[1][None]))
    else:
        out, (h, c) = model(x, state)
    h, c = h.reshape(-1), c.reshape(-1)
    ((out * w[0]).sum() + (h * w[1]).sum() + (c * w[2]).sum()).backward()
    res = [out.detach(), h.detach(), c.detach(), x.grad] + [p.grad for p in model.parameters()]
    return res + ([] if state is None else [state[0].grad, state[1].grad])


def _weights(T: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return torch.randn(T, H, dtype=dtype), torch.randn(H, dtype=dtype), torch.randn(H, dtype=dtype)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("T", [1, 2, 9, 120, 273])
@pytest.mark.parametrize("with_state", [False, True])
def test_matches_nn_lstm(backend: str, dtype: torch.dtype, T: int, with_state: bool) -> None:
    ref, fast = _pair(dtype, backend, seed=T)
    x = torch.randn(T, IN, dtype=dtype) * 2
    state = (torch.randn(H, dtype=dtype), torch.randn(H, dtype=dtype)) if with_state else None
    w = _weights(T, dtype)
    assert_close(_run(fast, x, state, w), _run(ref, x, state, w), TOL[dtype])


@pytest.mark.parametrize("backend", BACKENDS)
def test_saturated_gates(backend: str) -> None:
    """Huge pre-activations (exp overflow, tanh = +-1) still give nn.LSTM's values and grads."""
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(9, IN, dtype=torch.float64) * 1e3
    state = (torch.randn(H, dtype=torch.float64), torch.randn(H, dtype=torch.float64))
    w = _weights(9, torch.float64)
    assert_close(_run(fast, x, state, w), _run(ref, x, state, w), 1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_tiny_preactivations(backend: str) -> None:
    """Near 0 the kernels' tanh uses a series: still exact to float64 precision."""
    ref, fast = _pair(torch.float64, backend)
    with torch.no_grad():
        for m in (ref, fast):
            for p in m.parameters():
                p.mul_(1e-4)
    x = torch.randn(7, IN, dtype=torch.float64) * 1e-3
    w = _weights(7, torch.float64)
    got, want = _run(fast, x, None, w), _run(ref, x, None, w)
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-14 * max(1.0, b.abs().max().item()))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("use", ["out", "h_T", "c_T"])
def test_only_one_output_used(backend: str, use: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(6, IN, dtype=torch.float64)
    grads = []
    for m in (ref, fast):
        xg = x.clone().requires_grad_(True)
        out, (h, c) = m(xg)
        {"out": out, "h_T": h, "c_T": c}[use].square().sum().backward()
        grads.append([xg.grad] + [p.grad for p in m.parameters()])
    assert_close(grads[1], grads[0], 1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gradcheck(backend: str) -> None:
    torch.manual_seed(1)
    T, i, h = 4, 3, 2
    args = [torch.randn(*s, dtype=torch.float64, requires_grad=True)
            for s in [(T, i), (h,), (h,), (4 * h, i), (4 * h, h), (4 * h,), (4 * h,)]]
    assert torch.autograd.gradcheck(lambda *a: LSTMSequenceFunction.apply(*a, backend), args)


@pytest.mark.parametrize("backend", BACKENDS)
def test_frozen_parameters_and_no_grad(backend: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    for p in fast.parameters():
        p.requires_grad_(False)
    x = torch.randn(5, IN, dtype=torch.float64, requires_grad=True)
    out, _ = fast(x)
    out.sum().backward()
    assert x.grad is not None and all(p.grad is None for p in fast.parameters())
    with torch.no_grad():
        out2, (h2, c2) = fast(x)
        out_ref, (h_ref, c_ref) = ref(x)
    assert out2.grad_fn is None
    torch.testing.assert_close(out2, out_ref, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(h2, out2[-1])
    torch.testing.assert_close(c2, c_ref.reshape(-1), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_contiguous_inputs(backend: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(IN, 8, dtype=torch.float64).t()  # (8, IN), non-contiguous
    state = (torch.randn(2 * H, dtype=torch.float64)[::2], torch.randn(2 * H, dtype=torch.float64)[1::2])
    w = _weights(8, torch.float64)
    assert_close(_run(fast, x, state, w), _run(ref, x, state, w), 1e-10)


def test_torch_backend_equals_nn_lstm() -> None:
    ref, fast = _pair(torch.float32, "torch")
    x = torch.randn(11, IN)
    w = _weights(11, torch.float32)
    assert_close(_run(fast, x, None, w), _run(ref, x, None, w), 1e-7)


def test_auto_backend_and_errors() -> None:
    _, fast = _pair(torch.float32, "auto")
    out, (h, c) = fast(torch.randn(3, IN))
    assert out.shape == (3, H) and h.shape == (H,) and c.shape == (H,)
    with pytest.raises(ValueError):
        fast(torch.randn(3, 1, IN))  # batched input is not supported
    with pytest.raises(ValueError):
        fast(torch.randn(0, IN))
    with pytest.raises(TypeError):
        fast(torch.randn(3, IN, dtype=torch.float64))  # dtype differs from the weights
    with pytest.raises(ValueError):
        fast(torch.randn(3, IN), (torch.zeros(H + 1), torch.zeros(H)))
    fast.backend = "numba-typo"  # type: ignore[assignment]
    with pytest.raises(ValueError):
        fast(torch.randn(3, IN))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_step_matches_forward(dtype: torch.dtype) -> None:
    _, fast = _pair(dtype, "auto")
    x = torch.randn(30, IN, dtype=dtype)
    state = (torch.randn(H, dtype=dtype), torch.randn(H, dtype=dtype))
    out, (h_T, c_T) = fast(x, state)
    s, steps = state, []
    for x_t in x:
        s = fast.step(x_t, s)
        steps.append(s[0])
    assert s[0].grad_fn is None and s[0].shape == (H,)
    torch.testing.assert_close(torch.stack(steps), out.detach(), rtol=TOL[dtype], atol=TOL[dtype])
    torch.testing.assert_close(s[1], c_T.detach(), rtol=TOL[dtype], atol=TOL[dtype])
    z = fast.zero_state()
    assert z[0].shape == (H,) and not z[0].any() and not z[1].any()


def test_functional_api_default_state() -> None:
    _, fast = _pair(torch.float64, "auto")
    x = torch.randn(4, IN, dtype=torch.float64)
    p = [fast.weight_ih_l0, fast.weight_hh_l0, fast.bias_ih_l0, fast.bias_hh_l0]
    out_a, (h_a, c_a) = lstm_sequence(x, None, *p)
    zeros = (torch.zeros(H, dtype=torch.float64), torch.zeros(H, dtype=torch.float64))
    out_b, (h_b, c_b) = lstm_sequence(x, zeros, *p)
    assert torch.equal(out_a, out_b) and torch.equal(h_a, h_b) and torch.equal(c_a, c_b)


def test_fallback_without_numba() -> None:
    """With numba not importable, the module imports, picks numpy, and still matches nn.LSTM."""
    check_fallback_without_numba("fast_lstm", "FastLSTM", "LSTM")
