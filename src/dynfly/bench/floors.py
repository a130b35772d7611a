"""The machine's own limits, measured in the same run as the figures they bound.

- copy bandwidth: bytes read + written per second by a large ``Tensor.copy_`` (STREAM-copy style);
- GEMM rate: seconds of ``F.linear`` / ``torch.bmm`` at exactly the matrix shapes a model executes, recorded by
  running the model once under a dispatch mode (:func:`record_gemms`).

A sampler's floor is then ``max(weight bytes streamed / copy bandwidth, sum of its GEMM times)``: it cannot stream
its weights faster than the memory system copies, nor multiply faster than the GEMM kernels do on warm caches.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils._python_dispatch import TorchDispatchMode

from dynfly.bench.timing import measure
from dynfly.native import small_rows
from dynfly.native.build import cpu_flags

aten = torch.ops.aten


# ------------------------------------------------------------------------------------------------- CPU facts
def cpu_bf16_native() -> bool:
    """True where the CPU multiplies bf16 natively (x86 ``avx512_bf16`` / ``amx_bf16``, Arm ``bf16``)."""
    return bool(cpu_flags() & {"avx512_bf16", "amx_bf16", "bf16"})


def cpu_model_name() -> str:
    path = Path("/proc/cpuinfo")
    if path.exists():
        for line in path.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    import platform

    return platform.processor() or platform.machine()


# -------------------------------------------------------------------------------------------- copy bandwidth
def copy_bandwidth(nbytes: int, repeats: int = 5, device: str | torch.device = "cpu") -> float:
    """Bytes per second moved by ``dst.copy_(src)`` for a ``nbytes`` buffer: ``2 * nbytes / fastest time``.

    A limit is the best the machine does, so the fastest sample counts (on a shared machine the median would
    fold other processes' load into the floor).
    """
    if nbytes < 1024:
        raise ValueError(f"copy_bandwidth: nbytes must be at least 1 KiB, got {nbytes}")
    numel = nbytes // 4
    src = torch.ones(numel, dtype=torch.float32, device=device)
    dst = torch.empty_like(src)
    sync = torch.cuda.synchronize if src.is_cuda else None
    timing = measure(lambda: dst.copy_(src), repeats=repeats, warmup=2, sync=sync)
    return 2.0 * numel * 4 / timing.best


# ------------------------------------------------------------------------------------------------ GEMM shapes
@dataclass(frozen=True)
class Gemm:
    """One matrix product ``[batch, m, k] @ [batch, k, n]``; ``weight_bytes``: bytes of a parameter operand."""

    batch: int
    m: int
    k: int
    n: int
    dtype: torch.dtype
    weight_bytes: int = 0

    @property
    def flops(self) -> int:
        """Multiply-adds count 2 FLOP: ``2 * batch * m * k * n``."""
        return gemm_flops(self.m, self.k, self.n, self.batch)

    @property
    def shape(self) -> tuple[int, int, int, int, torch.dtype]:
        return (self.batch, self.m, self.k, self.n, self.dtype)


def gemm_flops(m: int, k: int, n: int, batch: int = 1) -> int:
    """FLOPs of ``[batch, m, k] @ [batch, k, n]``: ``2 * batch * m * k * n``."""
    return 2 * batch * m * k * n


class _GemmRecorder(TorchDispatchMode):
    """Records every matrix product an aten call makes, including those inside PyTorch's fused transformer ops."""

    def __init__(self, param_ptrs: set[int]) -> None:
        super().__init__()
        self.param_ptrs = param_ptrs
        self.gemms: list[Gemm] = []

    def _wbytes(self, t: torch.Tensor) -> int:
        return t.numel() * t.element_size() if t.untyped_storage().data_ptr() in self.param_ptrs else 0

    def _linear(self, rows: int, weight: torch.Tensor, bias: torch.Tensor | None = None) -> None:
        """``[rows, in] @ weight.T`` for a ``weight`` ``[out, in]``."""
        extra = 0 if bias is None else bias.numel() * bias.element_size()
        self.gemms.append(
            Gemm(
                1,
                rows,
                weight.shape[1],
                weight.shape[0],
                weight.dtype,
                weight.numel() * weight.element_size() + extra,
            )
        )

    def _attention(
        self, batch_heads: int, q_len: int, kv_len: int, head_dim: int, dtype: torch.dtype
    ) -> None:
        """``softmax(Q K^T) V``: two batched products per head."""
        self.gemms.append(Gemm(batch_heads, q_len, head_dim, kv_len, dtype))
        self.gemms.append(Gemm(batch_heads, q_len, kv_len, head_dim, dtype))

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        packet = func.overloadpacket
        if packet in (aten.mm, aten.addmm, aten._addmm_activation):
            a, b = (args[0], args[1]) if packet is aten.mm else (args[1], args[2])
            self.gemms.append(Gemm(1, a.shape[0], a.shape[1], b.shape[1], a.dtype, self._wbytes(b)))
        elif packet in (aten.bmm, aten.baddbmm):
            a, b = (args[0], args[1]) if packet is aten.bmm else (args[1], args[2])
            self.gemms.append(Gemm(a.shape[0], a.shape[1], a.shape[2], b.shape[2], a.dtype, self._wbytes(b)))
        elif packet is aten._transformer_encoder_layer_fwd:
            src, dim, heads = args[0], args[1], args[2]
            rows, tokens = src.shape[0] * src.shape[1], src.shape[1]
            self._linear(rows, args[3], args[4])  # qkv
            self._attention(src.shape[0] * heads, tokens, tokens, dim // heads, src.dtype)
            self._linear(rows, args[5], args[6])  # attention output projection
            self._linear(rows, args[14], args[15])  # feed-forward in
            self._linear(rows, args[16], args[17])  # feed-forward out
        elif packet is aten._native_multi_head_attention:
            query, dim, heads = args[0], args[3], args[4]
            rows = query.shape[0] * query.shape[1]
            self._linear(rows, args[5], args[6])
            self._attention(
                query.shape[0] * heads, query.shape[1], args[1].shape[1], dim // heads, query.dtype
            )
            self._linear(rows, args[7], args[8])
        elif packet in _ONEDNN_LINEAR_OPS:
            # pre-packed oneDNN linear layers (bias and epilogue fused): (X, W, B, ...) or (X, other, W, B, ...)
            unary = func in _ONEDNN_UNARY
            x, weight, bias = (args[0], args[1], args[2]) if unary else (args[0], args[2], args[3])
            self._linear(x.numel() // x.shape[-1], weight, bias)
        elif packet in _SDPA_OPS:
            q, k = args[0], args[1]
            self._attention(q.shape[0] * q.shape[1], q.shape[2], k.shape[2], q.shape[3], q.dtype)
        return func(*args, **kwargs)


_SDPA_OPS = tuple(
    getattr(aten, name)
    for name in (
        "_scaled_dot_product_flash_attention_for_cpu",
        "_scaled_dot_product_flash_attention",
        "_scaled_dot_product_efficient_attention",
        "_scaled_dot_product_cudnn_attention",
        "_scaled_dot_product_attention_math",
    )
    if hasattr(aten, name)
)


_ONEDNN_LINEAR_OPS = (
    (torch.ops.mkldnn._linear_pointwise,) if hasattr(torch.ops.mkldnn, "_linear_pointwise") else ()
)
_ONEDNN_UNARY = tuple(op.default for op in _ONEDNN_LINEAR_OPS)


def record_gemms(fn: Callable[[], object], params: Iterable[torch.Tensor] = ()) -> list[Gemm]:
    """Every matrix product ``fn()`` executes, in order; operands whose storage is one of ``params`` count as
    weights (their bytes are streamed once per product). The fused native blocks are opaque to a dispatch mode, so
    ``fn`` runs with them off (:func:`dynfly.native.small_rows.disabled`): the same products, as ATen ops."""
    ptrs = {p.untyped_storage().data_ptr() for p in params}
    recorder = _GemmRecorder(ptrs)
    with torch.no_grad(), small_rows.disabled(), recorder:
        fn()
    return recorder.gemms


# ------------------------------------------------------------------------------------------------ GEMM floor
@dataclass(frozen=True)
class GemmFloor:
    """The time the recorded products take on their own at the measured GEMM rate of each shape."""

    seconds: float
    flops: int
    per_shape: tuple[dict, ...]

    @property
    def rate(self) -> float:
        """FLOP/s over all products."""
        return self.flops / self.seconds if self.seconds > 0 else float("nan")


def gemm_time(
    batch: int, m: int, k: int, n: int, dtype: torch.dtype = torch.float32, device="cpu", repeats: int = 3
) -> float:
    """Fastest seconds of one product of this shape: for ``batch == 1`` the faster of ``F.linear`` (bias included)
    and, on a CPU with oneDNN, its pre-packed linear kernel (the one the Spline-DiT sampler runs); else ``bmm``."""
    gen = torch.Generator(device="cpu").manual_seed(0)

    def rand(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=gen).to(device=device, dtype=dtype)

    sync = torch.cuda.synchronize if torch.device(device).type == "cuda" else None

    def fastest(fn: Callable[[], object]) -> float:
        return measure(fn, repeats=repeats, warmup=2, min_sample_s=0.01, sync=sync).best

    with torch.no_grad():
        if batch == 1:
            x, w, b = rand(m, k), rand(n, k), rand(n)
            best = fastest(lambda: F.linear(x, w, b))
            if _ONEDNN_LINEAR_OPS and torch.device(device).type == "cpu":
                packed = torch.ops.mkldnn._reorder_linear_weight(w, m)
                linear = torch.ops.mkldnn._linear_pointwise
                best = min(best, fastest(lambda: linear(x, packed, b, "none", [], "none")))
            return best
        a, c = rand(batch, m, k), rand(batch, k, n)
        return fastest(lambda: torch.bmm(a, c))


def gemm_floor(gemms: Iterable[Gemm], device="cpu", repeats: int = 3) -> GemmFloor:
    """Sum over the products of the measured time of their shape (each distinct shape timed once)."""
    counts = Counter(g.shape for g in gemms)
    total_s, total_flops, per_shape = 0.0, 0, []
    for (batch, m, k, n, dtype), count in counts.items():
        seconds = gemm_time(batch, m, k, n, dtype, device, repeats)
        flops = gemm_flops(m, k, n, batch)
        total_s += count * seconds
        total_flops += count * flops
        per_shape.append(
            {
                "shape": f"{batch}x{m}x{k}x{n}",
                "dtype": str(dtype).removeprefix("torch."),
                "count": count,
                "us": seconds * 1e6,
                "gflops": flops / seconds / 1e9,
            }
        )
    return GemmFloor(total_s, total_flops, tuple(per_shape))


def roofline_floor(weight_bytes: int, bandwidth: float, gemm: GemmFloor) -> tuple[float, dict]:
    """``max(memory time, compute time)`` in seconds, and both terms for the report."""
    memory_s = weight_bytes / bandwidth
    return max(memory_s, gemm.seconds), {
        "memory_floor_ms": memory_s * 1e3,
        "gemm_floor_ms": gemm.seconds * 1e3,
        "weight_mb_streamed": weight_bytes / 1e6,
        "bandwidth_gbs": bandwidth / 1e9,
        "gflop": gemm.flops / 1e9,
        "gemm_gflops": gemm.rate / 1e9,
    }
