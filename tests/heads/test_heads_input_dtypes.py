"""Every built-in head takes float64 / integer intents as float32, and bf16 / fp16 intents outside autocast (the MLP
and B-spline heads raised torch's dtype error where the Spline-DiT cast), and names a non-tensor intent."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfly.build import build_head
from dynfly.types import Intent
from helpers import composed


def _built(head: str, tmp_path) -> torch.nn.Module:
    """The head of ``head={head}`` with every weight moved off its initial value (the Spline-DiT's zero output
    layer would make its plans ``decode(noise)`` whatever the context)."""
    with composed([f"head={head}", "debug=fast"], output_dir=tmp_path) as cfg:
        model = build_head(cfg).eval()
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=gen))
    return model


@pytest.mark.parametrize("head", ["mlp", "bspline", "spline_dit"])
def test_a_float64_intent_plans_as_its_float32_copy(head: str, tmp_path) -> None:
    model = _built(head, tmp_path)
    g = torch.Generator().manual_seed(0)
    context, target = torch.randn(3, model.context_dim, generator=g), torch.randn(3, 3, generator=g)
    noise = torch.randn(3, model.n_ctrl, 3, generator=g) if head == "spline_dit" else None
    with torch.no_grad():
        single = model.generate(Intent(context, target), noise=noise)
        double = model.generate(Intent(context.double(), target.double()), noise=noise)
        other = model.generate(Intent(context + 1.0, target), noise=noise)
    assert double.dtype == torch.float32
    torch.testing.assert_close(double, single)
    assert not torch.allclose(other, single, atol=1e-4)  # the plan reads the context


@pytest.mark.parametrize("low", [torch.bfloat16, torch.float16])
@pytest.mark.parametrize("head", ["mlp", "bspline", "spline_dit"])
def test_a_half_precision_intent_outside_autocast_plans_and_trains_as_its_float32_copy(
    head: str, low: torch.dtype, tmp_path
) -> None:
    model = _built(head, tmp_path)
    g = torch.Generator().manual_seed(0)
    context = torch.randn(3, model.context_dim, generator=g).to(low)
    target = torch.randn(3, 3, generator=g).to(low)
    expert = torch.randn(3, model.horizon, 3, generator=g)
    noise = torch.randn(3, model.n_ctrl, 3, generator=g) if head == "spline_dit" else None
    upcast = Intent(context.float(), target.float())
    with torch.no_grad():
        planned = model.generate(Intent(context, target), noise=noise)
        torch.testing.assert_close(planned, model.generate(upcast, noise=noise), rtol=0, atol=0)
    assert planned.dtype == torch.float32
    torch.manual_seed(1)  # the Spline-DiT's loss draws its flow time and noise
    loss = model.loss(Intent(context, target), expert)["loss"]
    torch.manual_seed(1)
    torch.testing.assert_close(loss, model.loss(upcast, expert)["loss"], rtol=0, atol=0)
    loss.backward()
    assert all(p.grad is None or torch.isfinite(p.grad).all() for p in model.parameters())


@pytest.mark.parametrize("head", ["mlp", "bspline"])
def test_a_head_with_bf16_weights_takes_a_float32_intent(head: str, tmp_path) -> None:
    """Lightning's ``bf16-true`` precision casts the weights, not the inputs."""
    with composed([f"head={head}", "debug=fast"], output_dir=tmp_path) as cfg:
        model = build_head(cfg).eval().to(torch.bfloat16)
    assert model.weight_dtype == torch.bfloat16
    context, target = torch.randn(3, model.context_dim), torch.randn(3, 3)
    with torch.no_grad():
        planned = model.generate(Intent(context, target))
        expected = model.generate(Intent(context.bfloat16(), target.bfloat16()))
    assert planned.dtype == torch.bfloat16
    torch.testing.assert_close(planned, expected, rtol=0, atol=0)


def test_a_numpy_intent_is_named() -> None:
    from dynfly.heads.base import head_inputs

    with pytest.raises(ValueError, match=r"head: intent\.context must be a torch\.Tensor, got ndarray"):
        head_inputs(Intent(np.zeros((2, 8)), torch.zeros(2, 3)), 8)  # type: ignore[arg-type]
