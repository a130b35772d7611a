"""The training section's plain loop clips gradients the way the Trainer it is compared with does."""

from __future__ import annotations

import pytest
import torch

from dynfly.bench.training import plain_loop_seconds


class _TwoWeights(torch.nn.Module):
    """Loss ``10 * (w0 + w1)``: both gradients 10, their norm 14.1; plain SGD with learning rate 1."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(2))

    def training_step(self, batch, index: int) -> torch.Tensor:
        return 10.0 * self.w.sum()

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.SGD(self.parameters(), lr=1.0)


@pytest.mark.parametrize(
    ("algorithm", "step"),
    [
        ("norm", 0.5 / 2**0.5),
        ("value", 0.5),
    ],  # norm: the vector scaled to length 0.5; value: each entry cut at 0.5
)
def test_plain_loop_clips_by_the_trainers_algorithm(algorithm: str, step: float) -> None:
    module = _TwoWeights()
    assert plain_loop_seconds(module, [None], warmup=0, clip=0.5, algorithm=algorithm) >= 0
    torch.testing.assert_close(module.w.detach(), torch.full((2,), -step))
    with pytest.raises(ValueError, match="gradient_clip_algorithm"):
        plain_loop_seconds(_TwoWeights(), [None], warmup=0, clip=0.5, algorithm="l2")
