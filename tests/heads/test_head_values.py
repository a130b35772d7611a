"""Spline-DiT values the other head tests leave out: the sampler's time grid after a solver change and the
``time_scale`` setting."""

from __future__ import annotations

import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY, randomised

from dynfly.heads import SplineDiTHead
from dynfly.heads.layers import timestep_embedding
from dynfly.types import Intent


def _intent(batch: int = 4, seed: int = 1) -> Intent:
    gen = torch.Generator().manual_seed(seed)
    return Intent(torch.randn(batch, CONTEXT_DIM, generator=gen), torch.randn(batch, 3, generator=gen) * 3)


def test_a_solver_changed_after_sampling_samples_on_its_own_time_grid() -> None:
    """The fast sampler's cached time grid belongs to one solver: after ``head.solver`` changes from midpoint to
    heun (grids of the same length) the fast path equals the eager heun sampler, not the cached midpoint grid."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, solver="midpoint", **TINY))
    intent = _intent(batch=3)
    noise = torch.randn(3, 8, 3, generator=torch.Generator().manual_seed(2))
    midpoint = head.generate(intent, noise=noise, steps=3)
    torch.testing.assert_close(midpoint, head.generate_eager(intent, noise=noise, steps=3), atol=1e-5, rtol=0)
    head.solver = "heun"
    heun = head.generate_eager(intent, noise=noise, steps=3)
    assert (heun - midpoint).abs().max() > 1e-3  # the two solvers differ on this case
    torch.testing.assert_close(head.generate(intent, noise=noise, steps=3), heun, atol=1e-5, rtol=0)


def test_time_scale_sets_the_networks_time_embedding() -> None:
    """``time_scale`` reaches the network: its time embedding is ``MLP_tau(Embed(time_scale * tau))``."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, time_scale=10.0, **TINY))
    assert head.net.time_scale == 10.0
    tau = torch.tensor([0.0, 0.3, 0.7, 1.0])
    with torch.no_grad():
        expected = head.net.mlp_tau(timestep_embedding(tau, head.net.time_dim, 10.0))
        torch.testing.assert_close(head.net.time_embedding(tau), expected)
        default = head.net.mlp_tau(timestep_embedding(tau, head.net.time_dim, 1000.0))
    assert (expected - default).abs().max() > 1e-3
