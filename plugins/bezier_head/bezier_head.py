"""A Bezier-curve trajectory head, shipped as a dynfly plugin (``head=bezier``).

An MLP on the pooled context ``f`` ``[B, D]`` and the local target ``g`` ``[B, 3]`` regresses ``N = n_ctrl``
control points ``C`` ``[B, N, 3]`` of one degree-``(N - 1)`` Bezier curve; the ``T`` waypoints are the curve at
``u_t = t / (T - 1)``: ``Y = Phi @ C`` with the Bernstein basis ``Phi[t, k] = comb(N-1, k) u_t^k (1 - u_t)^(N-1-k)``
``[T, N]``. Waypoints are in the current body frame (x forward, y right, z down, metres). Unlike a clamped
B-spline, every control point moves the whole curve (global support); the curve passes through the first and the
last control point. Supervised by dynfly's dynamic-aware loss (the ``dyn_loss`` the module passes in).
"""

from __future__ import annotations

from math import comb

import torch
from torch import Tensor, nn

from dynfly.errors import ConfigError
from dynfly.heads.base import TrajectoryHead, check_expert, head_inputs
from dynfly.motion.losses import DynamicAwareLoss
from dynfly.types import Intent


def bernstein_basis(n_ctrl: int, horizon: int, dtype: torch.dtype = torch.float32) -> Tensor:
    """The Bernstein basis ``[horizon, n_ctrl]`` of degree ``n_ctrl - 1`` at ``u_t = t / (horizon - 1)``.

    Each row sums to 1; row 0 is ``e_0`` and the last row is ``e_{N-1}`` (the curve interpolates its end points).
    Computed in float64, returned in ``dtype``.
    """
    if n_ctrl < 2:
        raise ConfigError(f"head.n_ctrl={n_ctrl}: a Bezier curve needs at least 2 control points")
    if horizon < 2:
        raise ConfigError(f"horizon={horizon}: the Bezier head needs at least 2 waypoints")
    degree = n_ctrl - 1
    u = torch.linspace(0.0, 1.0, horizon, dtype=torch.float64)[:, None]
    k = torch.arange(n_ctrl, dtype=torch.float64)[None, :]
    binom = torch.tensor([comb(degree, j) for j in range(n_ctrl)], dtype=torch.float64)[None, :]
    return (binom * u.pow(k) * (1.0 - u).pow(degree - k)).to(dtype)


class BezierHead(TrajectoryHead):
    """``MLP([f, g]) -> C [B, n_ctrl, 3] -> Y = Phi @ C [B, T, 3]``.

    ``layers`` hidden ``Linear -> GELU`` layers of width ``hidden_dim``; the output layer is zero-initialised,
    so an untrained head predicts the zero trajectory (hover in place).
    """

    def __init__(
        self,
        context_dim: int,
        horizon: int,
        dyn_loss: DynamicAwareLoss | None = None,
        hidden_dim: int = 256,
        n_ctrl: int = 6,
        layers: int = 2,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if layers < 1:
            raise ConfigError(f"head.layers={layers}: the Bezier head needs at least one hidden layer")
        if not 0.0 <= dropout < 1.0:
            raise ConfigError(f"head.dropout={dropout}: expected a probability in [0, 1)")
        self.horizon, self.context_dim, self.n_ctrl = horizon, context_dim, n_ctrl
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()
        self.register_buffer("basis", bernstein_basis(n_ctrl, horizon), persistent=False)
        blocks: list[nn.Module] = []
        width = context_dim + 3
        for _ in range(layers):
            blocks += [nn.Linear(width, hidden_dim), nn.GELU(), nn.Dropout(dropout)]
            width = hidden_dim
        out = nn.Linear(width, n_ctrl * 3)
        nn.init.zeros_(out.weight)
        nn.init.zeros_(out.bias)
        self.net = nn.Sequential(*blocks, out)

    def control_points(self, intent: Intent) -> Tensor:
        """Control points ``[B, n_ctrl, 3]`` (body frame, metres) for the intent."""
        context, target = head_inputs(intent, self.context_dim, self.weight_dtype)
        return self.net(torch.cat([context, target], dim=-1)).reshape(-1, self.n_ctrl, 3)

    def decode(self, ctrl: Tensor) -> Tensor:
        """Waypoints ``[B, T, 3]`` of control points ``ctrl`` ``[B, n_ctrl, 3]``."""
        return self.basis.to(ctrl.dtype) @ ctrl

    def loss(self, intent: Intent, expert: Tensor) -> dict[str, Tensor]:
        """Dynamic-aware terms (pos, vel, acc, head, tar) of the decoded curve against ``expert`` ``[B, T, 3]``."""
        check_expert(expert, self.horizon)
        pred = self.decode(self.control_points(intent))
        return self.dyn_loss.compute(pred, expert, intent.target.to(pred.dtype))

    @torch.no_grad()
    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Deterministic: ``steps`` and ``noise`` are ignored."""
        return self.decode(self.control_points(intent))
