"""The float32 guard of the motion math with tensors passed by keyword."""

from __future__ import annotations

import torch

from dynfly.motion.precision import float32_under_autocast


@float32_under_autocast
def _keyword_product(*, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a @ b


@float32_under_autocast
def _dtypes(x: torch.Tensor, *, y: torch.Tensor) -> tuple[torch.dtype, torch.dtype, bool]:
    return x.dtype, y.dtype, torch.is_autocast_enabled("cpu")


def test_tensors_passed_only_by_keyword_run_in_float32_without_autocast() -> None:
    """Under autocast the device is found among keyword tensors too, and keyword tensors are cast to float32
    like positional ones: the product is the float32 product, not autocast's bf16 one."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(4, 5, generator=gen) * 3
    b = torch.randn(5, 3, generator=gen).bfloat16()
    expected = a @ b.float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = _keyword_product(a=a, b=b)
        dtypes = _dtypes(torch.zeros(2, dtype=torch.bfloat16), y=torch.zeros(2, dtype=torch.float16))
    assert out.dtype == torch.float32 and torch.equal(out, expected)
    assert dtypes == (torch.float32, torch.float32, False)
    # outside autocast nothing is cast
    assert _dtypes(torch.zeros(2, dtype=torch.bfloat16), y=torch.zeros(2, dtype=torch.float16))[:2] == (
        torch.bfloat16,
        torch.float16,
    )
