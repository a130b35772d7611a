"""Small building blocks shared by the heads: an MLP, the flow-time embedding and a DiT adaLN-Zero block."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dynfly.errors import ConfigError
from dynfly.native import small_rows


def mlp(in_dim: int, hidden_dim: int, out_dim: int, layers: int = 2, dropout: float = 0.0) -> nn.Sequential:
    """``layers`` hidden ``Linear -> GELU (-> Dropout)`` blocks of width ``hidden_dim``, then ``Linear -> out_dim``."""
    if layers < 1:
        raise ConfigError(f"head.layers={layers}: an MLP needs at least one hidden layer")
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


def onednn_linear_available() -> bool:
    """True where PyTorch ships oneDNN's packed linear kernels (CPU builds with MKL-DNN)."""
    return torch.backends.mkldnn.is_available() and hasattr(torch.ops.mkldnn, "_linear_pointwise")


#: float32 layers up to this many weights run as one MKL ``addmm`` on a pre-transposed weight: at batch 1 it beats
#: oneDNN's packed kernel there (the default ``scale=cpu`` Spline-DiT samples 1.6x faster), while the paper-size
#: layers stream their weights faster packed (1.3x); the two are even at large batch.
SMALL_LAYER_WEIGHTS = 1 << 17


class PackedLinear:
    """An inference-only snapshot of an ``nn.Linear`` for the CPU, laid out once for the fastest small-batch
    product: bf16 and large float32 weights ``[out, in]`` reordered into oneDNN's blocked layout (GELU or a residual
    add fused into the product), small float32 ones (:data:`SMALL_LAYER_WEIGHTS`) transposed for MKL's ``addmm``.
    The layout is built on the first product (where the fused native block runs instead, never).

    ``rows_hint`` is the row count the oneDNN layout is tuned for (the batch-1 token count). The snapshot does not
    follow later updates of the layer: its owner rebuilds it when the weights change.
    """

    def __init__(self, linear: nn.Linear, rows_hint: int) -> None:
        weight = linear.weight.detach()
        if weight.device.type != "cpu":
            raise ValueError(f"PackedLinear: oneDNN packing is for CPU weights, got {weight.device}")
        self.in_features, self.out_features = linear.in_features, linear.out_features
        self.transposed = weight.dtype == torch.float32 and weight.numel() <= SMALL_LAYER_WEIGHTS
        if linear.bias is not None:
            self.bias: Tensor | None = linear.bias.detach()
        else:  # addmm needs a bias to add; oneDNN takes none
            self.bias = torch.zeros(self.out_features, dtype=weight.dtype) if self.transposed else None
        self.rows_hint = max(1, rows_hint)
        self._source: Tensor | None = weight
        self._weight: Tensor | None = None

    @property
    def weight(self) -> Tensor:
        """The oneDNN-packed weight, or the transposed ``[in, out]`` one of a small float32 layer."""
        if self._weight is None:
            weight, self._source = self._source, None
            if self.transposed:
                self._weight = weight.t().contiguous()
            else:
                self._weight = torch.ops.mkldnn._reorder_linear_weight(weight, self.rows_hint)
        return self._weight

    def __call__(self, x: Tensor, activation: str = "none") -> Tensor:
        """``activation(x W^T + b)`` for rows ``x`` ``[R, in]``; ``activation`` "none" or "gelu" (erf)."""
        if self.transposed:
            out = torch.addmm(self.bias, x, self.weight)
            return F.gelu(out) if activation == "gelu" else out
        return torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, activation, [], "none")

    def add(self, x: Tensor, residual: Tensor) -> Tensor:
        """``residual + x W^T + b`` for rows ``x`` ``[R, in]`` and ``residual`` ``[R, out]``."""
        if self.transposed:
            return torch.addmm(residual, x, self.weight).add_(self.bias)
        return torch.ops.mkldnn._linear_pointwise.binary(x, residual, self.weight, self.bias, "add")


#: legacy ``nn.TransformerEncoderLayer`` parameter names -> :class:`PreNormEncoderBlock`'s.
_ENCODER_LAYER_NAMES: dict[str, str] = {
    "self_attn.in_proj_weight": "qkv.weight",
    "self_attn.in_proj_bias": "qkv.bias",
    "self_attn.out_proj.weight": "proj.weight",
    "self_attn.out_proj.bias": "proj.bias",
    "linear1.weight": "fc1.weight",
    "linear1.bias": "fc1.bias",
    "linear2.weight": "fc2.weight",
    "linear2.bias": "fc2.bias",
}


