"""Section 1: Spline-DiT sampling (``generate``, 10 Euler steps at the paper's size) beside the machine's floor.

CPU rows: batch-1 latency against ``max(weight bytes / copy bandwidth, GEMM time at the model's shapes)``
(target ratio >= 0.67, i.e. within 1.5x of the floor) and large-batch throughput against the measured GEMM rate
at the same shapes (target >= 0.7); fp32 always, bf16 where the CPU multiplies bf16 natively, torch.compile with
``--compile``. The encoder blocks run as fused native calls (:mod:`dynfly.native.small_rows`) where the kernels
are available (float32 up to batch 16, bf16 on AMX at any batch); rows beside each dtype compare them with the same
sampler on oneDNN's products (batch 1, and for bf16 the large batch). CUDA rows
(where a device is present): batch-1 latency with and without the CUDA graph and bf16 large-batch throughput,
against the issue's absolute targets (3 ms, 50k trajectories/s).
"""

from __future__ import annotations

import copy
import time

import torch

from dynfly.bench.floors import copy_bandwidth, cpu_bf16_native, gemm_floor, record_gemms, roofline_floor
from dynfly.bench.report import Row, latency_row, skipped, speedup_row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure, measure_interleaved
from dynfly.native import small_rows
from dynfly.types import Intent

SECTION = "1 sampling"
BATCH1_TARGET = 0.67  # within 1.5x of the floor
LARGE_BATCH_TARGET = 0.7  # of the measured GEMM rate
CUDA_GRAPH_BUDGET_MS = 3.0
CUDA_BF16_TARGET = 50_000.0  # trajectories / s
#: how the rows name each ``inference_dtype``
DTYPE_TAGS = {"float32": "fp32", "bfloat16": "bf16"}


def paper_head(s: BenchSettings, **kwargs):
    """A freshly initialised ``SplineDiTHead`` of the settings' size, in eval mode."""
    from dynfly.heads.spline_dit import SplineDiTHead

    head = SplineDiTHead(
        context_dim=s.context_dim,
        horizon=s.horizon,
        n_ctrl=s.n_ctrl,
        hidden_dim=s.hidden_dim,
        depth=s.depth,
        heads=s.heads,
        steps=s.sampler_steps,
        **kwargs,
    )
    # the output layer is zero-initialised; random weights there make the sampled state non-trivial
    torch.nn.init.normal_(head.net.out.weight, std=0.02)
    return head.eval()


def sampler_inputs(s: BenchSettings, batch: int, device="cpu", seed: int = 0) -> tuple[Intent, torch.Tensor]:
    """A random intent (context ``[B, D]``, target ``[B, 3]``) and initial noise ``[B, n_ctrl, 3]``."""
    gen = torch.Generator().manual_seed(seed)
    context = torch.randn(batch, s.context_dim, generator=gen)
    target = torch.randn(batch, 3, generator=gen) * 5.0
    noise = torch.randn(batch, s.n_ctrl, 3, generator=gen)
    return Intent(context.to(device), target.to(device)), noise.to(device)


def run(s: BenchSettings) -> list[Row]:
    head = paper_head(s)
    rows: list[Row] = []
    dtypes = ["float32"]
    if cpu_bf16_native():
        dtypes.append("bfloat16")
    for dtype in dtypes:
        rows += cpu_rows(head, s, dtype)
    if "bfloat16" not in dtypes:
        rows += bf16_skipped(s)
    rows += compile_rows(head, s, dtypes) if s.compile else _compile_skipped(s, dtypes)
    rows += cuda_rows(s)
    return rows


def bf16_skipped(s: BenchSettings) -> list[Row]:
    """The bf16 rows of a CPU without native bf16, each in the unit its measured row has."""
    reason = "the CPU has no native bf16 (avx512_bf16 / amx_bf16)"
    return [
        skipped(SECTION, "batch-1 latency bf16", "ms", reason),
        skipped(SECTION, f"batch-{s.large_batch} throughput bf16", "traj/s", reason),
    ]


