"""The precomputed front-end: context and target read from the batch (``data=features``), no encoder at all."""

from __future__ import annotations

from torch import Tensor

from dynfly.checks import flag
from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.front_ends.base import FrontEnd
from dynfly.types import Intent


class PrecomputedFrontEnd(FrontEnd):
    """``batch[CONTEXT]`` (``[B, D]`` or ``[B, M, D]``) and ``batch[PRED_TARGET]`` (``[B, 3]``) -> Intent.

    ``context_dim`` must equal the stored D (checked on every batch, with a clear error). Nothing is learned,
    so :meth:`loss` is empty; ``freeze`` and ``detach_target`` are accepted for a uniform config.
    """

    def __init__(self, context_dim: int = 128, detach_target: bool = True, freeze: bool = False) -> None:
        super().__init__(freeze=freeze)
        self.context_dim = int(context_dim)
        self.detach_target = flag("front_end.detach_target", detach_target)

    def forward(self, batch: dict[str, Tensor]) -> Intent:
        for key in (schema.CONTEXT, schema.PRED_TARGET):
            if key not in batch:
                raise KeyError(
                    f"front_end=precomputed needs batch[{key!r}] (use data=features); batch keys: {sorted(batch)}"
                )
        context, target = batch[schema.CONTEXT], batch[schema.PRED_TARGET]
        if context.dim() not in (2, 3) or context.shape[-1] != self.context_dim:
            raise ConfigError(
                f"front_end.context_dim={self.context_dim} but the precomputed context has shape "
                f"{tuple(context.shape)} (expected [B, {self.context_dim}] or [B, M, {self.context_dim}]); "
                "set front_end.context_dim (size.context_dim) to the features' D"
            )
        if target.shape[-1] != 3:
            raise ValueError(f"batch[{schema.PRED_TARGET!r}] must be [B, 3], got {tuple(target.shape)}")
        return Intent(context.float(), target.float())
