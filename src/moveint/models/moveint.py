"""MoVEInt (paper §III): a recurrent MDN policy over human windows and a robot VAE.

The MDN maps each human window to N latent "expert" Gaussians; a GRU over the MDN encoder
features gives the mixture weights alpha. Their moment-matched combination (Eq. 6) is the prior
of the robot VAE (Eq. 7) and, at test time, the policy whose mean is decoded into the next
robot window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import nn

from moveint.errors import ConfigError
from moveint.models import losses
from moveint.models.blocks import head, mlp, reparameterize, std_from_logstd
from moveint.models.config import JsonConfig
from moveint.models.fast_gru import FastGRU


@dataclass
class MoVEIntConfig(JsonConfig):
    """Architecture and loss settings (PROTOCOL.md §5 defaults)."""

    input_dim: int
    target_dim: int
    hidden: tuple[int, ...] = (40, 20)  # encoder sizes; the decoder mirrors them
    latent_dim: int = 5
    num_components: int = 3
    beta: float = 1e-3
    mc_samples: int = 10  # Monte-Carlo samples for each reconstruction term
    std_floor: float = 1e-6
    activation: str = "leaky_relu"
    # Original-code layout (PROTOCOL.md §7) puts an activation after the output heads and the
    # decoder's last layer; off by default (it cannot emit negative values well), on for imports.
    head_activation: bool = False
    decoder_output_activation: bool = False
    # Eq. (8)'s temporal term: "paper" (sum over latent dims, mean over components) or
    # "original" (the original code: sum over components, mean over latent dims)
    temporal_reduction: str = "paper"
    dataset: str = ""
    window: int = 5

    def __post_init__(self) -> None:
        if self.temporal_reduction not in losses.TEMPORAL_REDUCTIONS:
            raise ConfigError(f"MoVEIntConfig.temporal_reduction = {self.temporal_reduction!r}: "
                              f"must be one of {sorted(losses.TEMPORAL_REDUCTIONS)}")

    @classmethod
    def for_dataset(cls, info: Any, **overrides: Any) -> MoVEIntConfig:
        """Per-dataset defaults: (40, 20) / latent 5; Handovers (80, 40) / latent 10."""
        kw: dict[str, Any] = dict(input_dim=info.input_dim, target_dim=info.target_dim,
                                  dataset=info.name, window=info.window)
        if info.name.startswith("handover"):
            kw.update(hidden=(80, 40), latent_dim=10)
        kw.update(overrides)
        return cls(**kw)


class MDNOutput(NamedTuple):
    mu: torch.Tensor  # (K, N, Z) component means
    std: torch.Tensor  # (K, N, Z) component stds
    alpha: torch.Tensor  # (K, N) mixture weights
    h: torch.Tensor  # (H,) final GRU state


class LossTerms(NamedTuple):
    total: torch.Tensor
    recon_vae: torch.Tensor
    recon_bc: torch.Tensor
    kl: torch.Tensor
    sep: torch.Tensor


class HumanMDN(nn.Module):
    """Recurrent MDN over human windows (state-dict names follow the original code)."""

    def __init__(self, cfg: MoVEIntConfig) -> None:
        super().__init__()
        n, z, act = cfg.num_components, cfg.latent_dim, cfg.activation
        feat = cfg.hidden[-1]
        head_act = act if cfg.head_activation else None
        self.n, self.z, self.std_floor = n, z, cfg.std_floor
        self.human_encoder = mlp([cfg.input_dim, *cfg.hidden], act, last_activation=True)
        self.human_mean = head(feat, n * z, head_act)
        self.human_logstd = head(feat, n * z, head_act)
        self.human_rnn = FastGRU(feat, n * z)
        self.segment_logits = nn.Sequential(nn.Linear(n * z, n))

    def forward(self, x: torch.Tensor, h0: torch.Tensor | None = None) -> MDNOutput:
        """``x`` (K, input_dim) consecutive windows of one trajectory."""
        feat = self.human_encoder(x)  # (K, F)
        mu = self.human_mean(feat).view(-1, self.n, self.z)  # component-major (N, Z)
        std = std_from_logstd(self.human_logstd(feat).view(-1, self.n, self.z), self.std_floor)
        out, h = self.human_rnn(feat, h0)  # (K, N Z)
        alpha = torch.softmax(self.segment_logits(out), dim=-1)
        return MDNOutput(mu, std, alpha, h)


class MoVEInt(nn.Module):
    """The full model: ``HumanMDN`` policy + robot VAE (encoder, posterior heads, decoder)."""

    def __init__(self, cfg: MoVEIntConfig) -> None:
        super().__init__()
        self.cfg = cfg
        act = cfg.activation
        head_act = act if cfg.head_activation else None
        self.human_encoder = HumanMDN(cfg)
        self.robot_encoder = mlp([cfg.target_dim, *cfg.hidden], act, last_activation=True)
        self.robot_mean = head(cfg.hidden[-1], cfg.latent_dim, head_act)
        self.robot_std = head(cfg.hidden[-1], cfg.latent_dim, None)  # log-std
        self.robot_decoder = mlp([cfg.latent_dim, *reversed(cfg.hidden), cfg.target_dim], act,
                                 last_activation=cfg.decoder_output_activation)

    # -- policy -----------------------------------------------------------------------------
    def policy(self, x_h: torch.Tensor, h0: torch.Tensor | None = None
               ) -> tuple[MDNOutput, torch.Tensor, torch.Tensor]:
        """The MDN components and their Eq. (6) combination: (mdn, mu_hat (K, Z), std_hat)."""
        mdn = self.human_encoder(x_h, h0)
        mu_hat, std_hat = losses.mixture_prior(mdn.alpha, mdn.mu, mdn.std)
        return mdn, mu_hat, std_hat

    @torch.no_grad()
    def predict(self, x_h: torch.Tensor, h0: torch.Tensor | None = None,
                components: bool = False) -> dict[str, torch.Tensor]:
        """Deterministic online prediction: the combined latent mean, decoded.

        Runs the GRU from ``h0`` (zero) over the windows in order, exactly what an online
        controller sees. Returns ``robot`` (K, target_dim), ``alpha`` (K, N), ``h`` and, with
        ``components``, each component's decoded mean (K, N, target_dim).
        """
        mdn, mu_hat, _ = self.policy(x_h, h0)
        out = {"robot": self.robot_decoder(mu_hat), "alpha": mdn.alpha, "h": mdn.h}
        if components:
            out["components"] = self.robot_decoder(mdn.mu)
        return out

    # -- training ---------------------------------------------------------------------------
    def loss(self, x_h: torch.Tensor, x_r: torch.Tensor,
             generator: torch.Generator | None = None) -> LossTerms:
        """Eq. (9) for one trajectory: ``x_h`` (K, input_dim), ``x_r`` (K, target_dim)."""
        cfg = self.cfg
        mdn, mu_p, std_p = self.policy(x_h)
        enc = self.robot_encoder(x_r)
        mu_q = self.robot_mean(enc)
        std_q = std_from_logstd(self.robot_std(enc), cfg.std_floor)
        s = cfg.mc_samples
        z = torch.cat([reparameterize(mu_q, std_q, s, generator),  # posterior samples
                       reparameterize(mu_p, std_p, s, generator)])  # policy (BC) samples
        x_hat = self.robot_decoder(z)  # (2S, K, D), one decoder call for both terms
        recon_vae = losses.reconstruction(x_hat[:s], x_r)
        recon_bc = losses.reconstruction(x_hat[s:], x_r)
        kl = losses.kl_to_prior(mu_q, std_q, mu_p, std_p)
        sep = losses.separation_loss(mdn.mu, mdn.alpha, cfg.temporal_reduction)
        total = losses.total_loss(recon_vae, recon_bc, kl, sep, cfg.beta)
        return LossTerms(total, recon_vae.mean(), recon_bc.mean(), kl.mean(), sep.mean())


__all__ = ["LossTerms", "MDNOutput", "MoVEInt", "MoVEIntConfig"]
