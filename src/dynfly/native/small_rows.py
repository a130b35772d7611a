"""The Spline-DiT's encoder block at a few rows, fused in native code (``small_rows.c``), float32 on AVX-512 CPUs.

At batch 1 the sampler runs 8 control-point tokens through each block; there a block is bound by streaming its
weights and by the per-call overhead of the small operations between the products. One call of
:func:`encoder_block` runs a whole block on weights packed once (:class:`EncoderBlockWeights`): column panels read
front to back, layer-norm affines folded into the following layer, attention and GELU in registers. The
products are split over torch's intra-op threads (the library shares torch's OpenMP runtime); :func:`use_for` says
where the fused block is the faster path.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from dynfly.native.build import load, unavailable_reason

SOURCE = "small_rows.c"
#: columns per panel of the packed weights
PANEL = 32
#: rows (samples x tokens) up to which the fused block is used; beyond, oneDNN's blocked products are faster
MAX_ROWS = 32
_enabled = True


class _Panels(ctypes.Structure):
    _fields_ = (
        ("w", ctypes.c_void_p),
        ("b", ctypes.c_void_p),
        ("in_features", ctypes.c_int),
        ("out", ctypes.c_int),
    )


class _Block(ctypes.Structure):
    _fields_ = (
        ("qkv", _Panels),
        ("proj", _Panels),
        ("fc1", _Panels),
        ("fc2", _Panels),
        ("dim", ctypes.c_int),
        ("heads", ctypes.c_int),
        ("eps1", ctypes.c_float),
        ("eps2", ctypes.c_float),
    )


def _library() -> ctypes.CDLL | None:
    lib = load(SOURCE, ("avx512f",), ("-mavx512f", "-mfma", "-fno-math-errno", "-fopenmp"))
    if lib is not None and not getattr(lib, "_typed", False):
        lib.dynfly_linear_f32.argtypes = (
            [ctypes.POINTER(_Panels)] + [ctypes.c_void_p] * 3 + [ctypes.c_int] * 3
        )
        lib.dynfly_linear_f32.restype = None
        lib.dynfly_encoder_block_f32.argtypes = (
            [ctypes.POINTER(_Block)] + [ctypes.c_void_p] * 2 + [ctypes.c_int] * 3
        )
        lib.dynfly_encoder_block_f32.restype = ctypes.c_int
        lib._typed = True
    return lib


def available() -> bool:
    """True where the kernels compiled and loaded on this machine (see :mod:`dynfly.native.build`)."""
    return _library() is not None


def status() -> str:
    """ "on", or why the kernels are not used (for reports)."""
    return "on" if available() else f"off ({unavailable_reason(SOURCE)})"


def use_for(x: Tensor) -> bool:
    """True where :func:`encoder_block` is the faster path for rows ``x`` ``[R, d]``: float32 on the CPU, at most
    :data:`MAX_ROWS` rows, kernels available, not inside :func:`disabled`."""
    return (
        _enabled
        and x.shape[0] <= MAX_ROWS
        and x.dtype == torch.float32
        and x.device.type == "cpu"
        and available()
    )


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Within the block :func:`use_for` is False, so callers take their PyTorch path (side-by-side measurements)."""
    global _enabled
    before, _enabled = _enabled, False
    try:
        yield
    finally:
        _enabled = before


