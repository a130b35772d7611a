"""Parameter-free reference heads: the paper's "Fixed Action" and "Random Action" rows, as trajectories.

``FixedHead`` flies straight ahead: ``y_t = (s (t + 1), 0, 0)``. ``RandomHead`` takes ``T`` steps of length ``s``
in random horizontal directions: ``y_t = s * sum_{i <= t} (cos theta_i, sin theta_i, 0)``. Both are in the body
frame (metres), ignore the intent and have ``trainable = False``. ``loss`` reports the dynamic-aware terms of their
prediction against the expert (detached; there is nothing to optimise).
"""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.errors import ConfigError
from dynfly.heads.base import TrajectoryHead, check_expert, head_inputs
from dynfly.motion.losses import DynamicAwareLoss
from dynfly.types import Intent


class _ParameterFreeHead(TrajectoryHead):
    trainable = False

    def __init__(
        self, context_dim: int, horizon: int, dyn_loss: DynamicAwareLoss | None = None, spacing: float = 1.0
    ) -> None:
        super().__init__()
        if not spacing > 0:
            raise ConfigError(f"head.spacing={spacing}: the step length must be > 0 (metres)")
        self.horizon, self.context_dim, self.spacing = horizon, context_dim, float(spacing)
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()

    @torch.no_grad()
    def loss(self, intent: Intent, expert: Tensor) -> dict[str, Tensor]:
        """Measured (detached) dynamic-aware terms of :meth:`generate`; ``"loss"`` their weighted sum."""
        check_expert(expert, self.horizon)
        _, target = head_inputs(intent, self.context_dim)
        noise = torch.randn(expert.shape, device=expert.device)
        return self.dyn_loss.compute(self.generate(intent, noise=noise).to(expert.dtype), expert, target)


class FixedHead(_ParameterFreeHead):
    """Constant forward motion at ``spacing`` metres per waypoint."""

    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """``[B, T, 3]`` with ``y_t = (spacing (t + 1), 0, 0)``; ``steps`` and ``noise`` are ignored."""
        context, _ = head_inputs(intent, self.context_dim)
        forward = self.spacing * torch.arange(1, self.horizon + 1, dtype=torch.float32, device=context.device)
        out = torch.zeros(context.shape[0], self.horizon, 3, device=context.device)
        out[..., 0] = forward
        return out


class RandomHead(_ParameterFreeHead):
    """Random horizontal unit steps; ``seed`` seeds its own generator (``None``: the global torch RNG)."""

    def __init__(
        self,
        context_dim: int,
        horizon: int,
        dyn_loss: DynamicAwareLoss | None = None,
        spacing: float = 1.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(context_dim, horizon, dyn_loss, spacing)
        self.generator = None if seed is None else torch.Generator().manual_seed(int(seed))

    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """``[B, T, 3]``. ``noise`` ``[B, T, 2 or 3]``: its first two components give the step directions."""
        context, _ = head_inputs(intent, self.context_dim)
        batch = context.shape[0]
        if noise is None:
            noise = torch.randn(batch, self.horizon, 2, generator=self.generator)
        if noise.dim() != 3 or noise.shape[:2] != (batch, self.horizon) or noise.shape[-1] < 2:
            raise ValueError(
                f"RandomHead.generate: noise must be [B, T, 2 or 3] = [{batch}, {self.horizon}, 2|3], "
                f"got {tuple(noise.shape)}"
            )
        planar = noise[..., :2].to(device=context.device, dtype=torch.float32)
        steps_xy = self.spacing * planar / planar.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        return torch.cat([steps_xy.cumsum(dim=1), planar.new_zeros(batch, self.horizon, 1)], dim=-1)
