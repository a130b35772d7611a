"""Small neural blocks shared by the learned front-ends (views, instruction, pose history, memory, read-out).

Every block works at width ``dim`` (the front-end's ``context_dim``) and accepts views of any ``H x W``.
Depth is in metres (clipped at :data:`dynfly.data.schema.DEPTH_MAX`), or uint8 codes where the schema stores them
(``history_depth``, converted by :func:`depth_code_metres`); semantic ids are small ints.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from dynfly.data import schema
from dynfly.errors import ConfigError

#: semantic ids are clamped into ``[0, SEMANTIC_CLASSES)`` before the embedding.
SEMANTIC_CLASSES = 32


#: metres of every uint8 depth code, ``code / DEPTH_UINT8_SCALE`` computed in float64 and rounded to float32.
_CODE_METRES = (torch.arange(256, dtype=torch.float64) / schema.DEPTH_UINT8_SCALE).float()


def depth_code_metres(codes: Tensor) -> Tensor:
    """uint8 depth codes ``[...]`` (metres * ``DEPTH_UINT8_SCALE``, as ``history_depth`` and OpenUAV's depth PNGs
    hold them) -> float32 metres ``[...]``, on the codes' device."""
    if codes.dtype != torch.uint8:
        raise TypeError(f"depth_code_metres: expected uint8 depth codes, got {codes.dtype}")
    return _CODE_METRES.to(codes.device)[codes.long()]


def normalise_depth(depth: Tensor) -> Tensor:
    """Metres -> ``[0, 1]`` on a log scale (near obstacles keep resolution): ``log1p(d) / log1p(DEPTH_MAX)``."""
    return torch.log1p(depth.clamp(0.0, schema.DEPTH_MAX)) / math.log1p(schema.DEPTH_MAX)


def mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    """``Linear -> GELU -> Linear``."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, out_dim))


def check_views(depth: Tensor, views: int, setting: str) -> None:
    """Raise a clear error when a batch has more views than the module was built for."""
    if depth.dim() < 3 or depth.shape[-3] > views:
        raise ValueError(
            f"{setting}: expected depth [..., V<={views}, H, W] (views {', '.join(schema.VIEWS)}), "
            f"got shape {tuple(depth.shape)}"
        )


class SemanticEmbedding(nn.Module):
    """``int [..., H, W]`` class ids -> ``[..., E, H, W]`` channels (ids clamped to ``[0, 31]``)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.embed = nn.Embedding(SEMANTIC_CLASSES, dim)

    def forward(self, semantic: Tensor) -> Tensor:
        x = self.embed(semantic.long().clamp(0, SEMANTIC_CLASSES - 1))  # [..., H, W, E]
        return x.movedim(-1, -3)


class ViewEncoder(nn.Module):
    """Multi-view depth (+ semantic) -> one token per view.

    depth ``[B, V, H, W]`` metres, semantic ``[B, V, H, W]`` ids (ignored when ``semantic_dim == 0``)
    -> ``[B, V, dim]``: two stride-2 3x3 convolutions, a global average pool and a view embedding.
    """

    def __init__(
        self, dim: int, channels: int = 16, semantic_dim: int = 4, views: int = len(schema.VIEWS)
    ) -> None:
        super().__init__()
        self.views = views
        self.semantic = SemanticEmbedding(semantic_dim) if semantic_dim > 0 else None
        in_ch = 1 + max(semantic_dim, 0)
        self.conv = nn.Sequential(
            nn.Conv2d(in_ch, channels, 3, stride=2, padding=1),
            nn.GELU(),
            nn.Conv2d(channels, 2 * channels, 3, stride=2, padding=1),
            nn.GELU(),
        )
        self.proj = nn.Linear(2 * channels, dim)
        self.view_embed = nn.Parameter(torch.zeros(views, dim))
        nn.init.normal_(self.view_embed, std=0.02)

    def forward(self, depth: Tensor, semantic: Tensor | None = None) -> Tensor:
        check_views(depth, self.views, "front_end view encoder")
        lead, (v, h, w) = depth.shape[:-3], depth.shape[-3:]
        x = normalise_depth(depth).reshape(-1, 1, h, w)
        if self.semantic is not None:
            sem = semantic if semantic is not None else torch.zeros_like(depth, dtype=torch.long)
            x = torch.cat([x, self.semantic(sem.reshape(-1, h, w))], dim=1)
        x = self.conv(x).mean(dim=(-2, -1))  # [N*V, 2C]
        return self.proj(x).reshape(*lead, v, -1) + self.view_embed[:v]


