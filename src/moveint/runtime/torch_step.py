"""One reactive step of a ``MoVEInt`` model in PyTorch: the eager backend and the ONNX export.

Composes the model's own submodules (human MLP, MDN mean head, ``FastGRU.step``'s GRU cell,
mixture logits, ``losses.mixture_prior``, robot decoder) exactly as ``MoVEInt.predict`` does
for a single window, so no weights or math are duplicated.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from moveint.models import losses
from moveint.models.moveint import MoVEInt


class StepModule(nn.Module):
    """forward(window (I,), h (H,)) -> command (R,), robot (w, R), alpha (N,),
    components (N, w, R), h_new (H,) — R robot features per frame, w frames.

    ``command`` is ``robot[0]``, clamped to ``limits`` (lo (R,), hi (R,)) when given: the
    stateless part of ``ReactivePolicy``'s post-processing, so an exported graph never commands
    an angle outside the joint limits.
    """

    def __init__(self, model: MoVEInt,
                 limits: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        super().__init__()
        self.model = model
        cfg = model.cfg
        self.w, self.n, self.z = cfg.window, cfg.num_components, cfg.latent_dim
        self.r = cfg.target_dim // cfg.window
        self.clamp = limits is not None
        if limits is not None:
            lo, hi = limits
            self.register_buffer("lo", torch.from_numpy(_inward(lo, np.inf)), persistent=False)
            self.register_buffer("hi", torch.from_numpy(_inward(hi, -np.inf)), persistent=False)

    def forward(self, x: torch.Tensor, h: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        mdn = self.model.human_encoder
        feat = mdn.human_encoder(x[None])  # (1, F)
        mu = mdn.human_mean(feat).view(1, self.n, self.z)  # component-major (N, Z)
        rnn = mdn.human_rnn
        h_new = torch.gru_cell(feat, h[None], rnn.weight_ih_l0, rnn.weight_hh_l0,
                               rnn.bias_ih_l0, rnn.bias_hh_l0)  # (1, H), as FastGRU.step
        alpha = torch.softmax(mdn.segment_logits(h_new), dim=-1)  # (1, N)
        mu_hat, _ = losses.mixture_prior(alpha, mu, torch.ones_like(mu))  # (1, Z)
        dec = self.model.robot_decoder(torch.cat([mu_hat, mu[0]]))  # (1 + N, w R)
        robot = dec[0].view(self.w, self.r)
        command = torch.minimum(torch.maximum(robot[0], self.lo), self.hi) if self.clamp else robot[0]
        return (command, robot, alpha[0], dec[1:].view(self.n, self.w, self.r), h_new[0])


def _inward(limit: np.ndarray, toward: float) -> np.ndarray:
    """float32 limits rounded inward (toward ``toward``): float32 rounding of a float64 limit
    could otherwise land just outside it."""
    lim = np.asarray(limit, np.float64)
    f = lim.astype(np.float32)
    out = np.where((f < lim) if toward > 0 else (f > lim), np.nextafter(f, np.float32(toward)), f)
    return out.astype(np.float32)


class TorchStep:
    """Eager PyTorch backend: numpy float64 in, numpy float64 out; computes in float32."""

    name = "torch"

    def __init__(self, model: MoVEInt) -> None:
        self.module = StepModule(model).eval()
        self.hidden_size = model.cfg.num_components * model.cfg.latent_dim
        self.d = model.cfg.target_dim

    def __call__(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """-> out (D + N D + N + H,) float64: [robot, components, alpha, h_new]."""
        with torch.no_grad():
            _, robot, alpha, comps, h_new = self.module(
                torch.from_numpy(x.astype(np.float32)), torch.from_numpy(h.astype(np.float32)))
            out = torch.cat([robot.reshape(-1), comps.reshape(-1), alpha, h_new])
        return out.double().numpy()
