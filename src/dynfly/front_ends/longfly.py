"""A LongFly-style history-aware front-end (the paper's front-end family for long-horizon UAV VLN).

LongFly has no public code; this follows its description at a CPU-friendly size: the current multi-view
observation, the instruction, a slot-based compression of past views, a spatio-temporal encoding of the past
waypoints and a goal token (odometry since the start + the instruction's numbers, read as a VLM reads the digits of
"a yaw angle of 37.0 degrees") are fused into the context, and a head predicts the local target ``g`` (body frame,
metres) from the fused context, the instruction and the goal token.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.front_ends.encoders import (
    AttentionReadout,
    InstructionEncoder,
    SlotMemory,
    ViewEncoder,
    WaypointHistoryEncoder,
)
from dynfly.front_ends.goal import CandidateTarget, GoalEncoder, goal_inputs
from dynfly.front_ends.learned import LearnedFrontEnd
from dynfly.types import Intent


class LongFlyFrontEnd(LearnedFrontEnd):
    """Observation batch -> ``Intent(context [B, tokens, D] or [B, D], target [B, 3])``.

    - current views: depth [B, V, H, W] + semantic ids -> view tokens [B, V, D];
    - instruction: word embeddings (+ ``instruction_layers`` transformer layers), ``instruction_pooling`` -> [B, D];
    - history memory: HISTORY_DEPTH [B, K, V, H, W] encoded per frame, ``slots`` learned slots cross-attend -> [B, S, D];
    - motion: HISTORY [B, K, 3] with HISTORY_MASK -> one spatio-temporal token [B, D];
    - goal: ODOMETRY [B, 4] + INSTRUCTION_NUMBERS [B, K] (mask) -> one goal token [B, D]
      (:class:`~dynfly.front_ends.goal.GoalEncoder`, positions scaled by ``odometry_scale`` metres,
      ``odometry_bands`` Fourier bands);
    - fusion: ``fusion_layers`` transformer layers over [instruction, views, slots, motion, goal] (with type
      embeddings), then ``tokens`` queries conditioned on the instruction and the goal read out the fused set
      -> context;
    - target: an MLP on the pooled context, the instruction and the goal token weighs candidate targets toward
      the instruction's bearing and adds a residual (:class:`~dynfly.front_ends.goal.CandidateTarget`) -> [B, 3].

    ``history_dropout``: while training, the fraction of samples whose history is hidden (mask all False), so that
    the goal, not the continuation of the past motion, is learned to steer (the closed loop leaves the reference).
    """

    def __init__(
        self,
        context_dim: int = 128,
        hidden_dim: int = 128,
        tokens: int = 4,
        slots: int = 4,
        heads: int = 4,
        channels: int = 16,
        semantic_dim: int = 4,
        vocab: int = 1024,
        instruction_layers: int = 0,
        instruction_pooling: str = "attention",
        fusion_layers: int = 1,
        history: int = 4,
        odometry_scale: float = 100.0,
        odometry_bands: int = 2,
        history_dropout: float = 0.0,
        context_tokens: bool = False,
        intent_weight: float = 1.0,
        intent_loss: str = "traveluav",
        detach_target: bool = True,
        freeze: bool = False,
        checkpoint: str | None = None,
    ) -> None:
        super().__init__(
            context_dim, context_tokens, intent_weight, intent_loss, detach_target, freeze, checkpoint
        )
        d = self.context_dim
        if not 0.0 <= history_dropout < 1.0:
            raise ConfigError(f"front_end.history_dropout must lie in [0, 1), got {history_dropout!r}")
        self.history_dropout = float(history_dropout)
        if d % heads:
            raise ConfigError(f"front_end.context_dim={d} must be divisible by front_end.heads={heads}")
        self.views = ViewEncoder(d, channels=channels, semantic_dim=semantic_dim)
        self.instruction = InstructionEncoder(
            d, vocab=vocab, layers=instruction_layers, heads=heads, pooling=instruction_pooling
        )
        self.memory = SlotMemory(d, slots=slots, history=history, channels=max(channels // 2, 4), heads=heads)
        self.motion = WaypointHistoryEncoder(d, history=history, heads=heads)
        self.goal = GoalEncoder(d, hidden=hidden_dim, scale=odometry_scale, bands=odometry_bands)
        self.types = nn.Parameter(torch.zeros(5, d))  # instruction, view, memory slot, motion, goal
        nn.init.normal_(self.types, std=0.02)
        layer = nn.TransformerEncoderLayer(
            d, heads, dim_feedforward=2 * d, dropout=0.0, batch_first=True, norm_first=True
        )
        self.fusion = nn.TransformerEncoder(layer, fusion_layers, enable_nested_tensor=False)
        self.readout = AttentionReadout(d, tokens=tokens, heads=heads)
        self.target_head = CandidateTarget(3 * d, hidden_dim)
        self.finish_init()

    def forward(self, batch: dict[str, Tensor]) -> Intent:
        instr = self.instruction(batch[schema.INSTRUCTION])[2]  # [B, D]
        views = self.views(batch[schema.DEPTH], batch.get(schema.SEMANTIC))  # [B, V, D]
        mask = batch[schema.HISTORY_MASK].bool()
        if self.training and self.history_dropout > 0:
            mask = mask & (torch.rand(mask.shape[0], 1, device=mask.device) >= self.history_dropout)
        slots = self.memory(batch[schema.HISTORY_DEPTH], mask)  # [B, S, D]
        motion = self.motion(batch[schema.HISTORY], mask)  # [B, D]
        odometry, numbers, numbers_mask = goal_inputs(batch)
        goal = self.goal(odometry, numbers, numbers_mask)  # [B, D]
        fused = torch.cat(
            [
                (instr + self.types[0])[:, None],
                views + self.types[1],
                slots + self.types[2],
                (motion + self.types[3])[:, None],
                (goal + self.types[4])[:, None],
            ],
            dim=1,
        )
        fused = self.fusion(fused)
        tokens = self.readout(fused, bias=instr + goal)  # [B, tokens, D]
        features = torch.cat([tokens.mean(dim=1), instr, goal], dim=-1)
        target = self.target_head(features, odometry, numbers, numbers_mask)
        return self.emit(tokens, target)
