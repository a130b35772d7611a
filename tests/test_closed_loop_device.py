"""``eval.device``: where the closed loop runs the policy (auto / cpu / cuda / cuda:N), and the warning for a CUDA
graph asked for where the loop runs on the CPU."""

from __future__ import annotations

import logging

import pytest
import torch
from torch import nn

from dynfly.closed_loop import closed_loop_device, closed_loop_policy, module_policy
from dynfly.errors import ConfigError

NO_CUDA = not torch.cuda.is_available()


class _Head(nn.Module):
    def __init__(self, cuda_graph: bool) -> None:
        super().__init__()
        self.cuda_graph = cuda_graph
        self.scale = nn.Parameter(torch.ones(()))


class _Module(nn.Module):
    """The part of a MotionModule a policy uses: ``head`` and ``plan``."""

    def __init__(self, cuda_graph: bool = False) -> None:
        super().__init__()
        self.head = _Head(cuda_graph)

    def plan(self, batch, steps=None):
        return batch["x"].to(self.head.scale.device) * self.head.scale


def test_auto_and_cpu() -> None:
    assert closed_loop_device("auto") == closed_loop_device(None)
    assert closed_loop_device("auto").type == ("cpu" if NO_CUDA else "cuda")
    assert closed_loop_device("cpu") == torch.device("cpu")


@pytest.mark.parametrize("setting", ["gpu", "cuda0", "cuda:x", "tpu"])
def test_an_unknown_device_is_a_config_error(setting: str) -> None:
    with pytest.raises(
        ConfigError, match=rf"eval.device='{setting}': unknown; known: auto, cpu, cuda, cuda:N"
    ):
        closed_loop_device(setting)


@pytest.mark.skipif(not NO_CUDA, reason="this machine has CUDA")
@pytest.mark.parametrize("setting", ["cuda", "cuda:0"])
def test_cuda_without_cuda_is_a_config_error(setting: str) -> None:
    with pytest.raises(ConfigError, match=rf"eval.device='{setting}': CUDA is not available on this machine"):
        closed_loop_device(setting)


@pytest.mark.skipif(NO_CUDA, reason="needs CUDA")
def test_cuda_past_the_last_gpu_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="CUDA device"):
        closed_loop_device(f"cuda:{torch.cuda.device_count()}")


def test_the_policy_runs_where_it_is_told_and_returns_cpu_waypoints() -> None:
    module = _Module()
    device = closed_loop_device("auto")
    policy = module_policy(module, device=device)
    assert module.head.scale.device.type == device.type
    out = policy({"x": torch.ones(2, 7, 3)})
    assert out.device.type == "cpu" and out.shape == (2, 7, 3)
    assert module_policy(_Module())({"x": torch.ones(1, 7, 3)}).device.type == "cpu"  # no device: stays put


def test_a_cuda_graph_on_the_cpu_is_warned_about(caplog: pytest.LogCaptureFixture) -> None:
    cfg = {"steps": None}
    with caplog.at_level(logging.WARNING, logger="dynfly.closed_loop"):
        _, warnings = closed_loop_policy(_Module(cuda_graph=True), cfg, torch.device("cpu"))
    assert len(warnings) == 1 and warnings[0].startswith("inference.cuda_graph=true has no effect")
    assert "runs on the cpu" in warnings[0] and warnings[0] in caplog.text
    caplog.clear()
    assert closed_loop_policy(_Module(cuda_graph=False), cfg, torch.device("cpu"))[1] == []
    assert not caplog.records


def test_cuda_n_past_the_last_gpu_is_a_config_error_without_a_gpu(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a one-GPU machine ``cuda:1`` passed the check (``> n_gpus`` for ``>=``) and failed deep in the closed
    loop; CUDA is faked so the check runs on every machine."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    with pytest.raises(ConfigError) as error:
        closed_loop_device("cuda:1")
    assert str(error.value) == "eval.device='cuda:1': this machine has 1 CUDA device(s): cuda:0..cuda:0"
    assert closed_loop_device("cuda:0") == torch.device("cuda:0")
    assert closed_loop_device("cuda") == torch.device("cuda")