def _generate_fn(head, s: BenchSettings, batch: int, device="cpu"):
    intent, noise = sampler_inputs(s, batch, device)
    return lambda: head.generate(intent, steps=s.sampler_steps, noise=noise)


def _floor(head, s: BenchSettings, batch: int):
    """The recorded products of one ``generate`` call and their roofline floor on this CPU."""
    fn = _generate_fn(head, s, batch)
    fn()  # builds the inference caches (bf16 copy, time embeddings, packed layers) outside the recording
    net = head.inference_net()
    # the packed layers' weights are streamed too: a small float32 layer multiplies with a transposed copy
    params = [*net.parameters(), *(w for block in net.blocks for w in block.transposed_weights())]
    gemms = record_gemms(fn, params)
    weight_bytes = sum(g.weight_bytes for g in gemms)
    per_sample_weights = sum(p.numel() * p.element_size() for p in net.parameters())
    bandwidth = copy_bandwidth(max(per_sample_weights, 1 << 20), repeats=s.repeats)
    floor = gemm_floor(gemms, repeats=s.repeats)
    return roofline_floor(weight_bytes, bandwidth, floor), floor


def cpu_rows(head, s: BenchSettings, dtype: str) -> list[Row]:
    """Batch-1 latency vs the roofline floor and large-batch throughput vs the GEMM rate, for one weight dtype."""
    head.inference_dtype = dtype
    tag = DTYPE_TAGS[dtype]
    rows = []
    with torch.inference_mode(False):
        t1 = measure(_generate_fn(head, s, 1), repeats=s.repeats, warmup=s.warmup + 1)
        (floor_s, floor_info), _ = _floor(head, s, 1)
        rows.append(
            latency_row(
                SECTION,
                f"batch-1 latency {tag}",
                t1.seconds,
                "floor: max(bytes/BW, GEMM)",
                floor_s,
                BATCH1_TARGET,
                details={**floor_info, "steps": s.sampler_steps, "best_ms": t1.best * 1e3},
            )
        )
        rows.append(native_block_row(head, s, dtype, 1))
        big = s.large_batch
        # a median of all the repeats: on a shared machine one slow sample among two would set the figure
        tb = measure(_generate_fn(head, s, big), repeats=s.repeats, warmup=s.warmup)
        (_, big_info), gemm = _floor(head, s, big)
        rows.append(
            speedup_row(
                SECTION,
                f"batch-{big} throughput {tag}",
                big / tb.seconds,
                "at measured GEMM rate",
                big / gemm.seconds,
                "traj/s",
                LARGE_BATCH_TARGET,
                details={**big_info, "achieved_gflops": gemm.flops / tb.seconds / 1e9, "batch": big},
            )
        )
        if dtype == "bfloat16":  # float32 blocks run on oneDNN at this size anyway
            rows.append(native_block_row(head, s, dtype, big))
    head.inference_dtype = "float32"
    return rows


def native_block_row(head, s: BenchSettings, dtype: str, batch: int) -> Row:
    """Latency at ``batch`` with the fused native encoder blocks against the same sampler on oneDNN's packed
    products (``small_rows.disabled()``), interleaved; skipped where the native kernels for ``dtype`` are not
    available."""
    tag = DTYPE_TAGS[dtype]
    name = f"batch-{batch} latency {tag} native blocks"
    if not (small_rows.available() if dtype == "float32" else small_rows.bf16_available()):
        return skipped(SECTION, name, "ms", f"native kernels {small_rows.status()}")
    fn = _generate_fn(head, s, batch)

    def onednn() -> None:
        with small_rows.disabled():
            fn()

    native, packed = measure_interleaved([fn, onednn], repeats=s.repeats, warmup=s.warmup + 1)
    details = {"native_best_ms": native.best * 1e3, "onednn_best_ms": packed.best * 1e3}
    return latency_row(SECTION, name, native.seconds, "oneDNN blocks", packed.seconds, None, details=details)


