"""The float32 guard of the motion math: active only inside autocast, transparent elsewhere."""

from __future__ import annotations

import torch

from dynfly.motion.precision import (
    at_least_float32,
    autocast_enabled,
    autocast_off,
    float32_under_autocast,
)


@float32_under_autocast
def _product(a: torch.Tensor, b: torch.Tensor, *, scale: torch.Tensor | None = None) -> torch.Tensor:
    out = a @ b
    return out if scale is None else out * scale


def test_outside_autocast_the_call_is_unchanged() -> None:
    a, b = torch.randn(3, 4, dtype=torch.bfloat16), torch.randn(4, 2, dtype=torch.bfloat16)
    assert _product(a, b).dtype == torch.bfloat16
    assert _product(a.double(), b.double()).dtype == torch.float64
    assert not autocast_enabled("cpu")


def test_inside_autocast_it_runs_in_float32_without_autocast() -> None:
    a, b, scale = torch.randn(3, 4), torch.randn(4, 2, dtype=torch.bfloat16), torch.tensor(2.0).bfloat16()
    expected = (a @ b.float()) * scale.float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert autocast_enabled("cpu") and not autocast_enabled("cuda")
        out = _product(a, b, scale=scale)
        assert torch.is_autocast_enabled("cpu")  # restored afterwards
        with autocast_off("cpu"):
            assert not torch.is_autocast_enabled("cpu")
    assert out.dtype == torch.float32 and torch.equal(out, expected)


def test_helpers_leave_wide_and_integer_dtypes_and_unknown_devices_alone() -> None:
    assert at_least_float32(torch.zeros(2, dtype=torch.float16)).dtype == torch.float32
    assert at_least_float32(torch.zeros(2, dtype=torch.float64)).dtype == torch.float64
    assert at_least_float32(torch.zeros(2, dtype=torch.int64)).dtype == torch.int64
    assert not autocast_enabled("meta")
    with autocast_off("meta"):
        pass
