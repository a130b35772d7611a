"""Sizes and data shared by the head tests: random contexts and real-looking expert trajectories."""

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
