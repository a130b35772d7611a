"""The shared base of the learned front-ends: intent supervision, checkpoint loading, freezing, context shape."""

from __future__ import annotations

from torch import Tensor

from dynfly.checks import flag
from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.front_ends.base import FrontEnd, intent_loss
from dynfly.front_ends.checkpoint import load_front_end_weights
from dynfly.types import Intent

INTENT_LOSSES: tuple[str, ...] = ("traveluav", "smooth_l1")


class LearnedFrontEnd(FrontEnd):
    """A front-end with trainable encoders and (optionally) a target-prediction head.

    context_dim: D of every token. context_tokens: emit ``[B, M, D]`` tokens (True) or their mean ``[B, D]``.
    intent_weight / intent_loss: weight and kind of the supervision of the predicted target ``[B, 3]`` against
    ``batch[TARGET]`` (body frame, metres); :meth:`loss` returns ``{"intent": weight * loss}``.
    detach_target: the module conditions the head on ``target.detach()`` (read as ``front_end.detach_target``).
    checkpoint: a dynfly checkpoint whose ``front_end.*`` weights are loaded once the subclass is built.
    freeze: parameters get no gradient and the module stays in eval mode.
    Subclasses build their layers, then call :meth:`finish_init`.
    """

    def __init__(
        self,
        context_dim: int,
        context_tokens: bool = False,
        intent_weight: float = 1.0,
        intent_loss: str = "traveluav",
        detach_target: bool = True,
        freeze: bool = False,
        checkpoint: str | None = None,
    ) -> None:
        super().__init__(freeze=freeze)
        if int(context_dim) < 1:
            raise ConfigError(f"front_end.context_dim must be >= 1, got {context_dim!r}")
        if intent_loss not in INTENT_LOSSES:
            raise ConfigError(
                f"front_end.intent_loss={intent_loss!r}: unknown; known: {', '.join(INTENT_LOSSES)}"
            )
        if intent_weight < 0:
            raise ConfigError(f"front_end.intent_weight must be >= 0, got {intent_weight!r}")
        self.context_dim = int(context_dim)
        self.context_tokens = flag("front_end.context_tokens", context_tokens)
        self.intent_weight, self.intent_kind = float(intent_weight), intent_loss
        self.detach_target = flag("front_end.detach_target", detach_target)
        self.checkpoint = checkpoint

    def finish_init(self) -> None:
        """Load the checkpoint weights (if any) and apply ``freeze``; call at the end of a subclass ``__init__``."""
        if self.checkpoint:
            load_front_end_weights(self, self.checkpoint)
        self.apply_freeze()

    def emit(self, tokens: Tensor, target: Tensor) -> Intent:
        """``Intent`` from context tokens ``[B, M, D]`` (pooled to ``[B, D]`` unless ``context_tokens``)."""
        return Intent(tokens if self.context_tokens else tokens.mean(dim=1), target)

    def loss(self, intent: Intent, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        if self.intent_weight == 0.0:
            return {}
        term = intent_loss(intent.target, batch[schema.TARGET].to(intent.target.dtype), self.intent_kind)
        return {"intent": self.intent_weight * term}
