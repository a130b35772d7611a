"""Open-loop waypoint error of predicted against expert trajectories: ADE and FDE (metres)."""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.metrics.episode_mean import EpisodeMean


class OpenLoopError(EpisodeMean):
    """ADE / FDE of predicted waypoints against expert waypoints, both ``[B, T, 3]`` in the same frame (metres).

    ADE is the mean over the T waypoints of the Euclidean error, FDE the error of the last waypoint; both are
    averaged over every sample seen (``episodes`` counts the samples). States are sums and that count
    (``dist_reduce_fx="sum"``); ``compute`` returns ``{"ADE": scalar, "FDE": scalar}`` (NaN before any update).
    """

    higher_is_better = False
    is_differentiable = False

    def __init__(self, **kwargs) -> None:
        super().__init__(("ADE", "FDE"), **kwargs)

    def update(self, predicted: Tensor, expert: Tensor) -> None:
        if (
            predicted.shape != expert.shape
            or predicted.ndim != 3
            or predicted.shape[-1] != 3
            or predicted.shape[1] < 1
        ):
            raise ValueError(
                f"OpenLoopError expects predicted and expert waypoints [B, T, 3], "
                f"got {tuple(predicted.shape)} and {tuple(expert.shape)}"
            )
        error = torch.linalg.vector_norm(
            predicted.detach().double() - expert.detach().double(), dim=-1
        )  # [B, T]
        self.accumulate({"ADE": error.mean(dim=1).sum(), "FDE": error[:, -1].sum()}, error.shape[0])
