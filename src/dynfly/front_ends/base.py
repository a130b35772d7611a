"""The front-end contract: an observation batch -> :class:`~dynfly.types.Intent`.

A batch is the dict described in :mod:`dynfly.data.schema`. A front-end may add its own loss terms
(e.g. supervision of its predicted target against the expert's local target).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from dynfly.errors import ConfigError
from dynfly.types import Intent


class FrontEnd(nn.Module):
    """Base class of every front-end.

    ``context_dim``: D of the context it emits. ``forward(batch) -> Intent``.
    ``loss(intent, batch) -> dict`` returns named, already-weighted terms (empty when there is nothing to learn);
    the module adds every value to the head's loss and logs each under ``front_end/<name>``.
    ``freeze``: parameters are not trained and the module stays in eval mode.
    """

    context_dim: int

    def __init__(self, freeze: bool = False) -> None:
        super().__init__()
        self.freeze = freeze

    def forward(self, batch: dict[str, Tensor]) -> Intent:
        raise NotImplementedError

    def loss(self, intent: Intent, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return {}

    def train(self, mode: bool = True) -> FrontEnd:
        return super().train(mode and not self.freeze)

    def apply_freeze(self) -> None:
        """Stop gradients through every parameter when ``freeze`` is set (called by the module)."""
        if self.freeze:
            for p in self.parameters():
                p.requires_grad_(False)
            self.eval()


def intent_loss(pred: Tensor, expert: Tensor, kind: str = "traveluav", eps: float = 1e-6) -> Tensor:
    """Supervision of a predicted local target ``pred`` ``[B, 3]`` against the expert's ``[B, 3]``.

    ``traveluav``: L1 on the distance plus ``1 - cos`` on the direction (TravelUAV's intent loss);
    ``smooth_l1``: SmoothL1 on the vector.
    """
    if kind == "smooth_l1":
        return torch.nn.functional.smooth_l1_loss(pred, expert)
    if kind != "traveluav":
        raise ConfigError(f"front_end.intent_loss: unknown kind {kind!r}; known: 'traveluav', 'smooth_l1'")
    dist_pred, dist_exp = pred.norm(dim=-1), expert.norm(dim=-1)
    cos = (pred * expert).sum(-1) / (dist_pred * dist_exp + eps)
    return (dist_pred - dist_exp).abs().mean() + (1.0 - cos).mean()
