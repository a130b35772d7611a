"""A torchmetrics base for metrics that are means over episodes (or trajectories) of named per-episode values."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torchmetrics import Metric


class EpisodeMean(Metric):
    """Per-name sums of per-episode values and an episode count, all reduced by ``sum`` across processes.

    Subclasses pass their metric ``names`` and call :meth:`accumulate` from ``update``. ``compute`` returns
    ``{name: sum / episodes}`` as float64 scalars, NaN for every name while no episode was counted.
    """

    full_state_update = False

    def __init__(self, names: Sequence[str], **kwargs) -> None:
        super().__init__(**kwargs)
        self.names = tuple(names)
        for name in self.names:
            self.add_state(
                f"sum_{name}", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum"
            )
        self.add_state("episodes", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def accumulate(self, sums: dict[str, float | torch.Tensor], episodes: int) -> None:
        """Add the per-name ``sums`` over ``episodes`` new episodes."""
        for name in self.names:
            state = getattr(self, f"sum_{name}")
            value = sums[name]
            value = value.to(state.device, state.dtype) if torch.is_tensor(value) else float(value)
            setattr(self, f"sum_{name}", state + value)
        self.episodes = self.episodes + int(episodes)

    def compute(self) -> dict[str, torch.Tensor]:
        count = self.episodes.to(torch.float64)
        nan = torch.tensor(float("nan"), dtype=torch.float64)
        return {
            name: getattr(self, f"sum_{name}") / count if count > 0 else nan.clone() for name in self.names
        }
