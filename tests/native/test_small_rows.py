"""The fused small-row encoder block and its linear layers against PyTorch and float64 references."""

from __future__ import annotations

import multiprocessing
import os

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from dynfly.heads.layers import PreNormEncoderBlock
from dynfly.native import small_rows

needs_native = pytest.mark.skipif(not small_rows.available(), reason=f"native kernels {small_rows.status()}")
pytestmark = needs_native


def _randomised_block(dim: int, heads: int, seed: int = 0) -> PreNormEncoderBlock:
    """Non-trivial norms and biases, so that folding the layer-norm affine into the products is exercised."""
    torch.manual_seed(seed)
    block = PreNormEncoderBlock(dim, heads)
    with torch.no_grad():
        for norm in (block.norm1, block.norm2):
            norm.weight.normal_(1.0, 0.3)
            norm.bias.normal_(0.0, 0.3)
        for layer in (block.qkv, block.proj, block.fc1, block.fc2):
            layer.bias.normal_(0.0, 0.1)
    return block.eval()


def _weights(block: PreNormEncoderBlock) -> small_rows.EncoderBlockWeights:
    layers = (block.norm1, block.qkv, block.proj, block.norm2, block.fc1, block.fc2)
    return small_rows.EncoderBlockWeights.pack(*layers, heads=block.heads)


