"""Spline-DiT inputs: initial noise of any float dtype is integrated in float32, and the control-point tokens carry
their learned position embeddings (the velocity field is not permutation-equivariant)."""

from __future__ import annotations

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY, randomised

from dynfly.heads import SplineDiTHead
from dynfly.heads.spline_dit_net import SplineDiT
from dynfly.types import Intent

N_CTRL = 8


def _intent(batch: int = 4) -> Intent:
    gen = torch.Generator().manual_seed(1)
    return Intent(torch.randn(batch, CONTEXT_DIM, generator=gen), torch.randn(batch, 3, generator=gen) * 3)


def _noise(batch: int = 4) -> torch.Tensor:
    return torch.randn(batch, N_CTRL, 3, generator=torch.Generator().manual_seed(2))


@pytest.mark.parametrize("sampler", ["generate", "generate_eager"])
def test_noise_of_any_float_dtype_is_integrated_in_float32(sampler: str) -> None:
    """Noise passed on as given (``.to(device)`` without ``dtype``) kept its dtype through the sampler: float64 noise
    gave float64 waypoints, bf16 noise a bf16 state rounded at every step. Float32 out; float64 noise plans as its
    float32 copy, bf16 noise as its (exact) float32 upcast."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, n_ctrl=N_CTRL, **TINY))
    run = getattr(head, sampler)
    intent, z = _intent(), _noise()
    single = run(intent, noise=z)
    assert single.dtype == torch.float32 and single.abs().max() > 0.5
    double = run(intent, noise=z.double())
    assert double.dtype == torch.float32
    torch.testing.assert_close(double, single, rtol=0, atol=0)
    half = run(intent, noise=z.bfloat16())
    assert half.dtype == torch.float32
    torch.testing.assert_close(half, run(intent, noise=z.bfloat16().float()), rtol=0, atol=0)


@pytest.mark.parametrize("conditioning", ["add", "adaln"])
def test_control_point_tokens_carry_their_position_embeddings(conditioning: str) -> None:
    """``z_j = W_in x_j + p_j``: without ``+ self.pos`` the encoder saw an unordered set of control points (the first
    and the last, start and end of the trajectory, were interchangeable): permuting the tokens only permuted the
    velocities, and ``net.pos`` had no effect."""
    net = randomised(
        SplineDiT(CONTEXT_DIM, N_CTRL, hidden_dim=32, depth=2, heads=4, conditioning=conditioning)
    )
    intent, x = _intent(), _noise()
    tau = torch.tensor([0.0, 0.3, 0.6, 0.9])
    perm = torch.tensor([7, 0, 5, 2, 1, 6, 3, 4])
    with torch.no_grad():
        cond = net.condition(net.static_condition(intent.context, intent.target), net.time_embedding(tau))
        out = net.denoise(x, cond)
        permuted = net.denoise(x[:, perm], cond)
        assert (permuted - out[:, perm]).abs().max() > 1e-2  # order matters
        moved = net.pos.clone()
        # a random change: a shift of every feature by one constant is removed by the layer norms
        net.pos.add_(0.5 * torch.randn(moved.shape, generator=torch.Generator().manual_seed(3)))
        assert (net.denoise(x, cond) - out).abs().max() > 1e-2  # the embeddings enter the tokens
        # and they are all that breaks the symmetry: with equal embeddings the field is permutation-equivariant
        net.pos.copy_(moved.mean(dim=0, keepdim=True).expand_as(moved))
        torch.testing.assert_close(net.denoise(x[:, perm], cond), net.denoise(x, cond)[:, perm])