def compile_rows(head, s: BenchSettings, dtypes: list[str]) -> list[Row]:
    """The sampler with ``torch_compile=True`` against the eager fast sampler (same weights), at batch 1 and large
    batch, for each weight dtype; the first call's compile time goes into the details."""
    rows = []
    for dtype in dtypes:
        tag = DTYPE_TAGS[dtype]
        eager_head = copy.deepcopy(head)
        eager_head.inference_dtype = dtype
        compiled_head = copy.deepcopy(eager_head)
        compiled_head.torch_compile = True
        for batch, unit in ((1, "ms"), (s.large_batch, "traj/s")):
            eager = _generate_fn(eager_head, s, batch)
            fast = _generate_fn(compiled_head, s, batch)
            start = time.perf_counter()
            fast()
            compile_s = time.perf_counter() - start
            reps = s.repeats if batch == 1 else max(2, s.repeats // 2)
            # interleaved: inductor's compile workers start up in the background after the first compile
            t_eager, t_fast = measure_interleaved([eager, fast], repeats=reps, warmup=s.warmup)
            details = {"compile_s": compile_s, "eager_ms": t_eager.seconds * 1e3}
            if batch == 1:
                rows.append(
                    latency_row(
                        SECTION,
                        f"batch-1 latency {tag} torch.compile",
                        t_fast.seconds,
                        "eager",
                        t_eager.seconds,
                        None,
                        details=details,
                    )
                )
            else:
                rows.append(
                    speedup_row(
                        SECTION,
                        f"batch-{batch} throughput {tag} torch.compile",
                        batch / t_fast.seconds,
                        "eager",
                        batch / t_eager.seconds,
                        unit,
                        None,
                        details=details,
                    )
                )
    return rows


def _compile_skipped(s: BenchSettings, dtypes: list[str]) -> list[Row]:
    rows = []
    for dtype in dtypes:
        tag = DTYPE_TAGS[dtype]
        rows.append(skipped(SECTION, f"batch-1 latency {tag} torch.compile", "ms", "opt-in: pass --compile"))
        rows.append(
            skipped(
                SECTION,
                f"batch-{s.large_batch} throughput {tag} torch.compile",
                "traj/s",
                "opt-in: pass --compile",
            )
        )
    return rows


def cuda_rows(s: BenchSettings) -> list[Row]:
    """Batch-1 latency eager vs CUDA graph, and bf16 large-batch throughput, on the first CUDA device."""
    names = (
        "CUDA batch-1 latency eager",
        "CUDA batch-1 latency CUDA graph",
        f"CUDA batch-{s.cuda_large_batch} bf16",
    )
    if not torch.cuda.is_available():
        return [
            skipped(SECTION, names[0], "ms", "no CUDA device"),
            skipped(SECTION, names[1], "ms", "no CUDA device", target=1.0),
            skipped(SECTION, names[2], "traj/s", "no CUDA device", target=1.0),
        ]
    sync = torch.cuda.synchronize
    device = torch.device("cuda")
    head = paper_head(s).to(device)
    reps = max(s.repeats, 10)
    eager = measure(_generate_fn(head, s, 1, device), repeats=reps, warmup=3, sync=sync)
    head.cuda_graph = True
    graphed = measure(_generate_fn(head, s, 1, device), repeats=reps, warmup=3, sync=sync)
    head.cuda_graph = False
    head.inference_dtype = "bfloat16"
    big = s.cuda_large_batch
    tb = measure(_generate_fn(head, s, big, device), repeats=s.repeats, warmup=2, sync=sync)
    info = {"device": torch.cuda.get_device_name(0)}
    return [
        latency_row(SECTION, names[0], eager.seconds, "CUDA graph", graphed.seconds, None, details=info),
        latency_row(
            SECTION, names[1], graphed.seconds, "issue budget", CUDA_GRAPH_BUDGET_MS / 1e3, 1.0, details=info
        ),
        speedup_row(
            SECTION, names[2], big / tb.seconds, "issue target", CUDA_BF16_TARGET, "traj/s", 1.0, details=info
        ),
    ]
