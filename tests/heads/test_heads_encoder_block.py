"""The pre-norm encoder block: same math as ``nn.TransformerEncoderLayer``, legacy state dicts, packed CPU path."""

from __future__ import annotations

import contextlib
import copy
import math

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY
from torch import nn

from dynfly.heads import SplineDiTHead
from dynfly.heads.layers import PreNormEncoderBlock, onednn_linear_available
from dynfly.native import small_rows

D, HEADS, TOKENS, BATCH = 32, 4, 8, 3
needs_onednn = pytest.mark.skipif(not onednn_linear_available(), reason="needs oneDNN (MKL-DNN) CPU kernels")


def _torch_layer(seed: int = 0) -> nn.TransformerEncoderLayer:
    torch.manual_seed(seed)
    layer = nn.TransformerEncoderLayer(
        D, HEADS, 4 * D, dropout=0.0, activation="gelu", batch_first=True, norm_first=True
    )
    with torch.no_grad():  # non-trivial norms and biases too
        for p in layer.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    return layer.eval()


def test_block_matches_torch_encoder_layer_after_loading_its_state_dict() -> None:
    layer = _torch_layer()
    block = PreNormEncoderBlock(D, HEADS)
    block.load_state_dict(layer.state_dict())
    x = torch.randn(BATCH, TOKENS, D)
    expected = layer(x)
    got = block(x.reshape(BATCH * TOKENS, D), TOKENS).view(BATCH, TOKENS, D)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)
    block.train()  # the training path (dropout 0) is the same function
    torch.testing.assert_close(block(x.reshape(-1, D), TOKENS).view_as(x), expected, atol=1e-5, rtol=1e-5)


def test_legacy_transformer_encoder_checkpoint_loads_into_the_head() -> None:
    """A state dict of the earlier ``net.encoder.layers.i.*`` layout loads strictly and keeps every weight."""
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)
    legacy = {}
    for key, value in head.state_dict().items():
        legacy[key] = value.clone()
    layers = [_torch_layer(seed) for seed in range(TINY["depth"])]
    for key in [k for k in legacy if k.startswith("net.blocks.")]:
        del legacy[key]
    for i, layer in enumerate(layers):
        for name, value in layer.state_dict().items():
            legacy[f"net.encoder.layers.{i}.{name}"] = value
    head.load_state_dict(legacy)  # strict
    torch.testing.assert_close(head.net.blocks[1].qkv.weight, layers[1].self_attn.in_proj_weight)
    torch.testing.assert_close(head.net.blocks[0].fc2.bias, layers[0].linear2.bias)
    torch.testing.assert_close(head.net.blocks[1].norm2.weight, layers[1].norm2.weight)


@needs_onednn
@pytest.mark.parametrize("native", [False, True], ids=["onednn", "native"])
@pytest.mark.parametrize("dtype, atol", [(torch.float32, 1e-5), (torch.bfloat16, 0.1)])
def test_packed_block_equals_the_plain_block(dtype: torch.dtype, atol: float, native: bool) -> None:
    """Packed, the block runs oneDNN's products or, where it fits and compiled, the fused native block."""
    block = PreNormEncoderBlock(D, HEADS).to(dtype)
    block.load_state_dict(_torch_layer().to(dtype).state_dict())
    block.eval()
    x = torch.randn(BATCH * TOKENS, D).to(dtype)
    if native and not small_rows.use_for(x):
        pytest.skip(f"the native block does not run here ({small_rows.status()})")
    with torch.no_grad(), contextlib.nullcontext() if native else small_rows.disabled():
        plain = block(x, TOKENS)
        block.pack(rows_hint=TOKENS)
        packed = block(x, TOKENS)
        assert (block._native is not None) is native
        assert block.train()(x, TOKENS).dtype == dtype and block.eval() is block  # training ignores the packs
    assert plain.abs().max() > 0.5
    torch.testing.assert_close(packed.float(), plain.float(), atol=atol, rtol=0)


@needs_onednn
@pytest.mark.skipif(not small_rows.attention_available(), reason=f"native attention: {small_rows.status()}")
def test_large_bf16_batches_run_onednn_products_around_the_native_attention(monkeypatch) -> None:
    """Without AMX (AVX512-BF16 alone) a bf16 block multiplies on oneDNN and attends natively."""
    block = PreNormEncoderBlock(D, HEADS)
    block.load_state_dict(_torch_layer().state_dict())
    block = block.to(torch.bfloat16).eval()
    x = torch.randn(BATCH * TOKENS, D).bfloat16()
    calls = []
    attention = small_rows.attention
    monkeypatch.setattr(small_rows, "bf16_available", lambda: False)
    monkeypatch.setattr(small_rows, "attention", lambda *args: calls.append(args[1:]) or attention(*args))
    with torch.no_grad():
        plain = block(x, TOKENS)
        block.pack(rows_hint=TOKENS)
        packed = block(x, TOKENS)
        with small_rows.disabled():
            sdpa = block(x, TOKENS)
    assert calls == [(TOKENS, HEADS)] and block._native is None
    torch.testing.assert_close(packed.float(), plain.float(), atol=0.1, rtol=0)
    torch.testing.assert_close(packed.float(), sdpa.float(), atol=0.1, rtol=0)


