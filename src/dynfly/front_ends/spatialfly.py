"""A SpatialFly-style geometry-guided front-end (geometry-guided representation alignment).

SpatialFly has no public code; this follows its description at a CPU-friendly size: the depth views are lifted
into body-frame 3-D points (:mod:`dynfly.front_ends.lifting`), patches of points become geometry tokens, the
semantic tokens are aligned to them by cross-attention with a gated residual (gate initialised near 0, so the
untrained model starts from the semantic tokens alone), and queries conditioned on the instruction and on a goal
token (odometry since the start + the instruction's numbers, :mod:`dynfly.front_ends.goal`) read out the context.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.front_ends.encoders import (
    AttentionReadout,
    InstructionEncoder,
    SemanticEmbedding,
    check_views,
    mlp,
    normalise_depth,
)
from dynfly.front_ends.goal import CandidateTarget, GoalEncoder, goal_inputs
from dynfly.front_ends.learned import LearnedFrontEnd
from dynfly.front_ends.lifting import lift_depth, view_rotations
from dynfly.types import Intent


class GeometryTokens(nn.Module):
    """Body-frame points ``[B, V, H, W, 3]`` -> ``[B, V*G*G, dim]``: a per-point MLP (width ``point_dim``)
    max-pooled over a G x G grid of patches per view, plus an encoding of each patch's mean point (3-D position)."""

    def __init__(self, dim: int, point_dim: int, grid: int, scale: float) -> None:
        super().__init__()
        self.grid, self.scale = grid, scale
        self.point = nn.Sequential(nn.Conv2d(4, point_dim, 1), nn.GELU(), nn.Conv2d(point_dim, point_dim, 1))
        self.proj = nn.Linear(point_dim, dim)
        self.position = mlp(3, dim, dim)

    def forward(self, points: Tensor, depth: Tensor) -> Tensor:
        b, v, h, w, _ = points.shape
        p = (points / self.scale).permute(0, 1, 4, 2, 3).reshape(b * v, 3, h, w)
        feats = torch.cat([p, normalise_depth(depth).reshape(b * v, 1, h, w)], dim=1)
        patch = F.adaptive_max_pool2d(self.point(feats), self.grid)  # [B*V, hidden, G, G]
        centre = F.adaptive_avg_pool2d(p, self.grid)  # [B*V, 3, G, G]
        tok = self.proj(patch.flatten(2).transpose(1, 2)) + self.position(centre.flatten(2).transpose(1, 2))
        return tok.reshape(b, v * self.grid * self.grid, -1)


class SemanticTokens(nn.Module):
    """Semantic ids + depth ``[B, V, H, W]`` -> ``[B, V*G*G, dim]``: embedding, a stride-2 3x3 conv (``channels``),
    G x G average pooling, and a learned (view, cell) position embedding."""

    def __init__(self, dim: int, channels: int, grid: int, semantic_dim: int, views: int) -> None:
        super().__init__()
        self.grid, self.views = grid, views
        self.embed = SemanticEmbedding(semantic_dim)
        self.conv = nn.Sequential(nn.Conv2d(semantic_dim + 1, channels, 3, stride=2, padding=1), nn.GELU())
        self.proj = nn.Linear(channels, dim)
        self.position = nn.Parameter(torch.zeros(views * grid * grid, dim))
        nn.init.normal_(self.position, std=0.02)

    def forward(self, semantic: Tensor, depth: Tensor) -> Tensor:
        b, v, h, w = depth.shape
        x = torch.cat(
            [self.embed(semantic.reshape(b * v, h, w)), normalise_depth(depth).reshape(b * v, 1, h, w)], 1
        )
        x = F.adaptive_avg_pool2d(self.conv(x), self.grid)  # [B*V, hidden, G, G]
        tok = self.proj(x.flatten(2).transpose(1, 2)).reshape(b, v * self.grid * self.grid, -1)
        return tok + self.position[: tok.shape[1]]


class GatedAlignment(nn.Module):
    """Semantic tokens (queries) cross-attend to geometry tokens; ``sem + tanh(gate) * aligned`` then an MLP.

    ``gate`` is one value per channel, initialised to ``gate_init`` (near 0)."""

    def __init__(self, dim: int, heads: int, gate_init: float) -> None:
        super().__init__()
        self.norm_q, self.norm_kv, self.norm_ff = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.gate = nn.Parameter(torch.full((dim,), float(gate_init)))
        self.ff = mlp(dim, 2 * dim, dim)

    def forward(self, semantic: Tensor, geometry: Tensor) -> Tensor:
        kv = self.norm_kv(geometry)
        aligned = self.attn(self.norm_q(semantic), kv, kv, need_weights=False)[0]
        x = semantic + torch.tanh(self.gate) * aligned
        return x + self.ff(self.norm_ff(x))


