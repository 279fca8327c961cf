"""The MoVEInt loss terms against torch.distributions and hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

from moveint.models import losses
from moveint.models.blocks import kl_diag_gaussians


def test_kl_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mu_q, mu_p = torch.randn(7, 5, generator=g), torch.randn(7, 5, generator=g)
    std_q = torch.rand(7, 5, generator=g) + 0.1
    std_p = torch.rand(7, 5, generator=g) + 0.1
    ref = kl_divergence(Normal(mu_q, std_q), Normal(mu_p, std_p))
    torch.testing.assert_close(kl_diag_gaussians(mu_q, std_q, mu_p, std_p), ref)
    torch.testing.assert_close(losses.kl_to_prior(mu_q, std_q, mu_p, std_p), ref.mean(-1))
    assert kl_diag_gaussians(mu_q, std_q, mu_q, std_q).abs().max() < 1e-6


def test_mixture_prior_eq6():
    alpha = torch.tensor([[0.25, 0.75]])
    mu = torch.tensor([[[0.0, 2.0], [4.0, -2.0]]])
    std = torch.tensor([[[1.0, 2.0], [3.0, 1.0]]])
    m, s = losses.mixture_prior(alpha, mu, std)
    torch.testing.assert_close(m, torch.tensor([[3.0, -1.0]]))
    torch.testing.assert_close(s, torch.tensor([[math.sqrt(0.25 + 0.75 * 9),
                                                 math.sqrt(0.25 * 4 + 0.75)]]))


def test_separation_of_means_hand_computed():
    # N = 3 components in 2-D; squared distances 1 (0-1), 4 (0-2), 5 (1-2)
    mu = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]]])
    want = math.exp(-1) + math.exp(-4) + math.exp(-5)
    torch.testing.assert_close(losses.separation_of_means(mu), torch.tensor([want]))


def test_temporal_closeness_hand_computed():
    mu = torch.tensor([[[0.0], [0.0]], [[1.0], [2.0]], [[1.0], [2.0]]])  # (K=3, N=2, Z=1)
    want = [0.0, 1 - (math.exp(-1) + math.exp(-4)) / 2, 0.0]
    torch.testing.assert_close(losses.temporal_closeness(mu), torch.tensor(want))


def test_original_temporal_reduction_hand_computed():
    """The original code's form sums the squared change over the components and averages the
    exp over the latent dims; the paper's sums over latent dims and averages over components."""
    mu = torch.tensor([[[0.0, 0.0], [0.0, 0.0]],  # (K=2, N=2, Z=2)
                       [[1.0, 0.0], [2.0, 0.0]]])
    # squared change per (component, dim): [[1, 0], [4, 0]]
    original = 1 - (math.exp(-(1 + 4)) + math.exp(-(0 + 0))) / 2  # over Z of exp(-sum over N)
    paper = 1 - (math.exp(-(1 + 0)) + math.exp(-(4 + 0))) / 2  # over N of exp(-sum over Z)
    assert abs(original - paper) > 0.1
    torch.testing.assert_close(losses.temporal_closeness_original(mu), torch.tensor([0.0, original]))
    torch.testing.assert_close(losses.temporal_closeness(mu), torch.tensor([0.0, paper]))
    alpha = torch.full((2, 2), 0.5)
    torch.testing.assert_close(
        losses.separation_loss(mu, alpha, "original") - losses.separation_loss(mu, alpha),
        torch.tensor([0.0, original - paper]))


def test_entropy_cost_hand_computed():
    alpha = torch.tensor([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0], [0.2, 0.3, 0.5]])
    want = [math.log(0.5), 0.0, 0.2 * math.log(0.2) + 0.3 * math.log(0.3) + 0.5 * math.log(0.5)]
    torch.testing.assert_close(losses.entropy_cost(alpha), torch.tensor(want))
    assert torch.isfinite(torch.autograd.functional.jacobian(losses.entropy_cost, alpha)).all()


def test_separation_loss_is_sum_of_terms():
    g = torch.Generator().manual_seed(3)
    mu = torch.randn(6, 3, 5, generator=g)
    alpha = torch.softmax(torch.randn(6, 3, generator=g), -1)
    total = losses.separation_loss(mu, alpha)
    parts = (losses.separation_of_means(mu) + losses.temporal_closeness(mu)
             + losses.entropy_cost(alpha))
    torch.testing.assert_close(total, parts)


def test_reconstruction_and_total():
    x = torch.zeros(2, 3)
    x_hat = torch.stack([torch.ones(2, 3), 3 * torch.ones(2, 3)])  # SSE 3 and 27 -> mean 15
    torch.testing.assert_close(losses.reconstruction(x_hat, x), torch.tensor([15.0, 15.0]))
    t = losses.total_loss(torch.tensor([1.0, 3.0]), torch.tensor([2.0, 2.0]),
                          torch.tensor([10.0, 0.0]), torch.tensor([0.0, 20.0]), beta=0.5)
    assert t.item() == pytest.approx(np.mean([1 + 2 + 0.5 * 10, 3 + 2 + 0.5 * 20]))
