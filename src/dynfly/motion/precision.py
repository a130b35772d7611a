"""Keeping the motion math in float32 inside mixed-precision regions.

Under ``torch.autocast`` (Lightning's ``bf16-mixed``) a matmul runs in bf16: a B-spline decode of control points
a few metres in size then rounds positions by centimetres, and finite differences of those positions lose most
of their digits. :func:`float32_under_autocast` runs the motion math with autocast disabled on inputs cast to (at
least) float32 whenever autocast is enabled for the inputs' device. Outside autocast it calls the function
unchanged (no cast, no context), so the plain path stays bit-identical and traced / exported programs see the
same ops; pure-bf16 inputs outside autocast (``bf16-true``) keep their dtype.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import TypeVar

import torch
from torch import Tensor

F = TypeVar("F", bound=Callable)


def autocast_enabled(device: torch.device | str) -> bool:
    """Whether autocast is enabled for ``device``'s type (False for device types autocast does not know)."""
    device_type = torch.device(device).type
    return torch.amp.is_autocast_available(device_type) and torch.is_autocast_enabled(device_type)


def autocast_off(device: torch.device | str) -> contextlib.AbstractContextManager:
    """Autocast disabled for ``device``'s type where it is enabled; a no-op context (nothing entered) elsewhere."""
    if autocast_enabled(device):
        return torch.autocast(device_type=torch.device(device).type, enabled=False)
    return contextlib.nullcontext()


def at_least_float32(t: Tensor) -> Tensor:
    """``t`` cast to float32 where its dtype is narrower (bf16, fp16); float32 / float64 unchanged."""
    return t.to(torch.promote_types(t.dtype, torch.float32)) if t.is_floating_point() else t


def float32_under_autocast(fn: F) -> F:
    """Decorate ``fn`` so that, where autocast is enabled for the device of its first tensor argument, it runs
    with autocast disabled and its floating tensor arguments (positional and keyword) cast to at least float32."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        device = next((a.device for a in (*args, *kwargs.values()) if isinstance(a, Tensor)), None)
        if device is None or not autocast_enabled(device):
            return fn(*args, **kwargs)
        args = tuple(at_least_float32(a) if isinstance(a, Tensor) else a for a in args)
        kwargs = {k: at_least_float32(v) if isinstance(v, Tensor) else v for k, v in kwargs.items()}
        with torch.autocast(device_type=device.type, enabled=False):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
