"""The GRU used for the mixture weights: ``FastGRU`` when available, else ``nn.GRU``.

Both take a single unbatched sequence ``(T, I)`` and keep nn.GRU's parameter names.
"""

from __future__ import annotations

import torch
from torch import nn


class _TorchGRU(nn.GRU):
    """``nn.GRU(num_layers=1)`` over one unbatched sequence: (T, I), (H,) -> (T, H), (H,)."""

    def __init__(self, input_size: int, hidden_size: int) -> None:
        super().__init__(input_size, hidden_size, num_layers=1)

    def forward(self, x: torch.Tensor, h0: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:  # type: ignore[override]
        out, h = super().forward(x, None if h0 is None else h0.unsqueeze(0))
        return out, h[0]

    def step(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        return self.forward(x.unsqueeze(0), h)[1]


GRU = _TorchGRU
