"""FastGRU / gru_sequence must match torch.nn.GRU (outputs and every gradient)."""

from __future__ import annotations

import pytest
import torch
from rnn_harness import BACKENDS, TOL, assert_close, check_fallback_without_numba, pair

from moveint.models.fast_gru import FastGRU, GRUSequenceFunction, gru_sequence

IN, H = 5, 4


def _pair(dtype: torch.dtype, backend: str, seed: int = 0) -> tuple[torch.nn.Module, FastGRU]:
    return pair(torch.nn.GRU, FastGRU, IN, H, dtype, backend, seed)  # type: ignore[return-value]


def _run(model: torch.nn.Module, x: torch.Tensor, h0: torch.Tensor | None,
         w_out: torch.Tensor, w_h: torch.Tensor) -> list[torch.Tensor]:
    """Output, h_T and the gradients of a random linear loss w.r.t. x, h0 and the parameters."""
    x = x.detach().clone().requires_grad_(True)
    h0 = None if h0 is None else h0.detach().clone().requires_grad_(True)
    model.zero_grad(set_to_none=True)
    if isinstance(model, torch.nn.GRU):
        out, h_T = model(x, None if h0 is None else h0[None])
    else:
        out, h_T = model(x, h0)
    h_T = h_T.reshape(-1)
    ((out * w_out).sum() + (h_T * w_h).sum()).backward()
    res = [out.detach(), h_T.detach(), x.grad] + [p.grad for p in model.parameters()]
    return res + ([] if h0 is None else [h0.grad])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("T", [1, 2, 7, 100, 273])
@pytest.mark.parametrize("with_h0", [False, True])
def test_matches_nn_gru(backend: str, dtype: torch.dtype, T: int, with_h0: bool) -> None:
    ref, fast = _pair(dtype, backend, seed=T)
    x = torch.randn(T, IN, dtype=dtype) * 2
    h0 = torch.randn(H, dtype=dtype) if with_h0 else None
    w_out, w_h = torch.randn(T, H, dtype=dtype), torch.randn(H, dtype=dtype)
    assert_close(_run(fast, x, h0, w_out, w_h), _run(ref, x, h0, w_out, w_h), TOL[dtype])


@pytest.mark.parametrize("backend", BACKENDS)
def test_saturated_gates(backend: str) -> None:
    """Huge pre-activations (exp overflow) still give the nn.GRU values and gradients."""
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(9, IN, dtype=torch.float64) * 1e3
    h0 = torch.randn(H, dtype=torch.float64)
    w_out, w_h = torch.randn(9, H, dtype=torch.float64), torch.randn(H, dtype=torch.float64)
    assert_close(_run(fast, x, h0, w_out, w_h), _run(ref, x, h0, w_out, w_h), 1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("use", ["out", "h_T"])
def test_only_one_output_used(backend: str, use: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(6, IN, dtype=torch.float64)
    grads = []
    for m in (ref, fast):
        xg = x.clone().requires_grad_(True)
        out, h_T = m(xg)
        (out.square().sum() if use == "out" else h_T.square().sum()).backward()
        grads.append([xg.grad] + [p.grad for p in m.parameters()])
    assert_close(grads[1], grads[0], 1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gradcheck(backend: str) -> None:
    torch.manual_seed(1)
    T, i, h = 4, 3, 2
    args = [torch.randn(*s, dtype=torch.float64, requires_grad=True)
            for s in [(T, i), (h,), (3 * h, i), (3 * h, h), (3 * h,), (3 * h,)]]
    assert torch.autograd.gradcheck(lambda *a: GRUSequenceFunction.apply(*a, backend), args)


@pytest.mark.parametrize("backend", BACKENDS)
def test_partial_requires_grad_and_no_grad(backend: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(5, IN, dtype=torch.float64, requires_grad=True)  # params frozen below
    for p in fast.parameters():
        p.requires_grad_(False)
    out, _ = fast(x)
    out.sum().backward()
    out_ref, _ = ref(x.detach().requires_grad_(True))
    assert x.grad is not None and all(p.grad is None for p in fast.parameters())
    with torch.no_grad():
        out2, h2 = fast(x)
    assert out2.grad_fn is None
    torch.testing.assert_close(out2, out_ref.detach(), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(h2, out2[-1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_contiguous_inputs(backend: str) -> None:
    ref, fast = _pair(torch.float64, backend)
    x = torch.randn(IN, 8, dtype=torch.float64).t()  # (8, IN) non-contiguous
    w_out, w_h = torch.randn(8, H, dtype=torch.float64), torch.randn(H, dtype=torch.float64)
    h0 = torch.randn(2 * H, dtype=torch.float64)[::2]
    assert_close(_run(fast, x, h0, w_out, w_h), _run(ref, x, h0, w_out, w_h), 1e-10)


def test_torch_backend_equals_nn_gru() -> None:
    ref, fast = _pair(torch.float32, "torch")
    x = torch.randn(11, IN)
    w_out, w_h = torch.randn(11, H), torch.randn(H)
    assert_close(_run(fast, x, None, w_out, w_h), _run(ref, x, None, w_out, w_h), 1e-7)


def test_auto_backend_and_errors() -> None:
    _, fast = _pair(torch.float32, "auto")
    out, h_T = fast(torch.randn(3, IN))
    assert out.shape == (3, H) and h_T.shape == (H,)
    with pytest.raises(ValueError):
        fast(torch.randn(3, 1, IN))  # batched input is not supported
    with pytest.raises(ValueError):
        fast(torch.randn(0, IN))
    with pytest.raises(TypeError):
        fast(torch.randn(3, IN, dtype=torch.float64))  # dtype differs from the weights
    fast.backend = "numba-typo"  # type: ignore[assignment]
    with pytest.raises(ValueError):
        fast(torch.randn(3, IN))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_step_matches_forward(dtype: torch.dtype) -> None:
    _, fast = _pair(dtype, "auto")
    x, h0 = torch.randn(30, IN, dtype=dtype), torch.randn(H, dtype=dtype)
    out, h_T = fast(x, h0)
    h, steps = h0, []
    for x_t in x:
        h = fast.step(x_t, h)
        steps.append(h)
    assert h.grad_fn is None and h.shape == (H,)
    torch.testing.assert_close(torch.stack(steps), out.detach(), rtol=TOL[dtype], atol=TOL[dtype])
    torch.testing.assert_close(h, h_T.detach(), rtol=TOL[dtype], atol=TOL[dtype])


def test_functional_api_default_h0() -> None:
    _, fast = _pair(torch.float64, "auto")
    x = torch.randn(4, IN, dtype=torch.float64)
    p = [fast.weight_ih_l0, fast.weight_hh_l0, fast.bias_ih_l0, fast.bias_hh_l0]
    out_a, h_a = gru_sequence(x, None, *p)
    out_b, h_b = gru_sequence(x, torch.zeros(H, dtype=torch.float64), *p)
    assert torch.equal(out_a, out_b) and torch.equal(h_a, h_b)


def test_fallback_without_numba() -> None:
    """With numba not importable, the module imports, picks numpy, and still matches nn.GRU."""
    check_fallback_without_numba("fast_gru", "FastGRU", "GRU")
