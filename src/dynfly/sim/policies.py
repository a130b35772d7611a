"""Reference policies for the closed loop: ``policy(batch) -> [B, T, 3]`` body-frame waypoints (metres)."""

from __future__ import annotations

import torch

from dynfly.data import schema


class ExpertPolicy:
    """Flies the reference path: returns the batch's expert waypoints (``schema.WAYPOINTS``, ``[B, T, 3]``)."""

    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return batch[schema.WAYPOINTS]


class ForwardPolicy:
    """Flies straight ahead at constant altitude: waypoints ``(t + 1) * step`` metres along body x, ``t < horizon``."""

    def __init__(self, horizon: int = 7, step: float = 1.0) -> None:
        self.horizon, self.step = horizon, step

    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        n = batch[schema.POSE].shape[0]
        out = torch.zeros(n, self.horizon, 3)
        out[..., 0] = self.step * torch.arange(1, self.horizon + 1, dtype=torch.float32)
        return out
