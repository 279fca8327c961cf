"""MILD (Prasad et al. 2023) as published: VAE + one HMM per action over the joint latent.

Everything follows /work/shared/BASELINES.md §A (section numbers below refer to it):

- ``VAE``: §A1 (D -> 40 -> 20 LReLU, mean / log-std heads 20 -> 5, sigma = exp + 1e-8,
  decoder 5 -> 20 -> 40 LReLU -> D linear, plus the unused legacy ``latent`` layer).
- ``MILD``: the human VAE (shared by both humans in the HHI stage) and, when the second agent
  has its own VAE (the HRI stage's robot), the robot VAE.
- Losses (§A2, §A3), one pure function each: ``reconstruction_sum`` (plain SUM over the 11
  decodes, windows and dims), ``kl_diag_full`` (analytic KL of a diagonal posterior to a
  full-covariance state block), ``hhi_loss`` (KL meaned over windows), ``hri_loss`` (KL summed
  over windows), the v2 / v3 conditional terms.
- The HMM (§A2 "HMM refit"): ``kbins_init`` + ``em`` with pbdlib's semantics (R = reg^2 I,
  at least 4 iterations, mean per-trajectory log-likelihood gain < 1e-4, the reg_finish quirk).
  The E-step and the GMR come from ``moveint.models.gmr``.

hmmlearn is not used for the EM: its full-covariance M-step adds ``covars_prior / sum(gamma)``
(a MAP prior) rather than a fixed R, its ``min_covar`` only enters its own initialisation, it
refuses the non-row-stochastic k-bins transition matrix, and it has no minimum iteration
count. Those four are exactly the places where §A is specific, so the ~40-line EM is ours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from moveint.models import gmr
from moveint.models.blocks import head, mlp, reparameterize, std_from_logstd
from moveint.models.config import JsonConfig
from moveint.models.gmr import HMM

VARIANTS = (1, 2, 3)
_REALMIN = np.finfo(np.float64).tiny


@dataclass
class MILDConfig(JsonConfig):
    """Architecture, loss and HMM settings (BASELINES.md §A5 published flags as defaults)."""

    input_dim: int  # human window (90)
    target_dim: int  # second agent's window: 90 (HHI partner), 20 (Pepper), 35 (Yumi)
    stage: str = "hhi"  # "hhi" (§A2) or "hri" (§A3)
    shared: bool = True  # HHI: one VAE for both agents (needs input_dim == target_dim)
    hidden: tuple[int, ...] = (40, 20)
    latent_dim: int = 5
    num_states: int = 6  # --ssm-components 6
    num_actions: int = 4
    beta: float = 0.005
    mc_samples: int = 10  # --mce-samples; plus the posterior mean = 11 decodes
    std_floor: float = 1e-8
    activation: str = "leaky_relu"
    cov_reg: float = 5e-3  # --cov-reg; pbdlib: R = cov_reg^2 I
    kbins_reg: float = 1e-8
    em_max_iter: int = 40
    em_min_iter: int = 3  # convergence is checked from (0-based) iteration 3 on
    em_tol: float = 1e-4  # on the mean per-trajectory log-likelihood
    prior_steps: int = 1000
    variant: int = 2  # HRI only: 1, 2 or 3 (§A3)
    cov_cond: bool = False  # HRI only: the ".2" suffix (§A3)
    dataset: str = ""
    window: int = 5

    def __post_init__(self) -> None:
        if self.stage not in ("hhi", "hri"):
            raise ValueError(f"stage must be 'hhi' or 'hri', not '{self.stage}'")
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, not {self.variant}")
        if self.stage == "hhi" and self.shared and self.input_dim != self.target_dim:
            raise ValueError("a shared HHI VAE needs input_dim == target_dim")


class VAE(nn.Module):
    """§A1: the VAE used for humans and robots alike."""

    def __init__(self, dim: int, hidden: tuple[int, ...] = (40, 20), latent: int = 5,
                 act: str = "leaky_relu", std_floor: float = 1e-8) -> None:
        super().__init__()
        self.std_floor = std_floor
        self.encoder = mlp([dim, *hidden], act, last_activation=True)
        self.latent = nn.Linear(hidden[-1], latent)  # legacy layer, never used (§A1 oddity)
        self.post_mean = head(hidden[-1], latent, None)
        self.post_logstd = head(hidden[-1], latent, None)
        self.decoder = mlp([latent, *reversed(hidden), dim], act, last_activation=False)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(T, D) -> posterior mean and std, each (T, Z); std = exp(log-std) + 1e-8."""
        f = self.encoder(x)
        return self.post_mean(f), std_from_logstd(self.post_logstd(f), self.std_floor)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)