class InstructionEncoder(nn.Module):
    """Hashed word ids ``int [B, L]`` (0 = padding) -> word tokens ``[B, L, dim]``, padding mask, pooled ``[B, dim]``.

    ``layers > 0`` runs that many transformer layers (with learned positions) over the word embeddings.
    ``pooling``: ``mean`` (a bag of words) or ``attention`` (softmax of a learned per-word score; cheap).
    An all-padding instruction pools to a learned "no instruction" vector (never NaN).
    """

    def __init__(
        self,
        dim: int,
        vocab: int = 1024,
        layers: int = 0,
        heads: int = 4,
        pooling: str = "mean",
        max_words: int = 64,
    ) -> None:
        super().__init__()
        if pooling not in ("mean", "attention"):
            raise ConfigError(
                f"front_end instruction pooling={pooling!r}: unknown; known: 'mean', 'attention'"
            )
        self.vocab, self.max_words, self.layers, self.pooling = vocab, max_words, layers, pooling
        self.embed = nn.Embedding(vocab, dim, padding_idx=0)
        self.empty = nn.Parameter(torch.zeros(dim))
        if layers > 0:
            self.position = nn.Parameter(torch.zeros(max_words, dim))
            nn.init.normal_(self.position, std=0.02)
            layer = nn.TransformerEncoderLayer(
                dim, heads, dim_feedforward=2 * dim, dropout=0.0, batch_first=True, norm_first=True
            )
            self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        if pooling == "attention":
            self.score = nn.Linear(dim, 1)

    def forward(self, ids: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Returns ``(tokens [B, L, dim], padding [B, L] bool (True = padding), pooled [B, dim])``."""
        if ids.numel() and (int(ids.max()) >= self.vocab or int(ids.min()) < 0):
            raise ConfigError(
                f"front_end.vocab={self.vocab}: instruction ids must lie in [0, {self.vocab}), "
                f"got min {int(ids.min())}, max {int(ids.max())} (tokenize with the same vocab)"
            )
        padding = ids == 0
        empty = padding.all(dim=1, keepdim=True)  # [B, 1]
        x = self.embed(ids)
        if self.layers > 0:
            if ids.shape[1] > self.max_words:
                raise ConfigError(
                    f"front_end instruction encoder: the batch's instructions have {ids.shape[1]} word ids, more "
                    f"than its {self.max_words} learned positions (instruction_layers > 0): tokenize instructions "
                    f"to at most {self.max_words} words (the data source's instruction_length)"
                )
            # an all-padding row attends to its first (zero) token instead of nothing
            first = torch.zeros_like(padding)
            first[:, 0] = True
            x = self.encoder(
                x + self.position[: ids.shape[1]], src_key_padding_mask=padding & ~(empty & first)
            )
        keep = ~padding
        if self.pooling == "mean":
            w = keep.to(x.dtype) / keep.sum(1, keepdim=True).clamp_min(1).to(x.dtype)
        else:
            w = self.score(x).squeeze(-1).masked_fill(padding, float("-inf"))
            w = torch.softmax(w.masked_fill(empty, 0.0), dim=1) * keep
        pooled = (w.unsqueeze(-1) * x).sum(1)
        return x, padding, torch.where(empty, self.empty, pooled)


class PoseHistoryEncoder(nn.Module):
    """Past positions ``[B, K, 3]`` (body frame, metres) + mask ``[B, K]`` -> ``[B, dim]`` by an MLP on the flat list."""

    def __init__(self, dim: int, history: int = 4, hidden: int = 64, scale: float = 10.0) -> None:
        super().__init__()
        self.history, self.scale = history, scale
        self.net = mlp(history * 4, hidden, dim)

    def forward(self, history: Tensor, mask: Tensor) -> Tensor:
        if history.shape[1] != self.history:
            raise ConfigError(
                f"front_end.history={self.history} but the batch has {history.shape[1]} history entries "
                "(set data.history to match)"
            )
        m = mask.unsqueeze(-1).to(history.dtype)
        x = torch.cat([history / self.scale * m, m], dim=-1)  # [B, K, 4]
        return self.net(x.flatten(1))


class AttentionReadout(nn.Module):
    """``tokens`` learned queries cross-attend to a token set: ``[B, N, dim]`` (+ padding ``[B, N]``) -> ``[B, tokens, dim]``.

    ``bias`` ``[B, dim]`` (optional) is added to every query, so the read-out can depend on e.g. the instruction.
    """

    def __init__(self, dim: int, tokens: int = 4, heads: int = 4) -> None:
        super().__init__()
        self.queries = nn.Parameter(torch.zeros(tokens, dim))
        nn.init.normal_(self.queries, std=0.02)
        self.norm_q, self.norm_kv, self.norm_out = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.ff = mlp(dim, 2 * dim, dim)

    def forward(self, kv: Tensor, padding: Tensor | None = None, bias: Tensor | None = None) -> Tensor:
        q = self.queries.expand(kv.shape[0], -1, -1)
        if bias is not None:
            q = q + bias.unsqueeze(1)
        kv_n = self.norm_kv(kv)
        out = q + self.attn(self.norm_q(q), kv_n, kv_n, key_padding_mask=padding, need_weights=False)[0]
        return out + self.ff(self.norm_out(out))


class SlotMemory(nn.Module):
    """A fixed number of learned memory slots summarising past frames.

    frames ``[B, K, V, H, W]`` past depth (uint8 codes as ``history_depth`` holds them, or float metres) + mask
    ``[B, K]`` -> slots ``[B, S, dim]``. Each past frame is encoded into one token (its depth views, a linear map of
    the concatenated view tokens, plus a frame-age embedding); the slots cross-attend to those past-frame tokens plus
    one learned "no memory" token, so a sample with no history still gets a finite memory.
    """

    def __init__(self, dim: int, slots: int = 4, history: int = 4, channels: int = 8, heads: int = 4) -> None:
        super().__init__()
        self.history = history
        self.views = ViewEncoder(dim, channels=channels, semantic_dim=0)
        self.frame = nn.Linear(len(schema.VIEWS) * dim, dim)
        self.age = nn.Parameter(torch.zeros(history, dim))
        self.null = nn.Parameter(torch.zeros(1, 1, dim))
        nn.init.normal_(self.age, std=0.02)
        nn.init.normal_(self.null, std=0.02)
        self.readout = AttentionReadout(dim, tokens=slots, heads=heads)

    def forward(self, frames: Tensor, mask: Tensor) -> Tensor:
        b, k, v = frames.shape[:3]
        if k != self.history:
            raise ConfigError(
                f"front_end.history={self.history} but history_depth has {k} frames (set data.history to match)"
            )
        depth = depth_code_metres(frames) if frames.dtype == torch.uint8 else frames
        views = self.views(depth)  # [B, K, V, dim]
        if v < len(schema.VIEWS):
            views = torch.cat([views, views.new_zeros(b, k, len(schema.VIEWS) - v, views.shape[-1])], dim=2)
        tokens = self.frame(views.flatten(2)) + self.age  # [B, K, dim]
        tokens = torch.cat([self.null.expand(b, -1, -1), tokens], dim=1)
        padding = torch.cat([torch.zeros_like(mask[:, :1]), ~mask], dim=1)
        return self.readout(tokens, padding)


class WaypointHistoryEncoder(nn.Module):
    """Spatio-temporal encoding of the past waypoints.

    history ``[B, K, 3]`` body frame (metres, oldest first) + mask ``[B, K]`` -> ``[B, dim]``. Each step is
    described by its position and its displacement to the next step (the current pose, the origin, after the
    last one), plus a step-age embedding; one transformer layer runs over ``[summary token, steps]`` with missing
    steps masked; the summary token is returned.
    """

    def __init__(self, dim: int, history: int = 4, heads: int = 4, scale: float = 10.0) -> None:
        super().__init__()
        self.history, self.scale = history, scale
        self.step = mlp(7, dim, dim)
        self.age = nn.Parameter(torch.zeros(history, dim))
        self.summary = nn.Parameter(torch.zeros(1, 1, dim))
        nn.init.normal_(self.age, std=0.02)
        nn.init.normal_(self.summary, std=0.02)
        self.layer = nn.TransformerEncoderLayer(
            dim, heads, dim_feedforward=2 * dim, dropout=0.0, batch_first=True, norm_first=True
        )

    def forward(self, history: Tensor, mask: Tensor) -> Tensor:
        b, k = history.shape[:2]
        if k != self.history:
            raise ConfigError(
                f"front_end.history={self.history} but the batch has {k} history entries (set data.history to match)"
            )
        m = mask.unsqueeze(-1).to(history.dtype)
        pos = history * m / self.scale
        # displacement to the next step (the current pose is the origin after the last one)
        nxt = torch.cat([pos[:, 1:], torch.zeros_like(pos[:, :1])], dim=1)
        x = self.step(torch.cat([pos, (nxt - pos) * m, m], dim=-1)) + self.age
        x = torch.cat([self.summary.expand(b, -1, -1), x], dim=1)
        padding = torch.cat([torch.zeros_like(mask[:, :1]), ~mask], dim=1)
        return self.layer(x, src_key_padding_mask=padding)[:, 0]
