"""The Spline-DiT's encoder block fused in native code (``small_rows.c``), on AVX-512 CPUs.

At batch 1 the sampler runs 8 control-point tokens through each block; there a block is bound by streaming its
weights and by the per-call overhead of the small operations between the products. The fused float32 block beats
PyTorch's ops on oneDNN products up to batch 16 (at the paper's size), the bf16 one (AMX) at every batch
(:func:`use_for`).
One call of :func:`encoder_block` runs a whole block on weights packed once (:class:`EncoderBlockWeights`):
layer-norm affines folded into the following layer, attention and GELU in registers, the residual stream in float32.

- float32: the products read float32 column panels front to back with FMA;
- bfloat16 (where the CPU has AMX-BF16): bf16 weights as AMX tiles, the rows each product multiplies written as
  bf16 by the step before it, float32 accumulators (started from the bias or the residual) and residual stream;
  the blocks take and return bf16 rows, or float32 rows (the Spline-DiT's, never rounded at the stack's ends).

The products are split over torch's intra-op threads (the library shares torch's OpenMP runtime). :func:`use_for`
says where the fused block is the faster path; :func:`disabled` turns it off for side-by-side measurements.
Where the CPU has AVX512-BF16 but no AMX, bf16 blocks run their products on oneDNN and only their attention here
(:func:`attention`, :func:`use_attention_for`). Each thread that runs a block keeps its scratch (a few MB: the bf16
block takes at most 512 rows at a time; in huge pages where the kernel allows) for its next call, and releases it
when it exits.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
from collections.abc import Iterator
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from dynfly.native.build import cpu_flags, load, unavailable_reason

SOURCE = "small_rows.c"
#: columns per panel of the packed weights
PANEL = 32
#: bf16 weights are padded to whole AMX tiles of 32 k values
AMX_K = 32
#: float32 rows up to which the block is used: beyond, oneDNN's register-blocked GEMM outruns the 8-row panels
#: (the paper-size sampler on 2 threads: batch 1 1.8x faster, batch 16 1.04x, batch 32 0.95x, batch 64 0.93x)
FLOAT32_MAX_ROWS = 128
_BASE_FLAGS = ("-mavx512f", "-mfma", "-fno-math-errno", "-fopenmp")
_AMX_CPU = ("amx_tile", "amx_bf16", "avx512_bf16", "avx512bw", "avx512vl")
_AMX_FLAGS = ("-mavx512bw", "-mavx512vl", "-mavx512bf16", "-mamx-tile", "-mamx-bf16")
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


def _amx_cpu() -> bool:
    return all(flag in cpu_flags() for flag in _AMX_CPU)


@functools.cache
def _library() -> ctypes.CDLL | None:
    """The loaded library with its functions typed, once per process (``use_for`` asks on every block call)."""
    lib = load(SOURCE, ("avx512f",), _BASE_FLAGS + _AMX_FLAGS) if _amx_cpu() else None
    if lib is None:  # no AMX, or a compiler that does not know its flags: the float32 kernels alone
        lib = load(SOURCE, ("avx512f",), _BASE_FLAGS)
    if lib is not None:
        stack_args = [ctypes.POINTER(_Block), ctypes.c_int] + [ctypes.c_void_p] * 2 + [ctypes.c_int] * 3
        lib.dynfly_linear_f32.argtypes = (
            [ctypes.POINTER(_Panels)] + [ctypes.c_void_p] * 3 + [ctypes.c_int] * 3
        )
        lib.dynfly_linear_f32.restype = None
        lib.dynfly_encoder_stack_f32.argtypes = stack_args
        lib.dynfly_encoder_stack_f32.restype = ctypes.c_int
        if hasattr(lib, "dynfly_encoder_stack_bf16"):
            for entry in (lib.dynfly_encoder_stack_bf16, lib.dynfly_encoder_stack_bf16_f32_rows):
                entry.argtypes, entry.restype = stack_args, ctypes.c_int
            lib.dynfly_amx_ready.restype = ctypes.c_int
            lib.dynfly_attention_bf16.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_int] * 5
            lib.dynfly_attention_bf16.restype = ctypes.c_int
    return lib


def available() -> bool:
    """True where the float32 kernels compiled and loaded on this machine (see :mod:`dynfly.native.build`)."""
    return _library() is not None


@functools.cache
def bf16_available() -> bool:
    """True where the bf16 block runs: the library built with AMX and the kernel lets this process use the tiles."""
    lib = _library()
    return lib is not None and hasattr(lib, "dynfly_encoder_stack_bf16") and bool(lib.dynfly_amx_ready())


def attention_available() -> bool:
    """True where :func:`attention` runs: the library built with the bf16 instructions (it needs no AMX tiles)."""
    lib = _library()
    return lib is not None and hasattr(lib, "dynfly_attention_bf16")


def use_attention_for(qkv: Tensor) -> bool:
    """True where a bf16 block on oneDNN products should take :func:`attention` for its rows ``qkv``: bf16 on the
    CPU, the kernel available, not inside :func:`disabled` (PyTorch's SDPA on 8 bf16 tokens per sample is about
    3x slower)."""
    return _enabled and qkv.dtype == torch.bfloat16 and qkv.device.type == "cpu" and attention_available()


def status() -> str:
    """ "on" (with "+ bf16 AMX" where that runs), or why the kernels are not used (for reports)."""
    if not available():
        return f"off ({unavailable_reason(SOURCE)})"
    return "on + bf16 AMX" if bf16_available() else "on (float32 only: no AMX-BF16)"


def use_for(x: Tensor, weights: torch.dtype | None = None) -> bool:
    """True where :func:`encoder_block` / :func:`encoder_stack` is the faster path for rows ``x`` ``[R, d]`` through
    blocks of ``weights`` dtype (default ``x.dtype``; float32 rows may go through bf16 blocks): float32 weights up
    to :data:`FLOAT32_MAX_ROWS` rows, bf16 at any count (where :func:`bf16_available`), on the CPU, not inside
    :func:`disabled`. (bf16, 6 paper-size blocks on one thread against oneDNN's products around the native
    attention: 512 rows 28 vs 34 ms, 1024 rows 59 vs 64, 2048 rows 99 vs 118-124.)"""
    weights = x.dtype if weights is None else weights
    if not _enabled or x.device.type != "cpu" or x.dtype not in (weights, torch.float32):
        return False
    if weights == torch.float32:
        return x.shape[0] <= FLOAT32_MAX_ROWS and available()
    return weights == torch.bfloat16 and bf16_available()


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
    """A linear layer ``[N, K]`` packed for the kernels, with its bias as float32 ``[ceil(N / 32) * 32]``
    (zero-padded; zeros where the layer has none).

    float32: column panels ``[ceil(N / 32), K, 32]``; bf16: AMX tiles ``[2 ceil(N / 32), K32 / 32, 16, 16, 2]``
    (column group, k block, k pair, column, pair member; ``K32`` is ``K`` rounded up to 32). Padding is zeros.
    """

    panels: Tensor
    bias: Tensor
    in_features: int
    out_features: int
    struct: _Panels = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        layer = _Panels(self.panels.data_ptr(), self.bias.data_ptr(), self.in_features, self.out_features)
        object.__setattr__(self, "struct", layer)

    @property
    def dtype(self) -> torch.dtype:
        return self.panels.dtype

    @classmethod
    def pack(cls, linear: nn.Linear, norm: nn.LayerNorm | None = None) -> PanelWeight:
        """The packed ``linear`` (float32 or bf16 as its weight, CPU); with ``norm``, of ``linear(norm(x))`` with the
        norm's affine folded in (``W diag(gamma)``, ``b + W beta``, in float64 then rounded once)."""
        weight = linear.weight.detach()
        if weight.dtype not in (torch.float32, torch.bfloat16) or weight.device.type != "cpu":
            raise ValueError(
                f"PanelWeight: a float32 or bf16 CPU layer, got {weight.dtype} on {weight.device}"
            )
        n, k = weight.shape
        w64 = weight.double()
        b64 = torch.zeros(n, dtype=torch.float64) if linear.bias is None else linear.bias.detach().double()
        if norm is not None and norm.weight is not None:
            if norm.bias is not None:
                b64 = b64 + w64 @ norm.bias.detach().double()
            w64 = w64 * norm.weight.detach().double()
        columns = -(-n // PANEL) * PANEL
        bias = torch.zeros(columns, dtype=torch.float32)
        bias[:n] = b64.float()
        if weight.dtype == torch.float32:
            padded = torch.zeros(columns, k, dtype=torch.float32)
            padded[:n] = w64.float()
            panels = padded.view(columns // PANEL, PANEL, k).transpose(1, 2).contiguous()
        else:
            k32 = -(-k // AMX_K) * AMX_K
            padded = torch.zeros(columns, k32, dtype=torch.bfloat16)
            padded[:n, :k] = w64.to(torch.bfloat16)
            groups = padded.view(columns // 16, 16, k32 // AMX_K, AMX_K // 2, 2)
            panels = groups.permute(0, 2, 3, 1, 4).contiguous()
        return cls(panels, bias, k, n)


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

    @property
    def dtype(self) -> torch.dtype:
        return self.qkv.dtype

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


def _rows(x: Tensor, width: int, dtype: torch.dtype, what: str) -> Tensor:
    if x.dim() != 2 or x.shape[1] != width or x.dtype != dtype or x.device.type != "cpu":
        raise ValueError(
            f"{what}: {dtype} CPU rows [R, {width}], got {tuple(x.shape)} {x.dtype} on {x.device}"
        )
    return x.contiguous()


def linear(x: Tensor, weight: PanelWeight, residual: Tensor | None = None, gelu: bool = False) -> Tensor:
    """``x W^T + b`` ``[M, N]`` for float32 rows ``x`` ``[M, K]``, plus ``residual`` ``[M, N]`` or through the erf
    GELU (not both)."""
    lib = _lib_or_raise()
    x = _rows(x, weight.in_features, torch.float32, "small_rows.linear")
    if weight.dtype != torch.float32:
        raise ValueError(f"small_rows.linear: float32 weights, got {weight.dtype}")
    if residual is not None and gelu:
        raise ValueError("small_rows.linear: a residual or GELU epilogue, not both")
    res = None
    if residual is not None:
        res = _rows(residual, weight.out_features, torch.float32, "small_rows.linear residual")
        if res.shape[0] != x.shape[0]:
            raise ValueError(f"small_rows.linear: residual rows {res.shape[0]} != x rows {x.shape[0]}")
    out = torch.empty(x.shape[0], weight.out_features)
    res_ptr = None if res is None else res.data_ptr()
    threads = torch.get_num_threads()
    lib.dynfly_linear_f32(
        ctypes.byref(weight.struct), x.data_ptr(), res_ptr, out.data_ptr(), x.shape[0], gelu, threads
    )
    return out


@dataclass(frozen=True)
class EncoderStack:
    """Blocks of one width, MLP width and dtype, run in turn by one :func:`encoder_stack` call (the Spline-DiT's
    ``depth`` blocks: one native call per sampler step instead of one per block)."""

    blocks: tuple[EncoderBlockWeights, ...]
    structs: ctypes.Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.blocks:
            raise ValueError("EncoderStack: at least one block")
        first = self.blocks[0]
        shape = (first.dtype, first.proj.out_features, first.fc1.out_features)
        for i, block in enumerate(self.blocks):
            if (block.dtype, block.proj.out_features, block.fc1.out_features) != shape:
                raise ValueError(
                    f"EncoderStack: block {i} is {block.dtype} of width {block.proj.out_features} and MLP width "
                    f"{block.fc1.out_features}; block 0 is {shape[0]} of {shape[1]} and {shape[2]}"
                )
        structs = (_Block * len(self.blocks))(*(block.struct for block in self.blocks))
        object.__setattr__(self, "structs", structs)

    @property
    def dtype(self) -> torch.dtype:
        return self.blocks[0].dtype

    @property
    def dim(self) -> int:
        return self.blocks[0].proj.out_features


def encoder_block(x: Tensor, tokens: int, weights: EncoderBlockWeights) -> Tensor:
    """The block applied to rows ``x`` ``[B * tokens, d]`` (sample-major, the weights' dtype) -> ``[B * tokens, d]``."""
    return _run(
        x, tokens, ctypes.byref(weights.struct), 1, weights.dtype, weights.proj.out_features, "encoder_block"
    )


def encoder_stack(x: Tensor, tokens: int, stack: EncoderStack) -> Tensor:
    """The stack's blocks applied in turn to rows ``x`` ``[B * tokens, d]`` -> ``[B * tokens, d]`` in ``x``'s dtype,
    in one call. In float32 the same as :func:`encoder_block` block after block; in bf16 the residual stream stays
    float32 between the blocks too (the per-block calls round it to bf16 after each), and float32 rows through a
    bf16 stack are never rounded to bf16 at all (only the rows the products multiply are)."""
    return _run(x, tokens, stack.structs, len(stack.blocks), stack.dtype, stack.dim, "encoder_stack")


def _run(x: Tensor, tokens: int, blocks, count: int, dtype: torch.dtype, dim: int, what: str) -> Tensor:
    """The blocks on rows ``x`` of ``dtype`` (the weights'), or float32 rows through bf16 weights."""
    lib = _lib_or_raise()
    float_rows = dtype == torch.bfloat16 and x.dtype == torch.float32
    x = _rows(x, dim, torch.float32 if float_rows else dtype, f"small_rows.{what}")
    if x.shape[0] % tokens:
        raise ValueError(f"small_rows.{what}: {x.shape[0]} rows are not whole samples of {tokens} tokens")
    if dtype == torch.bfloat16 and not bf16_available():
        raise RuntimeError(f"small_rows.{what}: bf16 needs AMX-BF16 ({status()})")
    if dtype == torch.float32:
        run = lib.dynfly_encoder_stack_f32
    else:
        run = lib.dynfly_encoder_stack_bf16_f32_rows if float_rows else lib.dynfly_encoder_stack_bf16
    out = torch.empty_like(x)
    if run(blocks, count, x.data_ptr(), out.data_ptr(), x.shape[0], tokens, torch.get_num_threads()):
        raise MemoryError(f"small_rows.{what}: no scratch memory for the blocks")
    return out


def attention(qkv: Tensor, tokens: int, heads: int) -> Tensor:
    """Softmax self-attention of each sample's ``tokens`` rows, per head, for bf16 rows ``qkv`` ``[B * tokens, 3 d]``
    (q | k | v, heads side by side, sample-major) -> ``[B * tokens, d]`` bf16, computed in float32 and rounded
    once (where :func:`attention_available`; the oneDNN path of a large bf16 block runs it between its products)."""
    lib = _lib_or_raise()
    if not attention_available():
        raise RuntimeError(f"small_rows.attention: needs the library's bf16 kernels ({status()})")
    if qkv.dim() != 2 or qkv.shape[1] % (3 * heads) or qkv.shape[0] % tokens:
        raise ValueError(
            f"small_rows.attention: rows [B * {tokens}, 3 d] with d % {heads} == 0, got {tuple(qkv.shape)}"
        )
    dim = qkv.shape[1] // 3
    qkv = _rows(qkv, 3 * dim, torch.bfloat16, "small_rows.attention")
    out = torch.empty(qkv.shape[0], dim, dtype=qkv.dtype)
    if lib.dynfly_attention_bf16(
        qkv.data_ptr(), out.data_ptr(), qkv.shape[0], tokens, dim, heads, torch.get_num_threads()
    ):
        raise MemoryError("small_rows.attention: no scratch memory")
    return out
