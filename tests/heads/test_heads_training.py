"""Every trainable head learns a tiny fixed batch (its loss falls under Adam); the baselines are not trained."""

from __future__ import annotations

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY

from dynfly.heads import BSplineHead, FixedHead, MLPHead, RandomHead, SplineDiTHead, TrajectoryHead
from dynfly.motion.losses import DynamicAwareLoss

HEADS = {
    "mlp": lambda: MLPHead(CONTEXT_DIM, HORIZON, hidden_dim=32),
    "bspline": lambda: BSplineHead(CONTEXT_DIM, HORIZON, hidden_dim=32),
    "spline_dit": lambda: SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY),
    "spline_dit_adaln": lambda: SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning="adaln", **TINY),
}


@pytest.mark.parametrize("name", list(HEADS))
def test_loss_falls_on_a_tiny_batch(name: str, tiny_batch) -> None:
    torch.manual_seed(0)
    intent, expert = tiny_batch
    head: TrajectoryHead = HEADS[name]()
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    history = []
    for _ in range(60):
        terms = head.loss(intent, expert)
        opt.zero_grad()
        terms["loss"].backward()
        opt.step()
        history.append(terms["loss"].item())
    assert {"loss", "pos", "vel", "acc", "head", "tar"} <= set(terms)
    if isinstance(head, SplineDiTHead):
        assert "fm" in terms
    first, last = sum(history[:5]) / 5, sum(history[-5:]) / 5
    assert last < 0.6 * first, (first, last)
    # and what it generates got closer to the expert than the untrained head's output
    with torch.no_grad():
        err = (head.generate(intent, noise=_noise(head, expert)) - expert).abs().mean().item()
        fresh = HEADS[name]()
        err0 = (fresh.generate(intent, noise=_noise(fresh, expert)) - expert).abs().mean().item()
    assert err < err0, (err0, err)


def _noise(head: TrajectoryHead, expert: torch.Tensor) -> torch.Tensor | None:
    if isinstance(head, SplineDiTHead):
        return torch.randn(expert.shape[0], head.n_ctrl, 3, generator=torch.Generator().manual_seed(7))
    return None


def test_weights_of_the_loss_config_are_used(tiny_batch) -> None:
    intent, expert = tiny_batch
    head = BSplineHead(
        CONTEXT_DIM, HORIZON, dyn_loss=DynamicAwareLoss(vel=0.0, acc=0.0, head=0.0), hidden_dim=32
    )
    out = head.loss(intent, expert)
    assert out["loss"].item() == pytest.approx(out["pos"].item() + 0.1 * out["tar"].item(), rel=1e-6)
    assert not out["vel"].requires_grad and out["pos"].requires_grad


@pytest.mark.parametrize("cls", [FixedHead, RandomHead])
def test_baselines_are_not_trained(cls, tiny_batch) -> None:
    intent, expert = tiny_batch
    head = cls(CONTEXT_DIM, HORIZON)
    assert head.trainable is False and list(head.parameters()) == []
    out = head.loss(intent, expert)
    assert {"loss", "pos", "vel", "acc", "head", "tar"} <= set(out)
    assert not out["loss"].requires_grad
    assert all(torch.isfinite(v) for v in out.values())
