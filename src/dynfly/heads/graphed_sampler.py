"""A whole sampler captured in one CUDA graph: static input buffers in, one replay, a static output out.

The captured function must have static shapes and no host synchronisation (no ``.item()``, no data-dependent
Python branching, no host-to-device copies): every kernel launch of a multi-step sample then costs one replay.
The parameters it reads are captured by address, so in-place weight updates are seen by later replays; a
module moved or rebuilt needs a new capture.

Warm-up, capture and replay run with autocast disabled: a capture inside an autocast region (Lightning's
``bf16-mixed`` validation) would record reads of autocast's cached weight casts, which are freed when the region
ends, so later replays would read freed memory. The captured function's own dtypes alone set its precision.
The static input buffers are ordinary tensors even when the capture runs under ``torch.inference_mode()``, so
later calls can refill them in any grad mode.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import torch
from torch import Tensor

from dynfly.errors import ConfigError
from dynfly.motion.precision import autocast_off


def static_buffers(example_inputs: tuple[Tensor, ...]) -> tuple[Tensor, ...]:
    """Detached copies of ``example_inputs``, created outside inference mode: an inference tensor (what a copy made
    under ``torch.inference_mode()`` would be) refuses the in-place refill of a later call outside that mode."""
    with torch.inference_mode(False):
        return tuple(t.detach().clone() for t in example_inputs)


def without_autocast(device_type: str) -> contextlib.AbstractContextManager:
    """The context warm-up, capture and replay run in: autocast disabled for ``device_type`` (and no autograd)."""
    stack = contextlib.ExitStack()
    stack.enter_context(autocast_off(device_type))
    stack.enter_context(torch.no_grad())
    return stack


def _require_cuda(example_inputs: tuple[Tensor, ...]) -> None:
    if not torch.cuda.is_available():
        raise ConfigError("head.cuda_graph=true needs CUDA; no CUDA device is available")
    if not all(t.is_cuda for t in example_inputs):
        raise ValueError("GraphedSampler: every input must live on a CUDA device")


class GraphedSampler:
    """Capture ``fn(*inputs) -> Tensor`` once on CUDA and replay it for new inputs of the same shapes and dtypes.

    ``example_inputs`` fix the shapes; they are copied into static buffers (the caller's tensors stay free).
    ``warmup`` eager calls on a side stream come first, as CUDA graph capture requires.
    """

    def __init__(
        self, fn: Callable[..., Tensor], example_inputs: tuple[Tensor, ...], warmup: int = 3
    ) -> None:
        _require_cuda(example_inputs)
        self.device_type = example_inputs[0].device.type
        self.static_inputs = static_buffers(example_inputs)
        side = torch.cuda.Stream()
        side.wait_stream(torch.cuda.current_stream())
        with without_autocast(self.device_type), torch.cuda.stream(side):
            for _ in range(warmup):
                fn(*self.static_inputs)
        torch.cuda.current_stream().wait_stream(side)
        self.graph = torch.cuda.CUDAGraph()
        with without_autocast(self.device_type), torch.cuda.graph(self.graph):
            self.static_output = fn(*self.static_inputs)

    def __call__(self, *inputs: Tensor) -> Tensor:
        """Copy ``inputs`` into the static buffers, replay, and return a copy of the output."""
        if len(inputs) != len(self.static_inputs):
            raise ValueError(f"GraphedSampler: expected {len(self.static_inputs)} inputs, got {len(inputs)}")
        for buf, new in zip(self.static_inputs, inputs):
            if new.shape != buf.shape:
                raise ValueError(
                    f"GraphedSampler: input shape {tuple(new.shape)} != captured {tuple(buf.shape)}"
                )
        with without_autocast(self.device_type):
            for buf, new in zip(self.static_inputs, inputs):
                buf.copy_(new)
            self.graph.replay()
            return self.static_output.clone()
