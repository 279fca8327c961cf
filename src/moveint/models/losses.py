"""The MoVEInt losses, one pure function per equation of the paper (§III).

Equation numbers are those of the compiled paper, with the LaTeX label: (6) ``eq:gmr-mdn``,
(7) ``eq:robot-elbo``, (8) the separation loss, (9) ``eq:final-loss``.
"""

from __future__ import annotations

import torch

from moveint.models.blocks import kl_diag_gaussians


def mixture_prior(alpha: torch.Tensor, mu: torch.Tensor, std: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. (6): ``mu_hat = sum_i alpha_i mu_i``, ``sigma_hat^2 = sum_i alpha_i sigma_i^2``.

    ``alpha`` (..., N), ``mu`` and ``std`` (..., N, Z) -> mean and std, each (..., Z).
    """
    a = alpha.unsqueeze(-1)
    return (a * mu).sum(-2), (a * std.square()).sum(-2).sqrt()


def reconstruction(x_hat: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Monte-Carlo reconstruction: Eq. (7)'s likelihood term and L_BC (Gaussian, up to constants).

    Squared error summed over target dimensions, averaged over the samples.
    ``x_hat`` (S, K, D), ``x`` (K, D) -> (K,).
    """
    return (x_hat - x).square().sum(-1).mean(0)


def kl_to_prior(mu_q: torch.Tensor, std_q: torch.Tensor, mu_p: torch.Tensor,
                std_p: torch.Tensor) -> torch.Tensor:
    """Eq. (7)'s ``KL(q(z^r|x^r) || p(z^r|x^h))``, mean over latent dims: (K, Z) -> (K,)."""
    return kl_diag_gaussians(mu_q, std_q, mu_p, std_p).mean(-1)


def separation_of_means(mu: torch.Tensor) -> torch.Tensor:
    """Eq. (8), first term: ``sum_{i<j} exp(-||mu_i - mu_j||^2)``. ``mu`` (K, N, Z) -> (K,)."""
    d2 = (mu.unsqueeze(-2) - mu.unsqueeze(-3)).square().sum(-1)  # (K, N, N)
    n = mu.shape[-2]
    iu = torch.triu_indices(n, n, offset=1, device=mu.device)
    return torch.exp(-d2[..., iu[0], iu[1]]).sum(-1)


def temporal_closeness(mu: torch.Tensor) -> torch.Tensor:
    """Eq. (8), second term: ``1 - mean_i exp(-||mu_i(t) - mu_i(t-1)||^2)``; 0 at t = 0.

    ``mu`` (K, N, Z) for consecutive windows of one trajectory -> (K,).
    """
    return _closeness(mu, summed=-1)  # sum over Z -> (K-1, N), mean over N


def _closeness(mu: torch.Tensor, summed: int) -> torch.Tensor:
    """``1 - mean(exp(-sum of squared changes over axis summed))`` per window; 0 at t = 0."""
    d2 = (mu[1:] - mu[:-1]).square().sum(summed)
    return torch.cat([mu.new_zeros(1), 1 - torch.exp(-d2).mean(-1)])


def temporal_closeness_original(mu: torch.Tensor) -> torch.Tensor:
    """The original code's reduction of Eq. (8)'s second term (PROTOCOL.md §7 recipe, not the
    paper's): ``1 - mean_z exp(-sum_i (mu_iz(t) - mu_iz(t-1))^2)``, summed over the components
    and averaged over the latent dimensions; 0 at t = 0. ``mu`` (K, N, Z) -> (K,).
    """
    return _closeness(mu, summed=-2)  # sum over N -> (K-1, Z), mean over Z


TEMPORAL_REDUCTIONS = {"paper": temporal_closeness, "original": temporal_closeness_original}


def entropy_cost(alpha: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Eq. (8), third term: ``sum_i alpha_i ln alpha_i`` (negative entropy). (K, N) -> (K,)."""
    return (alpha * torch.log(alpha.clamp_min(eps))).sum(-1)


def separation_loss(mu: torch.Tensor, alpha: torch.Tensor, temporal: str = "paper"
                    ) -> torch.Tensor:
    """Eq. (8): ``L_sep`` = separation of means + temporal closeness + entropy cost, per window.

    ``temporal``: "paper" (Eq. 8 as written) or "original" (the original code's reduction).
    """
    return separation_of_means(mu) + TEMPORAL_REDUCTIONS[temporal](mu) + entropy_cost(alpha)


def total_loss(recon_vae: torch.Tensor, recon_bc: torch.Tensor, kl: torch.Tensor,
               sep: torch.Tensor, beta: float) -> torch.Tensor:
    """Eq. (9) per window, ``L_BC - ELBO + beta L_sep``, averaged over the trajectory's windows.

    ``-ELBO = recon_vae + beta KL``; all inputs (K,) -> scalar.
    """
    return (recon_vae + recon_bc + beta * (kl + sep)).mean()
