"""Sizes and data shared by the head tests: random contexts, real-looking expert trajectories, randomised weights."""

from __future__ import annotations

import torch

CONTEXT_DIM = 16
HORIZON = 7
#: the smallest sizes, so every head test runs in seconds
TINY = {"hidden_dim": 32, "depth": 2, "heads": 4}


def expert_waypoints(batch: int, horizon: int = HORIZON, seed: int = 0) -> torch.Tensor:
    """``[B, T, 3]`` body-frame trajectories at ~1 m spacing: gentle turns from a random heading, slight climbs."""
    gen = torch.Generator().manual_seed(seed)
    heading0 = (torch.rand(batch, 1, generator=gen) - 0.5) * 1.2  # within +-35 degrees of forward
    turn = (torch.rand(batch, 1, generator=gen) - 0.5) * 0.4  # rad per metre
    climb = (torch.rand(batch, 1, generator=gen) - 0.5) * 0.3  # z down: negative climbs
    heading = heading0 + turn * torch.arange(horizon, dtype=torch.float32)
    steps = torch.stack([heading.cos(), heading.sin(), climb.expand(batch, horizon)], dim=-1)
    return steps.cumsum(dim=1)


def randomised(module: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """``module`` in eval mode with non-zero weights everywhere (normal, std 0.15): the zero-initialised output
    layers would make every velocity zero and hide every difference."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.15)
    return module.eval()
