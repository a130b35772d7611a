"""The "B-spline Head": deterministic regression of B-spline control points, decoded by the fixed basis.

An MLP maps the pooled context ``f`` ``[B, D]`` and the local target ``g`` ``[B, 3]`` to ``N`` control points
``C`` ``[B, N, 3]``; the waypoints are ``Phi C`` ``[B, T, 3]`` (body frame, metres) with the open-uniform clamped
basis ``Phi`` ``[T, N]``. Supervised by the dynamic-aware loss on the decoded trajectory.
"""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.heads.base import RegressionHead
from dynfly.heads.layers import mlp
from dynfly.motion import bspline
from dynfly.motion.losses import DynamicAwareLoss


class BSplineHead(RegressionHead):
    """``Phi MLP([f, g])``: ``n_ctrl`` control points of degree ``degree`` (``"auto"``: ``min(3, n_ctrl - 1)``)."""

    def __init__(
        self,
        context_dim: int,
        horizon: int,
        dyn_loss: DynamicAwareLoss | None = None,
        n_ctrl: int = 8,
        degree: int | str | None = "auto",
        hidden_dim: int = 512,
        layers: int = 2,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.horizon, self.context_dim, self.n_ctrl = horizon, context_dim, n_ctrl
        self.degree = bspline.resolve_degree(degree, n_ctrl)
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()
        self.register_buffer("basis", bspline.basis_matrix(n_ctrl, self.degree, horizon), persistent=False)
        self.mlp = mlp(context_dim + 3, hidden_dim, n_ctrl * 3, layers, dropout)

    def control_points(self, context: Tensor, target: Tensor) -> Tensor:
        """Control points ``[B, N, 3]`` from the pooled context ``[B, D]`` and target ``[B, 3]``."""
        return self.mlp(torch.cat([context, target.to(context.dtype)], dim=-1)).reshape(-1, self.n_ctrl, 3)

    def forward(self, context: Tensor, target: Tensor) -> Tensor:
        """Decoded waypoints ``[B, T, 3]``."""
        return bspline.decode(self.control_points(context, target), self.basis)