class SpatialFlyFrontEnd(LearnedFrontEnd):
    """Observation batch -> ``Intent(context [B, tokens, D] or [B, D], target [B, 3])``.

    depth [B, V, H, W] metres -> points [B, V, H, W, 3] body frame -> geometry tokens [B, V*G*G, E];
    semantic ids -> semantic tokens [B, V*G*G, E]; gated cross-attention alignment (at width E = ``hidden_dim``);
    ODOMETRY [B, 4] + INSTRUCTION_NUMBERS [B, K] -> goal token [B, E] (positions scaled by ``odometry_scale``
    metres, ``odometry_bands`` Fourier bands); ``tokens`` queries biased by the instruction (attention-pooled words)
    and the goal read out [aligned tokens, instruction, goal] and are projected to D = ``context_dim`` -> context;
    an MLP on the pooled context, the instruction and the goal weighs candidate targets toward the instruction's
    bearing and adds a residual (:class:`~dynfly.front_ends.goal.CandidateTarget`) -> target [B, 3] (body frame,
    metres).
    ``depth_kind``: ``planar`` (distance along the optical axis) or ``perspective`` (along the ray).
    """

    def __init__(
        self,
        context_dim: int = 128,
        hidden_dim: int = 64,
        tokens: int = 4,
        grid: int = 4,
        heads: int = 4,
        semantic_dim: int = 4,
        vocab: int = 1024,
        point_dim: int = 32,
        channels: int = 32,
        instruction_layers: int = 0,
        gate_init: float = 0.01,
        point_scale: float = 20.0,
        depth_kind: str = "planar",
        odometry_scale: float = 100.0,
        odometry_bands: int = 2,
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
        d, e = self.context_dim, int(hidden_dim)
        if e % heads:
            raise ConfigError(f"front_end.hidden_dim={e} must be divisible by front_end.heads={heads}")
        if grid < 1:
            raise ConfigError(f"front_end.grid must be >= 1, got {grid!r}")
        lift_depth(torch.ones(1, 1, 1, 1), view_rotations(), depth_kind)  # validates depth_kind early
        self.depth_kind = depth_kind
        self.register_buffer("rotations", view_rotations(), persistent=False)
        self.geometry = GeometryTokens(e, point_dim, grid, point_scale)
        self.semantic = SemanticTokens(e, channels, grid, semantic_dim, len(schema.VIEWS))
        self.align = GatedAlignment(e, heads, gate_init)
        self.instruction = InstructionEncoder(
            e, vocab=vocab, layers=instruction_layers, heads=heads, pooling="attention"
        )
        self.goal = GoalEncoder(e, hidden=max(e, 64), scale=odometry_scale, bands=odometry_bands)
        self.readout = AttentionReadout(e, tokens=tokens, heads=heads)
        self.out = nn.Sequential(nn.Linear(e, d), nn.LayerNorm(d))
        self.target_head = CandidateTarget(3 * e, e)
        self.finish_init()

    def forward(self, batch: dict[str, Tensor]) -> Intent:
        depth = batch[schema.DEPTH].float()
        check_views(depth, len(schema.VIEWS), "front_end=spatialfly")
        semantic = batch.get(schema.SEMANTIC)
        if semantic is None:
            semantic = torch.zeros_like(depth, dtype=torch.long)
        points = lift_depth(depth, self.rotations, self.depth_kind)
        geometry = self.geometry(points, depth)
        fused = self.align(self.semantic(semantic, depth), geometry)
        instr = self.instruction(batch[schema.INSTRUCTION])[2]
        odometry, numbers, numbers_mask = goal_inputs(batch)
        goal = self.goal(odometry, numbers, numbers_mask)  # [B, E]
        kv = torch.cat([fused, instr[:, None], goal[:, None]], dim=1)
        tokens = self.readout(kv, bias=instr + goal)  # [B, tokens, E]
        features = torch.cat([tokens.mean(dim=1), instr, goal], dim=-1)
        target = self.target_head(features, odometry, numbers, numbers_mask)
        return self.emit(self.out(tokens), target)
