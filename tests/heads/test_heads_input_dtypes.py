"""Every built-in head takes float64 / integer intents as float32 (the MLP and B-spline heads raised torch's dtype
error where the Spline-DiT cast), and names a non-tensor intent."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfly.build import build_head
from dynfly.types import Intent
from helpers import composed


@pytest.mark.parametrize("head", ["mlp", "bspline", "spline_dit"])
def test_a_float64_intent_plans_as_its_float32_copy(head: str, tmp_path) -> None:
    with composed([f"head={head}", "debug=fast"], output_dir=tmp_path) as cfg:
        model = build_head(cfg).eval()
    g = torch.Generator().manual_seed(0)
    context, target = torch.randn(3, model.context_dim, generator=g), torch.randn(3, 3, generator=g)
    noise = torch.randn(3, model.n_ctrl, 3, generator=g) if head == "spline_dit" else None
    with torch.no_grad():
        single = model.generate(Intent(context, target), noise=noise)
        double = model.generate(Intent(context.double(), target.double()), noise=noise)
    assert double.dtype == torch.float32
    torch.testing.assert_close(double, single)


def test_a_numpy_intent_is_named() -> None:
    from dynfly.heads.base import head_inputs

    with pytest.raises(ValueError, match=r"head: intent\.context must be a torch\.Tensor, got ndarray"):
        head_inputs(Intent(np.zeros((2, 8)), torch.zeros(2, 3)), 8)  # type: ignore[arg-type]
