"""Small building blocks shared by the heads: an MLP, the flow-time embedding and a DiT adaLN-Zero block."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def mlp(in_dim: int, hidden_dim: int, out_dim: int, layers: int = 2, dropout: float = 0.0) -> nn.Sequential:
    """``layers`` hidden ``Linear -> GELU (-> Dropout)`` blocks of width ``hidden_dim``, then ``Linear -> out_dim``."""
    if layers < 1:
        raise ValueError(f"head.layers={layers}: an MLP needs at least one hidden layer")
    mods: list[nn.Module] = []
    width = in_dim
    for _ in range(layers):
        mods += [nn.Linear(width, hidden_dim), nn.GELU()]
        if dropout > 0:
            mods.append(nn.Dropout(dropout))
        width = hidden_dim
    mods.append(nn.Linear(width, out_dim))
    return nn.Sequential(*mods)


def timestep_embedding(tau: Tensor, dim: int, scale: float = 1000.0, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal features ``[..., dim]`` of the flow time ``tau`` ``[...]`` in ``[0, 1]``.

    ``tau`` is multiplied by ``scale`` first so that the features vary over ``[0, 1]`` (with the usual max period
    of 10000 an unscaled ``tau`` would barely move them). Frequencies ``max_period^(-i / (dim / 2))``; the first
    half holds cosines, the second sines (DiT's layout). Computed in float32.
    """
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, dtype=torch.float32, device=tau.device) / half
    )
    args = tau.to(torch.float32)[..., None] * scale * freqs
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[..., :1])], dim=-1)
    return emb


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """``x * (1 + scale) + shift`` with ``shift, scale`` ``[B, d]`` broadcast over the tokens of ``x`` ``[B, N, d]``."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


class AdaLNZeroBlock(nn.Module):
    """A DiT block: pre-norm self-attention and MLP, each modulated (shift, scale) and gated by the condition.

    ``modulation`` maps the activated condition ``[..., d]`` to ``[..., 6 d]``; it is zero-initialised, so an
    untrained block is the identity.
    """

    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        self.heads = heads
        self.dropout = dropout
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, dim))
        self.modulation = nn.Linear(dim, 6 * dim)
        nn.init.zeros_(self.modulation.weight)
        nn.init.zeros_(self.modulation.bias)

    def forward(self, x: Tensor, mod: Tensor) -> Tensor:
        """Tokens ``x`` ``[B, N, d]`` and this block's modulation ``mod`` ``[B, 6 d]`` -> ``[B, N, d]``."""
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = mod.chunk(6, dim=-1)
        batch, tokens, dim = x.shape
        q, k, v = (
            self.qkv(modulate(self.norm1(x), shift_a, scale_a))
            .reshape(batch, tokens, 3, self.heads, dim // self.heads)
            .permute(2, 0, 3, 1, 4)
        )
        attn = F.scaled_dot_product_attention(q, k, v, dropout_p=self.dropout if self.training else 0.0)
        attn = self.proj(attn.transpose(1, 2).reshape(batch, tokens, dim))
        x = x + gate_a.unsqueeze(1) * F.dropout(attn, self.dropout, self.training)
        mlp_out = self.mlp(modulate(self.norm2(x), shift_m, scale_m))
        return x + gate_m.unsqueeze(1) * F.dropout(mlp_out, self.dropout, self.training)
