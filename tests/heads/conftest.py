"""Fixtures of the head tests."""

from __future__ import annotations

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, expert_waypoints

from dynfly.types import Intent


@pytest.fixture
def tiny_batch() -> tuple[Intent, torch.Tensor]:
    """An intent (context ``[8, 3, D]`` tokens, target = expert waypoint r) and the expert ``[8, T, 3]``."""
    gen = torch.Generator().manual_seed(42)
    expert = expert_waypoints(8)
    context = torch.randn(8, 3, CONTEXT_DIM, generator=gen)
    return Intent(context=context, target=expert[:, min(4, HORIZON - 1)].clone()), expert
