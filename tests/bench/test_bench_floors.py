"""The floor helpers: FLOP counts by hand, recorded GEMM shapes against the modules' weights, sane bandwidths."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from dynfly.bench.floors import (
    Gemm,
    GemmFloor,
    copy_bandwidth,
    cpu_bf16_native,
    cpu_flags,
    gemm_floor,
    gemm_flops,
    gemm_time,
    record_gemms,
    roofline_floor,
)


def test_gemm_flops_by_hand():
    # [8, 512] @ [512, 2048]: 8 * 512 * 2048 multiply-adds = 8,388,608, two FLOP each
    assert gemm_flops(8, 512, 2048) == 16_777_216
    assert gemm_flops(2, 3, 4, batch=5) == 2 * 5 * 2 * 3 * 4
    assert Gemm(5, 2, 3, 4, torch.float32).flops == 240


def test_record_linear_shape_and_weight_bytes():
    layer = nn.Linear(16, 24)
    x = torch.randn(3, 5, 16)
    gemms = record_gemms(lambda: layer(x), layer.parameters())
    assert [(g.batch, g.m, g.k, g.n) for g in gemms] == [(1, 15, 16, 24)]
    # the weight operand is a parameter: its 16 x 24 fp32 entries (the bias is added outside the product)
    assert gemms[0].weight_bytes == 16 * 24 * 4
    # activations are not weights
    a, b = torch.randn(4, 6), torch.randn(6, 7)
    assert record_gemms(lambda: a @ b, layer.parameters())[0].weight_bytes == 0


@pytest.mark.parametrize("norm_first", [True, False])
def test_record_fused_encoder_layer_matches_flop_counter(norm_first):
    """The eval-mode fast path is one fused op; its products must equal the unfused path's FLOPs."""
    d, heads, tokens, batch = 32, 4, 8, 3
    layer = nn.TransformerEncoderLayer(d, heads, 4 * d, dropout=0.0, batch_first=True, norm_first=norm_first)
    x = torch.randn(batch, tokens, d)
    layer.eval()
    gemms = record_gemms(lambda: layer(x), layer.parameters())
    rows = batch * tokens
    expected = {(1, rows, d, 3 * d), (1, rows, d, d), (1, rows, d, 4 * d), (1, rows, 4 * d, d)}
    assert {(g.batch, g.m, g.k, g.n) for g in gemms if g.batch == 1} == expected
    # attention: Q K^T and A V per (sample, head)
    assert sorted((g.batch, g.m, g.k, g.n) for g in gemms if g.batch > 1) == sorted(
        [(batch * heads, tokens, d // heads, tokens), (batch * heads, tokens, tokens, d // heads)]
    )
    weights = sum(p.numel() * 4 for name, p in layer.named_parameters() if "norm" not in name)
    assert sum(g.weight_bytes for g in gemms) == weights
    layer.train()  # training mode takes the unfused path, whose linear layers FlopCounterMode counts
    counter = FlopCounterMode(display=False)
    with counter:
        layer(x)
    aten = torch.ops.aten
    linear = sum(n for op, n in counter.get_flop_counts()["Global"].items() if op in (aten.addmm, aten.mm))
    assert sum(g.flops for g in gemms if g.batch == 1) == linear
    assert sum(g.flops for g in gemms if g.batch > 1) == 2 * (
        2 * batch * heads * tokens * tokens * (d // heads)
    )


def test_record_spline_dit_sampler_flops_by_hand():
    """Per Euler step the paper block costs 2 * rows * 12 d^2 FLOP for its four linear layers (+ in / out layers)."""
    from dynfly.heads.spline_dit import SplineDiTHead
    from dynfly.types import Intent

    d, depth, n_ctrl, steps, batch = 32, 2, 8, 3, 2
    head = SplineDiTHead(context_dim=16, horizon=7, n_ctrl=n_ctrl, hidden_dim=d, depth=depth, heads=4).eval()
    intent = Intent(torch.randn(batch, 16), torch.randn(batch, 3))
    noise = torch.randn(batch, n_ctrl, 3)
    head.generate(intent, steps=steps, noise=noise)
    gemms = record_gemms(lambda: head.generate(intent, steps=steps, noise=noise), head.parameters())
    rows = batch * n_ctrl
    block = [g for g in gemms if g.batch == 1 and g.m == rows and g.k >= d and g.n >= d]
    assert sum(g.flops for g in block) == steps * depth * 2 * rows * 12 * d * d


def test_copy_bandwidth_is_finite_and_positive():
    bw = copy_bandwidth(4 << 20, repeats=2)
    assert math.isfinite(bw) and bw > 1e8  # any machine copies more than 100 MB/s
    with pytest.raises(ValueError, match="nbytes"):
        copy_bandwidth(10)


def test_gemm_floor_sums_counts_of_each_shape():
    g = Gemm(1, 8, 32, 64, torch.float32)
    floor = gemm_floor([g, g, g], repeats=2)
    assert floor.flops == 3 * g.flops
    assert len(floor.per_shape) == 1 and floor.per_shape[0]["count"] == 3
    assert floor.seconds > 0 and math.isfinite(floor.rate)
    assert gemm_time(4, 8, 16, 8, repeats=1) > 0


def test_roofline_floor_is_the_larger_term():
    gemm = GemmFloor(seconds=2e-3, flops=10**9, per_shape=())
    floor, info = roofline_floor(weight_bytes=10**8, bandwidth=10**10, gemm=gemm)  # memory: 10 ms
    assert floor == pytest.approx(1e-2)
    assert info["memory_floor_ms"] == pytest.approx(10.0) and info["gemm_floor_ms"] == pytest.approx(2.0)
    assert info["gemm_gflops"] == pytest.approx(500.0)
    floor, _ = roofline_floor(weight_bytes=10**6, bandwidth=10**10, gemm=gemm)
    assert floor == pytest.approx(2e-3)


def test_bf16_support_follows_the_cpu_flags():
    assert cpu_bf16_native() == bool(cpu_flags() & {"avx512_bf16", "amx_bf16", "bf16"})


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_the_sampling_floor_counts_the_packed_layers_weights(dtype: str):
    """A small float32 layer multiplies with a transposed copy of its weight, which is no parameter: the floor
    streamed 0.06 MB at hidden 64 where the blocks alone hold 0.16 MB per step. bf16 layers multiply with oneDNN
    layouts, opaque tensors whose storage cannot be read (which stopped the bf16 rows)."""
    from dynfly.bench import sampling
    from dynfly.bench.settings import BenchSettings

    s = BenchSettings.smoke_run()
    head = sampling.paper_head(s)
    head.inference_dtype = dtype
    (_, info), _ = sampling._floor(head, s, 1)
    net = head.inference_net()
    assert all(block.is_packed for block in net.blocks)
    transposed = [w for block in net.blocks for w in block.transposed_weights()]
    assert bool(transposed) is (dtype == "float32")  # hidden 64: every fp32 block layer is a transposed copy
    block_bytes = sum(p.numel() * p.element_size() for p in net.blocks.parameters() if p.dim() == 2)
    assert info["weight_mb_streamed"] * 1e6 >= s.sampler_steps * block_bytes