@pytest.mark.parametrize(
    ("rows", "k", "n"),
    [(8, 512, 1536), (3, 37, 50), (13, 7, 33), (1, 96, 3), (32, 64, 64)],
    ids=["paper-qkv", "tail-panel-odd-k", "row-tail", "one-row", "full-blocks"],
)
def test_linear_matches_a_float64_product(rows: int, k: int, n: int) -> None:
    torch.manual_seed(0)
    layer = nn.Linear(k, n)
    x, residual = torch.randn(rows, k), torch.randn(rows, n)
    weight = small_rows.PanelWeight.pack(layer)
    assert weight.panels.shape == (-(-n // 32), k, 32)
    ref = (x.double() @ layer.weight.double().T + layer.bias.double()).float()
    tol = {"atol": 2e-6 * k**0.5, "rtol": 1e-6}
    torch.testing.assert_close(small_rows.linear(x, weight), ref, **tol)
    torch.testing.assert_close(small_rows.linear(x, weight, residual), ref + residual, **tol)


def test_gelu_epilogue_is_the_erf_gelu_over_a_wide_range() -> None:
    """An identity layer exposes the epilogue: values from -12 to 12 (exp underflow and the erf tails included)."""
    n = 64
    layer = nn.Linear(n, n)
    with torch.no_grad():
        layer.weight.copy_(torch.eye(n))
        layer.bias.zero_()
    x = torch.linspace(-12.0, 12.0, 40 * n).view(40, n)
    got = small_rows.linear(x, small_rows.PanelWeight.pack(layer), gelu=True)
    torch.testing.assert_close(got, F.gelu(x.double()).float(), atol=3e-7, rtol=1e-6)


@pytest.mark.parametrize(
    ("dim", "heads", "tokens", "batch"),
    [(512, 8, 8, 1), (48, 4, 5, 3), (40, 2, 17, 1), (96, 3, 7, 2)],
    ids=["paper-size", "head-dim-12", "17-tokens", "head-dim-32"],
)
def test_encoder_block_equals_the_pytorch_block(dim: int, heads: int, tokens: int, batch: int) -> None:
    block = _randomised_block(dim, heads)
    x = torch.randn(batch * tokens, dim)
    with torch.no_grad():
        expected = block(x, tokens)
        reference = block.double()(x.double(), tokens).float()
    got = small_rows.encoder_block(x, tokens, _weights(block.float()))
    assert expected.abs().max() > 1.0
    torch.testing.assert_close(got, expected, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(got, reference, atol=2e-5, rtol=1e-5)


needs_amx = pytest.mark.skipif(not small_rows.bf16_available(), reason=f"native bf16: {small_rows.status()}")


@needs_amx
def test_bf16_weights_are_amx_tiles_of_the_rounded_weight() -> None:
    """Unpacking the tiles ``[group, k block, pair, column, member]`` gives back ``W`` in bf16, zero-padded."""
    layer = nn.Linear(45, 40).to(torch.bfloat16)  # 40 columns: two panels; 45 k values: two k blocks
    packed = small_rows.PanelWeight.pack(layer)
    assert packed.panels.shape == (4, 2, 16, 16, 2)
    unpacked = packed.panels.permute(0, 3, 1, 2, 4).reshape(64, 64)
    assert torch.equal(unpacked[:40, :45], layer.weight.detach())
    assert not unpacked[40:].any() and not unpacked[:, 45:].any()
    torch.testing.assert_close(packed.bias[:40], layer.bias.detach().float())


@needs_amx
@pytest.mark.parametrize(("dim", "heads", "tokens", "batch"), [(512, 8, 8, 1), (48, 4, 5, 3), (40, 2, 17, 2)])
def test_bf16_block_is_at_least_as_close_to_float32_as_the_eager_bf16_block(
    dim, heads, tokens, batch
) -> None:
    block = _randomised_block(dim, heads)
    x = torch.randn(batch * tokens, dim)
    with torch.no_grad():
        fp32 = block(x, tokens)
        block.to(torch.bfloat16)
        eager = block(x.bfloat16(), tokens).float()
    got = small_rows.encoder_block(x.bfloat16(), tokens, _weights(block))
    assert got.dtype == torch.bfloat16
    scale = fp32.abs().max()
    native_error, eager_error = (got.float() - fp32).abs().max() / scale, (eager - fp32).abs().max() / scale
    assert native_error < 1e-2 and native_error <= 1.1 * eager_error


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_results_do_not_depend_on_the_thread_count(dtype: torch.dtype) -> None:
    """Threads split a product's column panels and the norms and attention by samples (40 samples here, enough to
    split); each output is the same arithmetic, so results are identical."""
    if dtype == torch.bfloat16 and not small_rows.bf16_available():
        pytest.skip(f"native bf16: {small_rows.status()}")
    block = _randomised_block(128, 4).to(dtype)
    weights, x = _weights(block), torch.randn(40 * 8, 128).to(dtype)
    threads = torch.get_num_threads()
    try:
        outs = []
        for count in (1, 2, 3):
            torch.set_num_threads(count)
            outs.append(small_rows.encoder_block(x, 8, weights))
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(outs[0], outs[1]) and torch.equal(outs[0], outs[2])


def _child_runs_the_block(weights, x, expected) -> None:
    torch.set_num_threads(1)  # as DataLoader workers do; OpenMP teams of the parent do not exist in a child
    os._exit(0 if torch.equal(small_rows.encoder_block(x, 8, weights), expected) else 3)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_one_thread_child_runs_the_block_after_the_parent_used_threads() -> None:
    block = _randomised_block(64, 4)
    weights, x = _weights(block), torch.randn(16, 64)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        expected = small_rows.encoder_block(x, 8, weights)
    finally:
        torch.set_num_threads(threads)
    child = multiprocessing.get_context("fork").Process(
        target=_child_runs_the_block, args=(weights, x, expected)
    )
    child.start()
    child.join(60)
    if child.exitcode is None:
        child.kill()
    assert child.exitcode == 0


def test_bad_inputs_name_the_shapes() -> None:
    weights = _weights(_randomised_block(32, 4))
    with pytest.raises(ValueError, match="not whole samples of 8 tokens"):
        small_rows.encoder_block(torch.randn(12, 32), 8, weights)
    with pytest.raises(ValueError, match=r"rows \[R, 32\], got \(8, 16\)"):
        small_rows.encoder_block(torch.randn(8, 16), 8, weights)
    with pytest.raises(ValueError, match=r"torch\.float64"):
        small_rows.encoder_block(torch.randn(8, 32, dtype=torch.float64), 8, weights)
    with pytest.raises(ValueError, match="qkv"):
        block = _randomised_block(32, 4)
        small_rows.EncoderBlockWeights.pack(
            block.norm1, block.fc1, block.proj, block.norm2, block.fc1, block.fc2, 4
        )
    with pytest.raises(ValueError, match="residual or GELU"):
        small_rows.linear(torch.randn(2, 32), weights.proj, torch.randn(2, 32), gelu=True)


def test_use_for_follows_the_measured_crossovers() -> None:
    """float32 up to FLOAT32_MAX_ROWS rows; bf16 at any row count where AMX runs; never inside ``disabled()``."""
    cap = small_rows.FLOAT32_MAX_ROWS
    assert small_rows.use_for(torch.zeros(cap, 512))
    assert not small_rows.use_for(torch.zeros(cap + 1, 512))
    bf16 = torch.zeros(4096, 512, dtype=torch.bfloat16)
    assert small_rows.use_for(bf16) == small_rows.bf16_available()
    assert not small_rows.use_for(torch.zeros(8, 512, dtype=torch.float64))
    # float32 rows through bf16 weights, not bf16 rows through float32 weights
    assert small_rows.use_for(torch.zeros(4096, 512), torch.bfloat16) == small_rows.bf16_available()
    assert not small_rows.use_for(bf16[:8], torch.float32)
    with small_rows.disabled():
        assert not small_rows.use_for(torch.zeros(8, 512)) and not small_rows.use_for(bf16)
    assert small_rows.use_for(torch.zeros(8, 512))


needs_attention = pytest.mark.skipif(
    not small_rows.attention_available(), reason=f"native bf16 attention: {small_rows.status()}"
)


@needs_attention
@pytest.mark.parametrize(
    ("dim", "heads", "tokens", "batch"), [(512, 8, 8, 64), (36, 3, 5, 3), (40, 2, 17, 2)]
)
def test_bf16_attention_is_closer_to_float64_than_pytorchs_bf16_sdpa(dim, heads, tokens, batch) -> None:
    """Per sample and head, softmax(q k^T / sqrt(d_h)) v, computed in float32 from the bf16 rows and rounded once."""
    torch.manual_seed(0)
    qkv = (torch.randn(batch * tokens, 3 * dim) * 2).bfloat16()

    def sdpa(rows: torch.Tensor) -> torch.Tensor:
        q, k, v = rows.view(batch, tokens, 3, heads, dim // heads).permute(2, 0, 3, 1, 4)
        return F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(batch * tokens, dim)

    exact = sdpa(qkv.double())
    got = small_rows.attention(qkv, tokens, heads)
    assert got.dtype == torch.bfloat16 and got.shape == (batch * tokens, dim)
    native_error = (got.double() - exact).abs().max()
    assert native_error <= (sdpa(qkv).double() - exact).abs().max()
    # one rounding to bf16 of the float32 result: within half a bf16 ulp (2^-8 relative) plus float32 noise
    assert ((got.double() - exact).abs() <= exact.abs() * 2.0**-8 + 1e-6).all()


@needs_attention
def test_bf16_attention_rejects_rows_that_are_not_whole_samples_and_heads() -> None:
    with pytest.raises(ValueError, match=r"rows \[B \* 8, 3 d\]"):
        small_rows.attention(torch.zeros(12, 96, dtype=torch.bfloat16), 8, 4)
    with pytest.raises(ValueError, match=r"d % 5 == 0"):
        small_rows.attention(torch.zeros(8, 96, dtype=torch.bfloat16), 8, 5)
    with pytest.raises(ValueError, match=r"torch\.float32"):
        small_rows.attention(torch.zeros(8, 96), 8, 4)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_the_reused_scratch_leaves_no_trace_between_blocks_and_threads(dtype: torch.dtype) -> None:
    """Each calling thread keeps its scratch across calls (and drops it when it exits): a block of other widths and
    row counts in between, or another thread, gives the same result as the first call."""
    import threading

    if dtype == torch.bfloat16 and not small_rows.bf16_available():
        pytest.skip(f"native bf16: {small_rows.status()}")
    first, other = _randomised_block(40, 2).to(dtype), _randomised_block(48, 4, seed=1).to(dtype)
    x, y = torch.randn(34, 40).to(dtype), torch.randn(45, 48).to(dtype)
    expected = small_rows.encoder_block(x, 17, _weights(first))
    small_rows.encoder_block(y, 5, _weights(other))
    assert torch.equal(small_rows.encoder_block(x, 17, _weights(first)), expected)
    seen = []
    for _ in range(3):  # each thread builds and drops its own scratch
        worker = threading.Thread(
            target=lambda: seen.append(small_rows.encoder_block(x, 17, _weights(first)))
        )
        worker.start()
        worker.join()
    assert len(seen) == 3 and all(torch.equal(out, expected) for out in seen)


@pytest.mark.skipif(not small_rows.bf16_available(), reason=f"native bf16: {small_rows.status()}")
def test_bf16_block_over_many_rows_equals_it_sample_by_sample() -> None:
    """Beyond 512 rows the bf16 block runs in chunks of whole samples, and products with more than 512 k values
    accumulate in chunks of k: neither changes a value. 206 samples of 5 tokens (1030 rows, three chunks), MLP
    width 640 (FC2's k in chunks of 512 and 128)."""
    block = _randomised_block(160, 4).to(torch.bfloat16)
    weights, x = _weights(block), torch.randn(206 * 5, 160).bfloat16()
    whole = small_rows.encoder_block(x, 5, weights)
    parts = torch.cat([small_rows.encoder_block(part, 5, weights) for part in x.split(35 * 5)])
    assert torch.equal(whole, parts)
    with torch.no_grad():
        fp32 = block.float()(x.float(), 5)
    assert (whole.float() - fp32).abs().max() < 2e-2 * fp32.abs().max()


@pytest.mark.parametrize("count", [1, 2, 3])
def test_a_float32_stack_equals_its_blocks_one_after_another(count: int) -> None:
    """One native call for several blocks (ping-ponging between two buffers) is the blocks' calls in turn."""
    blocks = [_randomised_block(48, 4, seed=i) for i in range(count)]
    weights = [_weights(block) for block in blocks]
    x = torch.randn(6 * 5, 48)
    expected = x
    for w in weights:
        expected = small_rows.encoder_block(expected, 5, w)
    assert torch.equal(small_rows.encoder_stack(x, 5, small_rows.EncoderStack(tuple(weights))), expected)


@pytest.mark.skipif(not small_rows.bf16_available(), reason=f"native bf16: {small_rows.status()}")
def test_a_bf16_stack_keeps_the_residual_stream_in_float32_between_blocks() -> None:
    """One block: the same as encoder_block. Three: closer to float32 than three bf16 calls, which round the
    stream to bf16 after each block."""
    blocks = [_randomised_block(64, 4, seed=i) for i in range(3)]
    x = torch.randn(10 * 8, 64)
    with torch.no_grad():
        fp32 = x
        for block in blocks:
            fp32 = block(fp32, 8)
    weights = [_weights(block.to(torch.bfloat16)) for block in blocks]
    one = small_rows.encoder_stack(x.bfloat16(), 8, small_rows.EncoderStack(tuple(weights[:1])))
    assert torch.equal(one, small_rows.encoder_block(x.bfloat16(), 8, weights[0]))
    stacked = small_rows.encoder_stack(x.bfloat16(), 8, small_rows.EncoderStack(tuple(weights)))
    chained = x.bfloat16()
    for w in weights:
        chained = small_rows.encoder_block(chained, 8, w)
    stack_error = (stacked.float() - fp32).abs().max()
    assert 0 < stack_error < (chained.float() - fp32).abs().max()


@pytest.mark.skipif(not small_rows.bf16_available(), reason=f"native bf16: {small_rows.status()}")
def test_float32_rows_through_a_bf16_stack_are_its_stream_unrounded() -> None:
    """float32 rows in, float32 rows out: from bf16-exact rows the stack's float32 stream itself, which the bf16
    entry rounds once at the end; more rows than one 512-row chunk, so every chunk is copied in and out."""
    blocks = [_randomised_block(64, 4, seed=i) for i in range(2)]
    stack = small_rows.EncoderStack(tuple(_weights(block.to(torch.bfloat16)) for block in blocks))
    x = torch.randn(70 * 8, 64).bfloat16()
    rows = small_rows.encoder_stack(x.float(), 8, stack)
    assert rows.dtype == torch.float32 and rows.shape == x.shape
    assert torch.equal(rows.bfloat16(), small_rows.encoder_stack(x, 8, stack))
    assert not torch.equal(rows, rows.bfloat16().float())  # not rounded on the way out
    with pytest.raises(ValueError, match="rows"):
        small_rows.encoder_stack(x.double(), 8, stack)


def test_a_stack_of_blocks_of_other_widths_is_refused() -> None:
    with pytest.raises(
        ValueError, match=r"block 1 is torch\.float32 of width 32 and MLP width 128; block 0 is"
    ):
        small_rows.EncoderStack((_weights(_randomised_block(48, 4)), _weights(_randomised_block(32, 4))))
    with pytest.raises(ValueError, match="at least one block"):
        small_rows.EncoderStack(())


@pytest.mark.parametrize(("eps1", "eps2"), [(1e-5, 0.25), (0.25, 1e-5)], ids=["eps2-large", "eps1-large"])
def test_each_layer_norm_uses_its_own_eps_where_eps_matters(eps1: float, eps2: float) -> None:
    """Rows of variance ~1e-6 (below LN1's eps of 1e-5, so dropping eps scales them ~3x) and norms of different
    eps: the native block must add each norm's own eps to the variance, as PyTorch does (float64 reference)."""
    block = _randomised_block(48, 4)
    block.norm1.eps, block.norm2.eps = eps1, eps2
    x = torch.randn(3 * 5, 48) * 1e-3
    with torch.no_grad():
        reference = block.double()(x.double(), 5).float()
    weights = _weights(block.float())
    assert (weights.eps1, weights.eps2) == (eps1, eps2)
    got = small_rows.encoder_block(x, 5, weights)
    torch.testing.assert_close(got, reference, atol=2e-5, rtol=1e-5)


@pytest.mark.parametrize(
    "norm",
    [
        nn.LayerNorm(40),
        nn.LayerNorm(40, bias=False),
        nn.LayerNorm(40, elementwise_affine=False),
    ],
    ids=["affine", "scale-only", "no-affine"],
)
def test_packing_folds_every_kind_of_layer_norm_affine(norm: nn.LayerNorm) -> None:
    """``PanelWeight.pack(linear, norm)`` multiplies normalised rows as ``linear(norm(x))``: with gamma and beta,
    gamma alone (``bias=False``) or neither."""
    torch.manual_seed(1)
    layer = nn.Linear(40, 37)
    with torch.no_grad():
        if norm.weight is not None:
            norm.weight.normal_(1.0, 0.5)
        if norm.bias is not None:
            norm.bias.normal_(0.0, 0.5)
    x = torch.randn(6, 40) * 2 + 0.5
    with torch.no_grad():
        reference = layer.double()(norm.double()(x.double())).float()
    packed = small_rows.PanelWeight.pack(layer.float(), norm.float())
    normalised = F.layer_norm(x, (40,), eps=norm.eps)  # the centring and scaling the kernels do themselves
    torch.testing.assert_close(small_rows.linear(normalised, packed), reference, atol=2e-5, rtol=1e-5)


def test_a_residual_of_other_rows_is_refused() -> None:
    """A residual with fewer rows than ``x`` would be read past its end by the kernel: it is an error."""
    packed = small_rows.PanelWeight.pack(nn.Linear(16, 24))
    with pytest.raises(ValueError, match="residual rows 2 != x rows 5"):
        small_rows.linear(torch.randn(5, 16), packed, torch.randn(2, 24))