class MILD(nn.Module):
    """The networks of one MILD stage: ``human`` VAE and, unless shared, ``robot`` VAE."""

    def __init__(self, cfg: MILDConfig) -> None:
        super().__init__()
        self.cfg = cfg
        kw = dict(hidden=cfg.hidden, latent=cfg.latent_dim, act=cfg.activation,
                  std_floor=cfg.std_floor)
        self.human = VAE(cfg.input_dim, **kw)
        shared = cfg.stage == "hhi" and cfg.shared
        self.robot = None if shared else VAE(cfg.target_dim, **kw)

    @property
    def second(self) -> VAE:
        """The VAE of the generated agent (the shared human VAE in a shared HHI model)."""
        return self.human if self.robot is None else self.robot


# ---- losses (one pure function per term) -----------------------------------------------------

def mc_latents(mu: torch.Tensor, std: torch.Tensor, n: int,
               generator: torch.Generator | None = None) -> torch.Tensor:
    """§A2: ``n`` reparameterised draws (s = 0..n-1) then the posterior mean (s = n).

    (T, Z) -> (n + 1, T, Z).
    """
    return torch.cat([reparameterize(mu, std, n, generator), mu.unsqueeze(0)])


def reconstruction_sum(x_hat: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """§A2 / §A3 reconstruction: squared error SUMMED over decodes, windows and dims.

    ``x_hat`` (S, T, D), ``x`` (T, D) -> scalar. (Summing this over the agents gives §A2's.)
    """
    return (x_hat - x).square().sum()


def kl_diag_full(mu_q: torch.Tensor, std_q: torch.Tensor, mu_p: torch.Tensor,
                 chol_p: torch.Tensor) -> torch.Tensor:
    """Analytic KL(N(mu_q, diag std_q^2) || N(mu_p, L L^T)) per window (§A2 "Loss").

    ½[tr(Σp⁻¹ Σq) + (μp − μq)ᵀ Σp⁻¹ (μp − μq) − Z + ln|Σp| − ln|Σq|], summed over the Z dims.
    ``mu_q``, ``std_q``, ``mu_p`` (T, Z), ``chol_p`` (T, Z, Z) lower -> (T,).
    """
    z = mu_q.shape[-1]
    m = torch.linalg.solve_triangular(chol_p, torch.diag_embed(std_q), upper=False)  # (T, Z, Z)
    d = torch.linalg.solve_triangular(chol_p, (mu_p - mu_q).unsqueeze(-1), upper=False)
    logdet_p = 2 * torch.diagonal(chol_p, dim1=-2, dim2=-1).log().sum(-1)
    logdet_q = 2 * std_q.log().sum(-1)
    return 0.5 * (m.square().sum((-2, -1)) + d.square().sum((-2, -1)) - z + logdet_p - logdet_q)


def hhi_loss(recon: torch.Tensor, kl_1: torch.Tensor | None, kl_2: torch.Tensor | None,
             beta: float) -> torch.Tensor:
    """§A2: L = recon + β[(1/T)Σ_t KL_1,t + (1/T)Σ_t KL_2,t]; no KL (None) in epoch 0.

    ``recon`` scalar (already summed over both agents), ``kl_i`` (T,) -> scalar.
    """
    if kl_1 is None or kl_2 is None:
        return recon
    return recon + beta * (kl_1.mean() + kl_2.mean())


def hri_loss(recon: torch.Tensor, cond: torch.Tensor, kl: torch.Tensor | None,
             beta: float) -> torch.Tensor:
    """§A3: L = recon + L_cond + β Σ_t KL_t (KL SUMMED over windows); no KL (None) in epoch 0."""
    if kl is None:
        return recon + cond
    return recon + cond + beta * kl.sum()


def cond_latents_v2(z_h: np.ndarray, h: np.ndarray, hmm: HMM,
                    obs_cov: np.ndarray | None) -> np.ndarray:
    """§A3 v2: condition each human sample with h = alpha_t: (S, T, Zh) -> GMR means (S, T, Zr)."""
    mean, _ = gmr.gmr(z_h, np.broadcast_to(h, (*z_h.shape[:-1], h.shape[-1])), hmm.mu,
                      hmm.sigma, obs_cov, with_cov=False)
    return mean


def cond_latents_v3(mu_h: np.ndarray, h: np.ndarray, hmm: HMM, obs_cov: np.ndarray | None,
                    eps: np.ndarray) -> np.ndarray:
    """§A3 v3: condition the posterior mean, draw μ̂_t + L ε (L: jittered Cholesky of Σ̂_t) and
    append μ̂_t. ``mu_h`` (T, Zh), ``eps`` (S, T, Zr) -> (S + 1, T, Zr)."""
    mean, cov = gmr.gmr(mu_h, h, hmm.mu, hmm.sigma, obs_cov, with_cov=True)
    chol = gmr.cholesky_jitter(0.5 * (cov + np.swapaxes(cov, -1, -2)))  # (T, Zr, Zr)
    draws = mean + (chol @ eps[..., None])[..., 0]
    return np.concatenate([draws, mean[None]])


# ---- the HMM (pbdlib semantics, §A2 "HMM refit") ---------------------------------------------

def kbins_init(seqs: list[np.ndarray], num_states: int, reg: float = 1e-8) -> HMM:
    """Time-based k-bins initialisation (§A2 step 2).

    Each sequence (T_n, D) is cut at round(linspace(0, T_n, K + 1)); state i gets the mean and
    unbiased covariance (+ ``reg`` I) of bin i pooled over sequences. A = 0.01 everywhere,
    A_ii = 1 - K/T̄, A_i,i+1 = K/T̄ (i < K - 1), A_KK = 1, rows NOT renormalised; π uniform.
    """
    k = num_states
    d = seqs[0].shape[-1]
    bounds = [np.round(np.linspace(0, len(s), k + 1)).astype(int) for s in seqs]
    mu = np.empty((k, d))
    sigma = np.empty((k, d, d))
    for i in range(k):
        data = np.concatenate([s[b[i]:b[i + 1]] for s, b in zip(seqs, bounds, strict=True)])
        if len(data) < 2:  # cannot happen for MILD's sequence lengths; keep EM defined anyway
            data = np.concatenate(seqs)
        mu[i] = data.mean(0)
        sigma[i] = np.cov(data.T, ddof=1).reshape(d, d) + reg * np.eye(d)
    t_mean = float(np.mean([len(s) for s in seqs]))
    A = np.full((k, k), 0.01)
    for i in range(k - 1):
        A[i, i] = 1.0 - k / t_mean
        A[i, i + 1] = k / t_mean
    A[-1, -1] = 1.0
    return HMM(np.full(k, 1.0 / k), A, mu, sigma)


@dataclass
class EMInfo:
    iterations: int
    converged: bool
    log_likelihood: list[float]  # mean per-trajectory log-likelihood of each E-step


def em(seqs: list[np.ndarray], hmm: HMM, reg: float, max_iter: int = 40, min_iter: int = 3,
       tol: float = 1e-4, reg_finish: bool = True) -> tuple[HMM, EMInfo]:
    """Baum-Welch with full covariances, pbdlib semantics (§A2 step 3).

    M-step: γ-weighted μ_i and Σ_i + R with R = reg² I; π = mean γ at t = 1; A from ξ.
    Stops at (0-based) iteration ≥ ``min_iter`` once the mean per-trajectory log-likelihood
    gain is < ``tol``; then the covariances are recomputed without R and R is re-added inside
    the per-state loop (``reg_finish``), so state i ends with (K − i) R.
    """
    x = np.concatenate(seqs)  # (N, D)
    lengths = [len(s) for s in seqs]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    d = x.shape[-1]
    k = hmm.num_states
    r = reg ** 2 * np.eye(d)
    history: list[float] = []
    for it in range(max_iter):
        gam, xi, trans_den, lls = gmr.forward_backward_many(
            gmr.gaussian_logpdf(x, hmm.mu, hmm.sigma), lengths, hmm.pi, hmm.A)  # (N, K) ...
        w = gam / (gam.sum(0) + _REALMIN)  # per-state normalised weights
        mu, scatter = gmr.weighted_moments(x, w)  # (K, D), (K, D, D)
        pi = gam[starts].mean(0)  # mean of gamma at t = 1
        A = xi / (trans_den[:, None] + _REALMIN)
        history.append(float(np.mean(lls)))
        hmm = HMM(pi, A, mu, scatter + r)
        if it >= min_iter and history[-1] - history[-2] < tol:
            if reg_finish:
                hmm = HMM(pi, A, mu, scatter + (k - np.arange(k))[:, None, None] * r)
            return hmm, EMInfo(it + 1, True, history)
    return hmm, EMInfo(max_iter, False, history)


def fit_hmm(seqs: list[np.ndarray], cfg: MILDConfig) -> tuple[HMM, EMInfo]:
    """A NEW HMM (no warm start) for one action's latent sequences (§A2 "HMM refit")."""
    init = kbins_init(seqs, cfg.num_states, cfg.kbins_reg)
    return em(seqs, init, cfg.cov_reg, cfg.em_max_iter, cfg.em_min_iter, cfg.em_tol)


def stack_hmms(hmms: list[HMM]) -> dict[str, np.ndarray]:
    """Per-action HMMs -> numeric arrays (n_actions, ...) for an .npz file."""
    return {"pi": np.stack([h.pi for h in hmms]), "A": np.stack([h.A for h in hmms]),
            "mu": np.stack([h.mu for h in hmms]), "sigma": np.stack([h.sigma for h in hmms])}


def unstack_hmms(arrays: dict[str, np.ndarray]) -> list[HMM]:
    return [HMM(*(np.asarray(arrays[k][a], dtype=np.float64) for k in ("pi", "A", "mu", "sigma")))
            for a in range(len(arrays["pi"]))]


def state_priors(hmm: HMM, length: int, block: slice, steps: int = 1000
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-window prior N(μ_{k_t}, Σ_{k_t}) of one agent's block (§A2 "Prior state").

    k_t = argmax of the transition-only forward variable; blocks Cholesky-factorised with
    jitter. -> mean (T, Z) and lower Cholesky factor (T, Z, Z), float32.
    """
    k_t = gmr.prior_states(hmm.pi, hmm.A, length, steps)
    chol = gmr.cholesky_jitter(hmm.sigma[:, block, block])  # (K, Z, Z)
    return (torch.as_tensor(hmm.mu[k_t, block], dtype=torch.float32),
            torch.as_tensor(chol[k_t], dtype=torch.float32))


@torch.no_grad()
def encode_mean(vae: VAE, x: torch.Tensor) -> np.ndarray:
    """Posterior means (eval mode, no samples) as float64: (T, D) -> (T, Z)."""
    return vae.encode(x)[0].double().numpy()


@torch.no_grad()
def predict(model: MILD, hmm: HMM, x_h: torch.Tensor) -> dict[str, np.ndarray]:
    """§A4: encode the human windows, forward variable on the human marginal of the TRUE
    action's HMM, GMR mean with h = alpha_t (no sampling), decoded by the second agent's VAE.

    ``x_h`` (T, input_dim) -> {"robot": (T, target_dim), "alpha": (T, K)}. cov-cond (HRI only)
    adds the posterior's diagonal covariance to the gains, not to the emissions.
    """
    mu_h, std_h = model.human.encode(x_h)
    obs_cov = None
    if model.cfg.stage == "hri" and model.cfg.cov_cond:
        obs_cov = std_h.double().square().numpy()
    mean, alpha = gmr.online_gmr(hmm, mu_h.double().numpy(), obs_cov)
    robot = model.second.decode(torch.as_tensor(mean, dtype=torch.float32))
    return {"robot": robot.numpy(), "alpha": alpha}


__all__ = ["EMInfo", "MILD", "MILDConfig", "VAE", "cond_latents_v2", "cond_latents_v3", "em",
           "encode_mean", "fit_hmm", "hhi_loss", "hri_loss", "kbins_init", "kl_diag_full",
           "mc_latents", "predict", "reconstruction_sum", "stack_hmms", "state_priors",
           "unstack_hmms"]
