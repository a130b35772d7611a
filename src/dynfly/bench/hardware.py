"""Section 0: the machine's own limits, for reference beside every later row (measured in the same run).

Copy bandwidth of a buffer larger than the last-level cache (DRAM) and the GEMM rate of ``F.linear`` at the
Spline-DiT's inner shapes (K = hidden, N = 4 hidden) for few tokens (batch 1: M = n_ctrl) and many (M = 1024),
fp32 and, where the CPU has it natively, bf16.
"""

from __future__ import annotations

import torch

from dynfly.bench.floors import copy_bandwidth, cpu_bf16_native, gemm_flops, gemm_time
from dynfly.bench.report import Row, skipped
from dynfly.bench.settings import BenchSettings

SECTION = "0 hardware"


def run(s: BenchSettings) -> list[Row]:
    bw = copy_bandwidth(s.copy_bytes, repeats=s.repeats)
    rows = [
        Row(
            SECTION,
            f"copy bandwidth ({s.copy_bytes >> 20} MiB buffer)",
            bw / 1e9,
            "GB/s",
            details={"bytes_read_plus_written_per_copy": 2 * s.copy_bytes},
        ),
    ]
    k, n = s.hidden_dim, 4 * s.hidden_dim
    dtypes = [torch.float32] + ([torch.bfloat16] if cpu_bf16_native() else [])
    for dtype in dtypes:
        tag = "fp32" if dtype == torch.float32 else "bf16"
        for m in (s.n_ctrl, 1024):
            seconds = gemm_time(1, m, k, n, dtype, repeats=s.repeats)
            rows.append(
                Row(
                    SECTION,
                    f"GEMM rate {tag} M={m} K={k} N={n}",
                    gemm_flops(m, k, n) / seconds / 1e9,
                    "GFLOP/s",
                    details={"us": seconds * 1e6},
                )
            )
    if not cpu_bf16_native():
        rows.append(skipped(SECTION, "GEMM rate bf16", "GFLOP/s", "the CPU has no native bf16"))
    return rows
