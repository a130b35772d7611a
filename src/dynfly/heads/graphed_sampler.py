"""A whole sampler captured in one CUDA graph: static input buffers in, one replay, a static output out.

The captured function must have static shapes and no host synchronisation (no ``.item()``, no data-dependent
Python branching, no host-to-device copies): every kernel launch of a multi-step sample then costs one replay.
The parameters it reads are captured by address, so in-place weight updates are seen by later replays; a
module moved or rebuilt needs a new capture.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor


class GraphedSampler:
    """Capture ``fn(*inputs) -> Tensor`` once on CUDA and replay it for new inputs of the same shapes and dtypes.

    ``example_inputs`` fix the shapes; they are copied into static buffers (the caller's tensors stay free).
    ``warmup`` eager calls on a side stream come first, as CUDA graph capture requires.
    """

    def __init__(
        self, fn: Callable[..., Tensor], example_inputs: tuple[Tensor, ...], warmup: int = 3
    ) -> None:
        if not torch.cuda.is_available():
            raise RuntimeError("head.cuda_graph=true needs CUDA; no CUDA device is available")
        if not all(t.is_cuda for t in example_inputs):
            raise ValueError("GraphedSampler: every input must live on a CUDA device")
        self.static_inputs = tuple(t.detach().clone() for t in example_inputs)
        side = torch.cuda.Stream()
        side.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(side), torch.no_grad():
            for _ in range(warmup):
                fn(*self.static_inputs)
        torch.cuda.current_stream().wait_stream(side)
        self.graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(self.graph), torch.no_grad():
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
            buf.copy_(new)
        self.graph.replay()
        return self.static_output.clone()
