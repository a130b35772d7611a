"""The floor helpers' arithmetic with the clock taken out: copy bandwidth from the fastest sample, batched
products recorded at their shapes, the GEMM floor summed over every product, the roofline's report units."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from dynfly.bench import floors
from dynfly.bench.floors import Gemm, GemmFloor, copy_bandwidth, gemm_floor, record_gemms, roofline_floor
from dynfly.bench.timing import Timing


def test_copy_bandwidth_is_bytes_read_plus_written_over_the_fastest_sample(monkeypatch) -> None:
    """A 1 MiB copy whose fastest sample is 1 ms (median 2 ms): 2 MiB moved per ms, 2.097 GB/s."""
    calls = []

    def fake_measure(fn, **_kw) -> Timing:
        fn()
        calls.append(fn)
        return Timing(seconds=2e-3, best=1e-3, samples=(1e-3, 2e-3, 3e-3), number=1)

    monkeypatch.setattr(floors, "measure", fake_measure)
    assert copy_bandwidth(1 << 20, repeats=3) == pytest.approx(2 * (1 << 20) / 1e-3)
    assert len(calls) == 1


def test_record_batched_products_at_their_shapes() -> None:
    """``[2, 3, 4] @ [2, 4, 5]``: batch 2, m 3, k 4, n 5; a parameter operand of ``baddbmm`` counts as weight."""
    a, b = torch.randn(2, 3, 4), torch.randn(2, 4, 5)
    weight = nn.Parameter(torch.randn(2, 4, 5))
    gemms = record_gemms(lambda: (torch.bmm(a, b), torch.baddbmm(torch.zeros(2, 3, 5), a, weight)), [weight])
    assert [(g.batch, g.m, g.k, g.n) for g in gemms] == [(2, 3, 4, 5), (2, 3, 4, 5)]
    assert [g.weight_bytes for g in gemms] == [0, 2 * 4 * 5 * 4]
    assert gemms[0].flops == 2 * 2 * 3 * 4 * 5


def test_gemm_floor_adds_every_products_time(monkeypatch) -> None:
    """Three products of one shape at 8 us and one of another at 4 us: 28 us in all, rates per shape."""
    monkeypatch.setattr(floors, "gemm_time", lambda batch, m, k, n, dtype, device, repeats: m * 1e-6)
    one, other = Gemm(1, 8, 32, 64, torch.float32), Gemm(2, 4, 16, 8, torch.float32)
    floor = gemm_floor([one, other, one, one])
    flops_one, flops_other = 2 * 8 * 32 * 64, 2 * 2 * 4 * 16 * 8
    assert floor.seconds == pytest.approx(3 * 8e-6 + 4e-6)
    assert floor.flops == 3 * flops_one + flops_other
    assert floor.rate == pytest.approx(floor.flops / 28e-6)
    by_shape = {p["shape"]: p for p in floor.per_shape}
    assert set(by_shape) == {"1x8x32x64", "2x4x16x8"}
    assert by_shape["1x8x32x64"]["count"] == 3 and by_shape["1x8x32x64"]["dtype"] == "float32"
    assert by_shape["1x8x32x64"]["us"] == pytest.approx(8.0)
    assert by_shape["1x8x32x64"]["gflops"] == pytest.approx(flops_one / 8e-6 / 1e9)  # one product's rate
    assert by_shape["2x4x16x8"]["gflops"] == pytest.approx(flops_other / 4e-6 / 1e9)


def test_roofline_details_are_in_the_units_their_names_say() -> None:
    """100 MB at 10 GB/s (10 ms) against 1 GFLOP in 2 ms (500 GFLOP/s)."""
    gemm = GemmFloor(seconds=2e-3, flops=10**9, per_shape=())
    floor, info = roofline_floor(weight_bytes=10**8, bandwidth=10**10, gemm=gemm)
    assert floor == pytest.approx(1e-2)
    assert info == pytest.approx(
        {
            "memory_floor_ms": 10.0,
            "gemm_floor_ms": 2.0,
            "weight_mb_streamed": 100.0,
            "bandwidth_gbs": 10.0,
            "gflop": 1.0,
            "gemm_gflops": 500.0,
        }
    )