@needs_onednn
def test_packs_are_dropped_by_copies_and_moves_and_skipped_while_tracing() -> None:
    block = PreNormEncoderBlock(D, HEADS).eval()
    block.pack(rows_hint=TOKENS)
    block(torch.randn(TOKENS, D), TOKENS)  # builds the native block's snapshot where it is used
    assert copy.deepcopy(block)._packed is None and copy.deepcopy(block)._native is None
    block.to(torch.float64)
    assert block._packed is None and block._native is None
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY).eval()
    assert head.inference_net().blocks[0]._packed is not None
    seen = []

    def probe(x: torch.Tensor) -> torch.Tensor:
        seen.append(head.inference_net() is head.net)  # while tracing: the plain fp32 network
        return x * 2

    torch.jit.trace(probe, (torch.randn(2, 3),), check_trace=False)
    assert seen == [True]


@needs_onednn
@pytest.mark.parametrize(
    ("in_dim", "out_dim", "dtype", "transposed", "atol"),
    [
        (128, 512, torch.float32, True, 1e-5),  # small float32: MKL addmm on the transposed weight
        (512, 2048, torch.float32, False, 1e-4),  # large float32: oneDNN's packed layout
        (128, 512, torch.bfloat16, False, 0.1),  # bf16: oneDNN (AMX where present)
    ],
)
def test_packed_linear_equals_the_layer_with_gelu_and_residual(
    in_dim, out_dim, dtype, transposed, atol
) -> None:
    import torch.nn.functional as F

    from dynfly.heads.layers import PackedLinear

    torch.manual_seed(0)
    layer = torch.nn.Linear(in_dim, out_dim).to(dtype)
    packed = PackedLinear(layer, rows_hint=8)
    assert packed.transposed is transposed
    x, residual = torch.randn(8, in_dim).to(dtype), torch.randn(8, out_dim).to(dtype)
    with torch.no_grad():
        plain = layer(x).float()
        torch.testing.assert_close(packed(x).float(), plain, atol=atol, rtol=0)
        torch.testing.assert_close(packed(x, "gelu").float(), F.gelu(plain), atol=atol, rtol=0)
        torch.testing.assert_close(
            packed.add(x, residual).float(), plain + residual.float(), atol=atol, rtol=0
        )


@pytest.mark.parametrize(("in_dim", "out_dim", "transposed"), [(16, 24, True), (512, 512, False)])
def test_packed_linear_of_a_layer_without_bias(in_dim: int, out_dim: int, transposed: bool) -> None:
    """The small layers' addmm read the bias before the first product made the zero one (a TypeError)."""
    from dynfly.heads.layers import PackedLinear

    torch.manual_seed(0)
    layer = torch.nn.Linear(in_dim, out_dim, bias=False)
    packed = PackedLinear(layer, rows_hint=4)
    assert packed.transposed is transposed
    x, residual = torch.randn(4, in_dim), torch.randn(4, out_dim)
    with torch.no_grad():
        torch.testing.assert_close(packed(x), layer(x), atol=1e-5, rtol=0)
        torch.testing.assert_close(packed.add(x, residual), layer(x) + residual, atol=1e-5, rtol=0)


def test_timestep_embedding_by_hand() -> None:
    """DiT's layout: cosines then sines of ``tau * scale * max_period^(-i / half)``, a zero column for odd widths."""
    from dynfly.heads.layers import timestep_embedding

    got = timestep_embedding(torch.tensor([0.0, 0.5]), 4, scale=1.0)  # frequencies 1 and 10000^(-1/2) = 0.01
    expected = [[1, 1, 0, 0], [math.cos(0.5), math.cos(0.005), math.sin(0.5), math.sin(0.005)]]
    torch.testing.assert_close(got, torch.tensor(expected), atol=1e-6, rtol=0)
    odd = timestep_embedding(torch.tensor([0.5]), 5)  # the default scale 1000: arguments 500 and 5
    torch.testing.assert_close(
        odd, torch.tensor([[math.cos(500), math.cos(5), math.sin(500), math.sin(5), 0.0]]), atol=1e-5, rtol=0
    )
