"""The oracle front-end: the expert's own local target (plus optional noise) and a plain observation encoding.

Lets the heads be trained and compared before any learned front-end exists: the target ``g`` is
``batch[TARGET]`` (the expert's local target, body frame, metres) plus Gaussian noise of ``target_noise`` metres
std (at training and evaluation alike); the context encodes the five depth + semantic views, the instruction
(bag of words), the pose history and the goal (odometry + the instruction's numbers, :mod:`dynfly.front_ends.goal`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.front_ends.encoders import InstructionEncoder, PoseHistoryEncoder, ViewEncoder, mlp
from dynfly.front_ends.goal import GoalEncoder, goal_inputs
from dynfly.front_ends.learned import LearnedFrontEnd
from dynfly.types import Intent


class OracleFrontEnd(LearnedFrontEnd):
    """Observation batch -> ``Intent(context [B, D] or [B, V+3, D], target [B, 3])`` with target = expert + noise.

    Context tokens: one per view (conv over depth + semantic embedding), the instruction's bag-of-words
    embedding, a pose-history MLP and a goal token (odometry ``[B, 4]`` + instruction numbers ``[B, K]``), mixed
    by a shared MLP. There is nothing to predict, so no intent loss.
    """

    def __init__(
        self,
        context_dim: int = 128,
        hidden_dim: int = 64,
        channels: int = 16,
        semantic_dim: int = 4,
        vocab: int = 1024,
        history: int = 4,
        target_noise: float = 0.0,
        odometry_scale: float = 100.0,
        odometry_bands: int = 2,
        context_tokens: bool = False,
        detach_target: bool = True,
        freeze: bool = False,
        checkpoint: str | None = None,
    ) -> None:
        super().__init__(
            context_dim,
            context_tokens=context_tokens,
            intent_weight=0.0,
            detach_target=detach_target,
            freeze=freeze,
            checkpoint=checkpoint,
        )
        if target_noise < 0:
            raise ConfigError(f"front_end.target_noise must be >= 0 metres, got {target_noise!r}")
        self.target_noise = float(target_noise)
        d = self.context_dim
        self.views = ViewEncoder(d, channels=channels, semantic_dim=semantic_dim)
        self.instruction = InstructionEncoder(d, vocab=vocab, layers=0)
        self.pose = PoseHistoryEncoder(d, history=history, hidden=hidden_dim)
        self.goal = GoalEncoder(d, hidden=hidden_dim, scale=odometry_scale, bands=odometry_bands)
        self.mix = mlp(d, hidden_dim, d)
        self.finish_init()

    def forward(self, batch: dict[str, Tensor]) -> Intent:
        views = self.views(batch[schema.DEPTH], batch.get(schema.SEMANTIC))  # [B, V, D]
        words = self.instruction(batch[schema.INSTRUCTION])[2]  # [B, D]
        pose = self.pose(batch[schema.HISTORY], batch[schema.HISTORY_MASK])  # [B, D]
        goal = self.goal(*goal_inputs(batch))  # [B, D]
        tokens = torch.cat([views, words[:, None], pose[:, None], goal[:, None]], dim=1)
        tokens = tokens + self.mix(tokens)
        target = batch[schema.TARGET].float()
        if self.target_noise > 0:
            target = target + self.target_noise * torch.randn_like(target)
        return self.emit(tokens, target)

    def loss(self, intent: Intent, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        return {}
