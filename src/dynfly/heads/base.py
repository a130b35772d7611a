"""The trajectory-head contract every head (built-in or plugin) keeps.

A head turns an :class:`~dynfly.types.Intent` (context ``[B, D]`` or ``[B, M, D]``, local target ``[B, 3]``)
into the next ``horizon`` waypoints ``[B, T, 3]`` in the current body frame (x forward, y right, z down, metres).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from dynfly.errors import ConfigError
from dynfly.types import Intent


class TrajectoryHead(nn.Module):
    """Base class of every trajectory head.

    Subclasses set ``self.horizon`` (T) and implement :meth:`loss` and :meth:`generate`.
    ``loss`` returns a dict of named scalar terms; the key ``"loss"`` holds the weighted sum that is optimised.
    ``generate`` must be deterministic given ``noise`` (heads without noise ignore it).
    """

    horizon: int
    #: heads with no trainable parameters (``fixed``, ``random``) set this to False; training is skipped for them.
    trainable: bool = True

    def loss(self, intent: Intent, expert: Tensor) -> dict[str, Tensor]:
        """Named loss terms for expert waypoints ``expert`` ``[B, T, 3]``; ``"loss"`` is their weighted sum."""
        raise NotImplementedError

    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Waypoints ``[B, T, 3]`` in the body frame. ``steps``: sampler steps (flow heads); ``noise``: initial state."""
        raise NotImplementedError

    @property
    def weight_dtype(self) -> torch.dtype:
        """The dtype of the head's floating-point weights (float32 for a head without any)."""
        return next((p.dtype for p in self.parameters() if p.is_floating_point()), torch.float32)


def pool_context(context: Tensor) -> Tensor:
    """``[B, M, D]`` tokens -> ``[B, D]`` mean; a ``[B, D]`` embedding is returned as is."""
    return context.mean(dim=1) if context.dim() == 3 else context


def _as_float(name: str, value: object, dtype: torch.dtype | None) -> Tensor:
    """``intent.<name>`` as a float tensor: cast to ``dtype`` where one is given; else float64 and integer inputs
    (an API caller's numpy-born data) become float32, the dtype of the heads' weights, and float32 / bf16 / fp16
    (autocast, bf16 front-ends) pass as they are."""
    if not torch.is_tensor(value):
        raise ValueError(f"head: intent.{name} must be a torch.Tensor, got {type(value).__name__}")
    if dtype is not None:
        return value.to(dtype)
    return value if value.dtype in (torch.float32, torch.bfloat16, torch.float16) else value.float()


def head_inputs(intent: Intent, context_dim: int, dtype: torch.dtype | None = None) -> tuple[Tensor, Tensor]:
    """The pooled context ``[B, D]`` and the target ``[B, 3]`` of ``intent``, checked against ``context_dim``.

    ``dtype``: the dtype the head's layers take (``head.weight_dtype``), for heads that feed the inputs straight
    into their weights: a bf16 / fp16 intent outside autocast then works too (inside autocast the layers cast
    again). Without it, float64 / integer inputs are cast to float32 and the rest pass as they are."""
    context = pool_context(_as_float("context", intent.context, dtype))
    if context.dim() != 2 or context.shape[-1] != context_dim:
        raise ConfigError(
            f"head: intent.context has shape {tuple(intent.context.shape)}, expected [B, {context_dim}] or "
            f"[B, M, {context_dim}] (head.context_dim={context_dim}; check front_end.context_dim)"
        )
    target = _as_float("target", intent.target, dtype)
    if target.shape != (context.shape[0], 3):
        raise ValueError(
            f"head: intent.target must be [B, 3] = {(context.shape[0], 3)}, got {tuple(target.shape)}"
        )
    return context, target


def check_expert(expert: Tensor, horizon: int) -> None:
    """Raise a clear error unless the expert waypoints are ``[B, horizon, 3]``."""
    if expert.dim() != 3 or expert.shape[1:] != (horizon, 3):
        raise ConfigError(
            f"head: expert waypoints must be [B, {horizon}, 3] (horizon={horizon}), got {tuple(expert.shape)}"
        )


class RegressionHead(TrajectoryHead):
    """A deterministic head: ``forward(context [B, D], target [B, 3]) -> waypoints [B, T, 3]``.

    Subclasses set ``horizon``, ``context_dim`` and ``dyn_loss`` and implement ``forward``; training applies the
    dynamic-aware loss to the forward output, generation returns it (``steps`` and ``noise`` are ignored).
    """

    context_dim: int

    def forward(self, context: Tensor, target: Tensor) -> Tensor:
        raise NotImplementedError

    def loss(self, intent: Intent, expert: Tensor) -> dict[str, Tensor]:
        context, target = head_inputs(intent, self.context_dim, self.weight_dtype)
        check_expert(expert, self.horizon)
        return self.dyn_loss.compute(self(context, target), expert, target)

    @torch.no_grad()
    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Deterministic: ``steps`` and ``noise`` are ignored."""
        return self(*head_inputs(intent, self.context_dim, self.weight_dtype))