@dataclass(frozen=True)
class PanelWeight:
    """A linear layer ``[N, K]`` as float32 column panels ``[ceil(N / 32), K, 32]`` (the last one zero-padded) and
    its bias ``[ceil(N / 32) * 32]`` (zeros where the layer has none)."""

    panels: Tensor
    bias: Tensor
    in_features: int
    out_features: int
    struct: _Panels = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        layer = _Panels(self.panels.data_ptr(), self.bias.data_ptr(), self.in_features, self.out_features)
        object.__setattr__(self, "struct", layer)

    @classmethod
    def pack(cls, linear: nn.Linear, norm: nn.LayerNorm | None = None) -> PanelWeight:
        """The panels of ``linear`` (float32, CPU); with ``norm``, of ``linear(norm(x))`` with the norm's affine
        folded in (``W diag(gamma)``, ``b + W beta``, computed in float64), so that the kernel only normalises."""
        weight = linear.weight.detach()
        if weight.dtype != torch.float32 or weight.device.type != "cpu":
            raise ValueError(f"PanelWeight: a float32 CPU layer, got {weight.dtype} on {weight.device}")
        n, k = weight.shape
        w64 = weight.double()
        b64 = torch.zeros(n, dtype=torch.float64) if linear.bias is None else linear.bias.detach().double()
        if norm is not None and norm.weight is not None:
            b64 = b64 + (w64 @ norm.bias.detach().double() if norm.bias is not None else 0.0)
            w64 = w64 * norm.weight.detach().double()
        count = -(-n // PANEL)
        padded = torch.zeros(count * PANEL, k, dtype=torch.float32)
        padded[:n] = w64.float()
        bias = torch.zeros(count * PANEL, dtype=torch.float32)
        bias[:n] = b64.float()
        return cls(padded.view(count, PANEL, k).transpose(1, 2).contiguous(), bias, k, n)


@dataclass(frozen=True)
class EncoderBlockWeights:
    """A pre-norm encoder block (``x + Proj(Attn(QKV(LN1 x)))``, then ``x + FC2(GELU(FC1(LN2 x)))``) packed for
    :func:`encoder_block`; ``qkv`` and ``fc1`` carry LN1's and LN2's affine parameters."""

    qkv: PanelWeight
    proj: PanelWeight
    fc1: PanelWeight
    fc2: PanelWeight
    heads: int
    eps1: float
    eps2: float
    struct: _Block = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        dim = self.proj.out_features
        block = _Block(self.qkv.struct, self.proj.struct, self.fc1.struct, self.fc2.struct, dim, self.heads)
        block.eps1, block.eps2 = self.eps1, self.eps2
        object.__setattr__(self, "struct", block)

    @classmethod
    def pack(
        cls,
        norm1: nn.LayerNorm,
        qkv: nn.Linear,
        proj: nn.Linear,
        norm2: nn.LayerNorm,
        fc1: nn.Linear,
        fc2: nn.Linear,
        heads: int,
    ) -> EncoderBlockWeights:
        """From the block's layers (``qkv`` ``[3 d, d]`` with q, k, v stacked, ``d % heads == 0``)."""
        dim = proj.out_features
        if qkv.out_features != 3 * dim or dim % heads:
            raise ValueError(
                f"EncoderBlockWeights: qkv [3 d, d] and d % heads == 0, got {qkv}, heads={heads}"
            )
        return cls(
            PanelWeight.pack(qkv, norm1),
            PanelWeight.pack(proj),
            PanelWeight.pack(fc1, norm2),
            PanelWeight.pack(fc2),
            heads,
            float(norm1.eps),
            float(norm2.eps),
        )


def _lib_or_raise() -> ctypes.CDLL:
    lib = _library()
    if lib is None:
        raise RuntimeError(f"dynfly.native.small_rows is not available: {unavailable_reason(SOURCE)}")
    return lib


def _rows(x: Tensor, width: int, what: str) -> Tensor:
    if x.dim() != 2 or x.shape[1] != width or x.dtype != torch.float32 or x.device.type != "cpu":
        raise ValueError(
            f"{what}: float32 CPU rows [R, {width}], got {tuple(x.shape)} {x.dtype} on {x.device}"
        )
    return x.contiguous()


def linear(x: Tensor, weight: PanelWeight, residual: Tensor | None = None, gelu: bool = False) -> Tensor:
    """``x W^T + b`` ``[M, N]`` for rows ``x`` ``[M, K]``, plus ``residual`` ``[M, N]`` or through the erf GELU
    (not both)."""
    lib = _lib_or_raise()
    x = _rows(x, weight.in_features, "small_rows.linear")
    if residual is not None and gelu:
        raise ValueError("small_rows.linear: a residual or GELU epilogue, not both")
    res = None if residual is None else _rows(residual, weight.out_features, "small_rows.linear residual")
    if res is not None and res.shape[0] != x.shape[0]:
        raise ValueError(f"small_rows.linear: residual rows {res.shape[0]} != x rows {x.shape[0]}")
    out = torch.empty(x.shape[0], weight.out_features)
    res_ptr = None if res is None else res.data_ptr()
    threads = torch.get_num_threads()
    lib.dynfly_linear_f32(
        ctypes.byref(weight.struct), x.data_ptr(), res_ptr, out.data_ptr(), x.shape[0], gelu, threads
    )
    return out


def encoder_block(x: Tensor, tokens: int, weights: EncoderBlockWeights) -> Tensor:
    """The block applied to rows ``x`` ``[B * tokens, d]`` (sample-major) -> ``[B * tokens, d]``."""
    lib = _lib_or_raise()
    x = _rows(x, weights.proj.out_features, "small_rows.encoder_block")
    if x.shape[0] % tokens:
        raise ValueError(
            f"small_rows.encoder_block: {x.shape[0]} rows are not whole samples of {tokens} tokens"
        )
    out = torch.empty_like(x)
    threads = torch.get_num_threads()
    if lib.dynfly_encoder_block_f32(
        ctypes.byref(weights.struct), x.data_ptr(), out.data_ptr(), x.shape[0], tokens, threads
    ):
        raise MemoryError("small_rows.encoder_block: no scratch memory for the block")
    return out
