"""Open-loop waypoint error of predicted against expert trajectories: ADE and FDE (metres)."""

from __future__ import annotations

import torch
from torch import Tensor
from torchmetrics import Metric


class OpenLoopError(Metric):
    """ADE / FDE of predicted waypoints against expert waypoints, both ``[B, T, 3]`` in the same frame (metres).

    ADE is the mean over the T waypoints of the Euclidean error, FDE the error of the last waypoint; both are
    averaged over every sample seen. States are sums and a sample count (``dist_reduce_fx="sum"``); ``compute``
    returns ``{"ADE": scalar, "FDE": scalar}`` (NaN before any update).
    """

    full_state_update = False
    higher_is_better = False
    is_differentiable = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state("sum_ade", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("sum_fde", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("samples", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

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
        self.sum_ade = self.sum_ade + error.mean(dim=1).sum()
        self.sum_fde = self.sum_fde + error[:, -1].sum()
        self.samples = self.samples + error.shape[0]

    def compute(self) -> dict[str, Tensor]:
        if self.samples == 0:
            nan = torch.tensor(float("nan"), dtype=torch.float64)
            return {"ADE": nan, "FDE": nan.clone()}
        count = self.samples.to(torch.float64)
        return {"ADE": self.sum_ade / count, "FDE": self.sum_fde / count}