class PreNormEncoderBlock(nn.Module):
    """A pre-norm transformer encoder block over folded token rows (the math of
    ``nn.TransformerEncoderLayer(norm_first=True, activation="gelu")``):

    ``x = x + Drop(Proj(Attn(LN1(x))))``, ``x = x + Drop(FC2(Drop(GELU(FC1(LN2(x))))))``, with one fused
    ``qkv`` projection and ``F.scaled_dot_product_attention`` (attention dropout as in ``nn.MultiheadAttention``).

    Rows ``[B * N, d]`` keep every linear layer one GEMM over the whole batch. In eval mode, after
    :meth:`pack`, the CPU path runs the linear layers on pre-packed oneDNN weights with GELU and the residual adds
    fused in, or, where that is faster (:func:`dynfly.native.small_rows.use_for`: float32 up to batch 16 at the
    paper's size, bf16 on AMX at any batch), the whole block as one native call (:mod:`dynfly.native.small_rows`,
    where it compiled). State dicts of ``nn.TransformerEncoderLayer``
    (``self_attn.in_proj_weight``, ``linear1`` ...) load.
    """

    def __init__(
        self, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0, eps: float = 1e-5
    ) -> None:
        super().__init__()
        if dim % heads:
            raise ConfigError(f"head.hidden_dim={dim} must be divisible by head.heads={heads}")
        self.heads, self.dropout = heads, dropout
        hidden = int(dim * mlp_ratio)
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)
        # the initialisation of nn.MultiheadAttention's projections
        nn.init.xavier_uniform_(self.qkv.weight)
        nn.init.zeros_(self.qkv.bias)
        nn.init.zeros_(self.proj.bias)
        self._packed: dict[str, PackedLinear] | None = None
        self._native: small_rows.EncoderBlockWeights | None = None

    def pack(self, rows_hint: int) -> None:
        """Snapshot the linear layers as :class:`PackedLinear` (CPU, inference only; see the class docstring); the
        native block's weights are snapshot on its first use."""
        self._packed = {
            name: PackedLinear(getattr(self, name), rows_hint) for name in ("qkv", "proj", "fc1", "fc2")
        }
        self._native = None

    @property
    def is_packed(self) -> bool:
        """Whether :meth:`pack` has snapshot the layers (eval-mode CPU forwards then use the packs)."""
        return self._packed is not None

    def transposed_weights(self) -> list[Tensor]:
        """The transposed copies the packed small float32 layers multiply with (none unpacked): plain tensors that
        are no parameters (the other layers' oneDNN layouts are opaque)."""
        packed = self._packed.values() if self._packed is not None else ()
        return [layer.weight for layer in packed if layer.transposed]

    def native_weights(self) -> small_rows.EncoderBlockWeights:
        """The block's weights packed for :mod:`dynfly.native.small_rows` (snapshot on first use)."""
        if self._native is None:
            layers = (self.norm1, self.qkv, self.proj, self.norm2, self.fc1, self.fc2)
            self._native = small_rows.EncoderBlockWeights.pack(*layers, heads=self.heads)
        return self._native

    def forward(self, x: Tensor, tokens: int) -> Tensor:
        """Rows ``x`` ``[B * N, d]`` (``N = tokens`` per sample, sample-major) -> ``[B * N, d]``."""
        rows, dim = x.shape
        packed = None if self.training else self._packed
        if packed and small_rows.use_for(x):
            return small_rows.encoder_block(x, tokens, self.native_weights())
        qkv = packed["qkv"](self.norm1(x)) if packed else self.qkv(self.norm1(x))
        if packed and small_rows.use_attention_for(qkv):
            attn = small_rows.attention(qkv, tokens, self.heads)
        else:
            q, k, v = qkv.view(rows // tokens, tokens, 3, self.heads, dim // self.heads).permute(
                2, 0, 3, 1, 4
            )
            p_attn = self.dropout if self.training else 0.0
            attn = (
                F.scaled_dot_product_attention(q, k, v, dropout_p=p_attn).transpose(1, 2).reshape(rows, dim)
            )
        if packed:
            x = packed["proj"].add(attn, x)
            return packed["fc2"].add(packed["fc1"](self.norm2(x), "gelu"), x)
        x = x + F.dropout(self.proj(attn), self.dropout, self.training)
        hidden = F.dropout(F.gelu(self.fc1(self.norm2(x))), self.dropout, self.training)
        return x + F.dropout(self.fc2(hidden), self.dropout, self.training)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        for old, new in _ENCODER_LAYER_NAMES.items():
            if prefix + old in state_dict and prefix + new not in state_dict:
                state_dict[prefix + new] = state_dict.pop(prefix + old)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _apply(self, fn, recurse: bool = True) -> nn.Module:
        self._packed = self._native = None  # snapshots of the old device / dtype
        return super()._apply(fn, recurse)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_packed"] = state["_native"] = None
        return state
