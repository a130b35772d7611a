"""The "MLP Head" baseline: TravelUAV-style trajectory completion by direct waypoint regression.

The pooled context ``f`` ``[B, D]`` and the local target ``g`` ``[B, 3]`` are concatenated and an MLP regresses
all ``T`` waypoints at once, ``[B, T, 3]`` in the body frame (metres). Supervised by the dynamic-aware loss.
"""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.heads.base import RegressionHead
from dynfly.heads.layers import mlp
from dynfly.motion.losses import DynamicAwareLoss


class MLPHead(RegressionHead):
    """``MLP([f, g]) -> [B, T, 3]``; ``layers`` hidden layers of width ``hidden_dim``."""

    def __init__(
        self,
        context_dim: int,
        horizon: int,
        dyn_loss: DynamicAwareLoss | None = None,
        hidden_dim: int = 512,
        layers: int = 2,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.horizon, self.context_dim = horizon, context_dim
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()
        self.mlp = mlp(context_dim + 3, hidden_dim, horizon * 3, layers, dropout)

    def forward(self, context: Tensor, target: Tensor) -> Tensor:
        """Waypoints ``[B, T, 3]`` from the pooled context ``[B, D]`` and target ``[B, 3]``."""
        return self.mlp(torch.cat([context, target.to(context.dtype)], dim=-1)).reshape(-1, self.horizon, 3)
