"""The CUDA graph sampler's precision and grad-mode handling, checked on the CPU.

A capture inside an autocast region would record autocast's cached weight casts (freed when the region ends); a
static buffer made under ``torch.inference_mode()`` would refuse the refill of a later plain ``no_grad`` call.
Without a GPU the CUDA calls are replaced by stand-ins that run the captured function eagerly, so what the class
does around them (buffers, autocast, grad mode) runs as on CUDA.
"""

from __future__ import annotations

import contextlib

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY

from dynfly.heads import SplineDiTHead, graphed_sampler
from dynfly.heads.graphed_sampler import GraphedSampler, static_buffers, without_autocast


class _FakeStream:
    def wait_stream(self, _other: object) -> None:
        pass


class _FakeGraph:
    """Replay records the autocast state it runs in (a real replay launches the captured kernels as they are)."""

    def __init__(self) -> None:
        self.replay_autocast: list[bool] = []

    def replay(self) -> None:
        self.replay_autocast.append(torch.is_autocast_enabled("cpu"))


@pytest.fixture
def fake_cuda(monkeypatch):
    """CPU stand-ins for the CUDA stream and graph calls :class:`GraphedSampler` makes."""
    monkeypatch.setattr(graphed_sampler, "_require_cuda", lambda _inputs: None)
    monkeypatch.setattr(torch.cuda, "Stream", _FakeStream)
    monkeypatch.setattr(torch.cuda, "current_stream", _FakeStream)
    monkeypatch.setattr(torch.cuda, "stream", lambda _s: contextlib.nullcontext())
    monkeypatch.setattr(torch.cuda, "CUDAGraph", _FakeGraph)
    monkeypatch.setattr(torch.cuda, "graph", lambda _g, **_kw: contextlib.nullcontext())


def test_a_copy_made_in_inference_mode_refuses_a_later_refill_a_static_buffer_does_not() -> None:
    with torch.inference_mode():
        example = torch.randn(4, 3)
        plain = example.detach().clone()
        (buf,) = static_buffers((example,))
    with torch.no_grad():
        with pytest.raises(RuntimeError, match="Inplace update to inference tensor outside InferenceMode"):
            plain.copy_(torch.ones(4, 3))
        assert not buf.is_inference()
        buf.copy_(torch.ones(4, 3))
    with torch.inference_mode():
        buf.copy_(torch.zeros(4, 3))
    assert torch.equal(buf, torch.zeros(4, 3))


def test_without_autocast_runs_the_network_in_its_own_dtype() -> None:
    layer = torch.nn.Linear(8, 8)
    x = torch.randn(2, 8)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert layer(x).dtype == torch.bfloat16
        with without_autocast("cpu"):
            out = layer(x)
            assert not torch.is_autocast_enabled("cpu") and not torch.is_grad_enabled()
        assert torch.is_autocast_enabled("cpu")
    assert out.dtype == torch.float32 and torch.equal(out, layer(x).detach())


def test_capture_under_autocast_and_inference_mode_then_replay_under_no_grad(fake_cuda) -> None:
    """Warm-up, capture and replay see autocast disabled; the buffers refill outside inference mode."""
    layer = torch.nn.Linear(6, 6)
    seen: list[bool] = []

    def fn(x: torch.Tensor) -> torch.Tensor:
        seen.append(torch.is_autocast_enabled("cpu"))
        return layer(x)

    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        example = torch.randn(3, 6)
        runner = GraphedSampler(fn, (example,), warmup=2)
        first = runner(example)
    assert seen == [False] * 3  # 2 warm-up calls + the capture
    assert runner.static_output.dtype == torch.float32 and first.dtype == torch.float32
    with torch.no_grad():
        assert torch.equal(first, layer(example))
    assert not any(b.is_inference() for b in runner.static_inputs)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        runner(torch.randn(3, 6))  # refills the buffers: an inference-tensor buffer would raise here
    assert runner.graph.replay_autocast == [False, False]


@pytest.mark.parametrize("inference_dtype", ["float32", "bfloat16"])
def test_the_head_captures_its_sampler_in_its_inference_dtype_under_autocast(
    inference_dtype: str, fake_cuda
) -> None:
    """:meth:`SplineDiTHead._graphed` (what ``generate`` replays on CUDA) captured inside a bf16 autocast region and
    inference mode gives exactly the control points of the plain fast sampler outside autocast."""
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype=inference_dtype, **TINY)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in head.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.15)
    head.eval()
    context, target = torch.randn(4, CONTEXT_DIM, generator=gen), torch.randn(4, 3, generator=gen)
    noise = torch.randn(4, head.n_ctrl, 3, generator=gen)
    with torch.no_grad():
        expected = head.sample_control_points(context, target, noise, 3)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        runner = head._graphed(context, target, noise, 3)
        captured = runner(context, target, noise)  # the stand-in replay leaves the capture's output
    assert captured.dtype == torch.float32 and torch.equal(captured, expected)
    with torch.no_grad():
        runner(context, target, noise)
