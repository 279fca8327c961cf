"""Shared building blocks: MLPs and diagonal-Gaussian helpers (used by every model)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from moveint import activations as acts


def activation(name: str) -> nn.Module:
    """The ``torch.nn`` module (with its default constants) of an activation name.

    Names as in :mod:`moveint.activations` ("leaky_relu" or the torch class name "LeakyReLU").
    """
    return getattr(nn, acts.TORCH_NAMES[acts.canonical(name)])()


def mlp(sizes: Sequence[int], act: str = "leaky_relu", last_activation: bool = True
        ) -> nn.Sequential:
    """``Linear(sizes[0] -> sizes[1])``, activation, ..., optionally an activation at the end.

    Layers sit at even indices (0, 2, 4, ...), as in the original MoVEInt state dicts.
    """
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or last_activation:
            layers.append(activation(act))
    return nn.Sequential(*layers)


def head(n_in: int, n_out: int, act: str | None) -> nn.Sequential:
    """A linear output head, optionally followed by an activation (original-code layout)."""
    return nn.Sequential(nn.Linear(n_in, n_out), *([activation(act)] if act else []))


def std_from_logstd(logstd: torch.Tensor, floor: float = 1e-6) -> torch.Tensor:
    """``std = exp(logstd) + floor`` (PROTOCOL.md §5)."""
    return logstd.exp() + floor


def reparameterize(mu: torch.Tensor, std: torch.Tensor, n: int,
                   generator: torch.Generator | None = None) -> torch.Tensor:
    """``n`` reparameterised samples ``mu + std * eps``: (..., Z) -> (n, ..., Z)."""
    eps = torch.randn((n, *mu.shape), generator=generator, dtype=mu.dtype, device=mu.device)
    return mu + std * eps


def kl_diag_gaussians(mu_q: torch.Tensor, std_q: torch.Tensor, mu_p: torch.Tensor,
                      std_p: torch.Tensor) -> torch.Tensor:
    """Elementwise ``KL(N(mu_q, std_q^2) || N(mu_p, std_p^2))`` of diagonal Gaussians.

    ``log(std_p / std_q) + (std_q^2 + (mu_q - mu_p)^2) / (2 std_p^2) - 1/2``, per dimension.
    """
    var_p = std_p.square()
    return (std_p.log() - std_q.log()
            + (std_q.square() + (mu_q - mu_p).square()) / (2 * var_p) - 0.5)
