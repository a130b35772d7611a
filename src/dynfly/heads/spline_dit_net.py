"""The Spline-DiT network: the velocity field ``v_theta(X_tau, h_tau)`` over B-spline control-point tokens.

Condition (paper, Eq. condition / fuse): ``h_tau = Fuse(Proj_vis(f) + MLP_tar(g) + MLP_tau(Embed(tau)))`` with the
pooled context ``f`` ``[B, D]``, the local target ``g`` ``[B, 3]`` and the flow time ``tau`` ``[B]``.
Tokens: ``z_j = W_in x_j + p_j`` for the ``N`` control points ``x_j`` ``[3]`` with learnable embeddings ``p_j``.

``conditioning="add"`` (the paper's): ``LayerNorm(h_tau)`` is added to every token, ``depth`` pre-norm encoder
blocks follow (:class:`PreNormEncoderBlock`, over the folded rows ``[B * N, d]``), then ``LayerNorm`` + ``Linear``
-> velocity ``[B, N, 3]``. State dicts of the earlier ``nn.TransformerEncoder`` layout (``encoder.layers.i.*``)
load into it.
``conditioning="adaln"``: DiT adaLN-Zero blocks (shift / scale / gate per block from ``h_tau``) and a modulated
final layer. In both the output layer is zero-initialised: an untrained network predicts zero velocity.

The computation is split so callers can hoist what does not change during sampling:
``static_condition`` (context and target, once per trajectory), ``time_embedding`` (once per time grid),
``condition`` (the per-time conditioning, batched over the grid), ``denoise`` (the token transformer).
:meth:`SplineDiT.pack` prepares an eval-mode CPU copy for inference (pre-packed oneDNN weights).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dynfly.errors import ConfigError
from dynfly.heads.layers import AdaLNZeroBlock, PreNormEncoderBlock, modulate, timestep_embedding
from dynfly.native import small_rows

#: conditioning modes of :class:`SplineDiT`.
CONDITIONINGS: tuple[str, ...] = ("add", "adaln")


class SplineDiT(nn.Module):
    """``v_theta``: control points ``[B, N, 3]`` and conditions -> velocity ``[B, N, 3]``."""

    def __init__(
        self,
        context_dim: int,
        n_ctrl: int,
        hidden_dim: int = 512,
        depth: int = 6,
        heads: int = 8,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
        conditioning: str = "add",
        time_dim: int = 256,
        time_scale: float = 1000.0,
    ) -> None:
        super().__init__()
        if conditioning not in CONDITIONINGS:
            raise ConfigError(
                f"head.conditioning={conditioning!r}: unknown; known: {', '.join(CONDITIONINGS)}"
            )
        if hidden_dim % heads:
            raise ConfigError(f"head.hidden_dim={hidden_dim} must be divisible by head.heads={heads}")
        if depth < 1:
            raise ConfigError(f"head.depth={depth}: the Spline-DiT needs at least one block")
        d = hidden_dim
        self.conditioning = conditioning
        self.hidden_dim, self.depth, self.n_ctrl = d, depth, n_ctrl
        self.time_dim, self.time_scale = time_dim, time_scale
        self.proj_vis = nn.Linear(context_dim, d)
        self.mlp_tar = nn.Sequential(nn.Linear(3, d), nn.SiLU(), nn.Linear(d, d))
        self.mlp_tau = nn.Sequential(nn.Linear(time_dim, d), nn.SiLU(), nn.Linear(d, d))
        self.fuse = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.w_in = nn.Linear(3, d)
        self.pos = nn.Parameter(torch.randn(n_ctrl, d) * 0.02)
        if conditioning == "add":
            self.cond_norm = nn.LayerNorm(d)
            self.blocks = nn.ModuleList(
                PreNormEncoderBlock(d, heads, mlp_ratio, dropout) for _ in range(depth)
            )
            self.final_norm = nn.LayerNorm(d)
        else:
            self.blocks = nn.ModuleList(AdaLNZeroBlock(d, heads, mlp_ratio, dropout) for _ in range(depth))
            self.final_norm = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
            self.final_modulation = nn.Linear(d, 2 * d)
            nn.init.zeros_(self.final_modulation.weight)
            nn.init.zeros_(self.final_modulation.bias)
        self.out = nn.Linear(d, 3)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self._stack: small_rows.EncoderStack | None = None

    @property
    def dtype(self) -> torch.dtype:
        """The dtype the condition and the blocks compute in (the token input / output layers may differ)."""
        return self.fuse[0].weight.dtype

    @property
    def condition_dim(self) -> int:
        """Width of :meth:`condition`'s output: ``d`` (add) or ``6 d depth + 2 d`` (adaln)."""
        d = self.hidden_dim
        return d if self.conditioning == "add" else 6 * d * self.depth + 2 * d

    def static_condition(self, context: Tensor, target: Tensor) -> Tensor:
        """``Proj_vis(f) + MLP_tar(g)`` ``[B, d]`` from the pooled context ``[B, D]`` and target ``[B, 3]``."""
        return self.proj_vis(context.to(self.dtype)) + self.mlp_tar(target.to(self.dtype))

    def time_embedding(self, tau: Tensor) -> Tensor:
        """``MLP_tau(Embed(tau))`` ``[..., d]`` for flow times ``tau`` ``[...]`` in ``[0, 1]``."""
        return self.mlp_tau(timestep_embedding(tau, self.time_dim, self.time_scale).to(self.dtype))

    def condition(self, static: Tensor, time_emb: Tensor) -> Tensor:
        """Per-time conditioning ``[..., condition_dim]`` from ``static`` and ``time_emb`` (broadcast, ``[..., d]``).

        add: ``LayerNorm(h_tau)``; adaln: every block's ``(shift, scale, gate) x 2`` then the final ``(shift, scale)``
        from ``SiLU(h_tau)``, concatenated.
        """
        h = self.fuse(static + time_emb)
        if self.conditioning == "add":
            return self.cond_norm(h)
        act = F.silu(h)
        return torch.cat([blk.modulation(act) for blk in self.blocks] + [self.final_modulation(act)], dim=-1)

    def denoise(self, x: Tensor, cond: Tensor) -> Tensor:
        """Velocity ``[B, N, 3]`` of control points ``x`` ``[B, N, 3]`` under ``cond`` ``[B, condition_dim]``."""
        tokens = self.w_in(x.to(self.w_in.weight.dtype)) + self.pos
        if self.conditioning == "add":
            batch, n, d = tokens.shape
            rows = self._encoder((tokens + cond.unsqueeze(1)).reshape(batch * n, d), n)
            return self.out(self.final_norm(rows.to(self.out.weight.dtype))).view(batch, n, -1)
        width = 6 * self.hidden_dim
        for i, blk in enumerate(self.blocks):
            tokens = blk(tokens, cond[..., i * width : (i + 1) * width])
        shift, scale = cond[..., self.depth * width :].chunk(2, dim=-1)
        return self.out(modulate(self.final_norm(tokens), shift, scale))

    def _encoder(self, rows: Tensor, tokens: int) -> Tensor:
        """The "add" blocks over rows ``[B * N, d]`` (float32 in a bf16 copy, whose token layers stay float32):
        all of them in one native call where packed blocks would run natively one by one
        (:func:`dynfly.native.small_rows.use_for`; float32 rows go in and out of bf16 blocks unrounded), else block
        by block in the blocks' dtype."""
        if not self.training and self.blocks[0].is_packed and small_rows.use_for(rows, self.dtype):
            if self._stack is None:
                self._stack = small_rows.EncoderStack(tuple(blk.native_weights() for blk in self.blocks))
            return small_rows.encoder_stack(rows, tokens, self._stack)
        rows = rows.to(self.dtype)
        for blk in self.blocks:
            rows = blk(rows, tokens)
        return rows

    def pack(self) -> SplineDiT:
        """Pre-pack the encoder blocks' linear layers for CPU inference (``conditioning="add"``; see
        :class:`PreNormEncoderBlock`); only eval-mode forwards use them. In a bf16 network the token input and
        output layers (``w_in``, ``final_norm``, ``out``: 3-wide products and one norm) return to float32: PyTorch's
        bf16 CPU kernels take 40-100 us for them per call at 8 tokens, a tenth of a batch-1 sampling step, float32
        ones 4-10 us. Returns ``self``."""
        if self.conditioning == "add":
            self._stack = None
            for blk in self.blocks:
                blk.pack(rows_hint=self.n_ctrl)
            for layer in (self.w_in, self.final_norm, self.out):
                layer.float()
        return self

    def _apply(self, fn, recurse: bool = True) -> nn.Module:
        self._stack = None  # a snapshot of the old device / dtype (the blocks drop theirs)
        return super()._apply(fn, recurse)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_stack"] = None
        return state

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        legacy = prefix + "encoder.layers."
        for key in [k for k in state_dict if k.startswith(legacy)]:
            state_dict[prefix + "blocks." + key[len(legacy) :]] = state_dict.pop(key)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, x: Tensor, tau: Tensor, context: Tensor, target: Tensor) -> Tensor:
        """The straightforward ``v_theta(X_tau, h_tau)``: ``x`` ``[B, N, 3]``, ``tau`` ``[B]``, context ``[B, D]``."""
        cond = self.condition(self.static_condition(context, target), self.time_embedding(tau))
        return self.denoise(x, cond)
