"""MLP and B-spline heads (deterministic regression) and the parameter-free baselines, value by value."""

from __future__ import annotations

import math

import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON

from dynfly.heads import BSplineHead, FixedHead, MLPHead, RandomHead
from dynfly.motion import bspline
from dynfly.types import Intent


def _intent(batch: int = 4) -> Intent:
    gen = torch.Generator().manual_seed(0)
    return Intent(torch.randn(batch, 2, CONTEXT_DIM, generator=gen), torch.randn(batch, 3, generator=gen))


def test_mlp_head_regresses_waypoints_from_context_and_target() -> None:
    head = MLPHead(CONTEXT_DIM, HORIZON, hidden_dim=32, layers=1).eval()
    intent = _intent()
    out = head.generate(intent)
    assert out.shape == (4, HORIZON, 3)
    lin1, lin2 = head.mlp[0], head.mlp[2]
    x = torch.cat([intent.context.mean(dim=1), intent.target], dim=-1)
    expected = lin2(torch.nn.functional.gelu(lin1(x))).reshape(4, HORIZON, 3)
    torch.testing.assert_close(out, expected)
    torch.testing.assert_close(head.generate(intent, steps=3, noise=torch.zeros(1)), out)  # both ignored


@pytest.mark.parametrize("n_ctrl", [2, 4, 8, 12])
def test_bspline_head_outputs_decoded_control_points(n_ctrl: int) -> None:
    head = BSplineHead(CONTEXT_DIM, HORIZON, n_ctrl=n_ctrl, hidden_dim=32).eval()
    intent = _intent()
    out = head.generate(intent)
    ctrl = head.control_points(intent.context.mean(dim=1), intent.target)
    assert ctrl.shape == (4, n_ctrl, 3) and head.degree == min(3, n_ctrl - 1)
    torch.testing.assert_close(out, bspline.decode(ctrl, bspline.basis_matrix(n_ctrl, "auto", HORIZON)))


def test_bspline_head_errors() -> None:
    with pytest.raises(ValueError, match=r"head\.degree=3 with head\.n_ctrl=3"):
        BSplineHead(CONTEXT_DIM, HORIZON, n_ctrl=3, degree=3)
    with pytest.raises(ValueError, match=r"head\.layers=0"):
        MLPHead(CONTEXT_DIM, HORIZON, layers=0)


def test_fixed_head_flies_straight_ahead() -> None:
    out = FixedHead(CONTEXT_DIM, 5, spacing=2.0).generate(_intent(3))
    expected = torch.tensor([[2.0, 0, 0], [4.0, 0, 0], [6.0, 0, 0], [8.0, 0, 0], [10.0, 0, 0]]).expand(
        3, 5, 3
    )
    torch.testing.assert_close(out, expected)


def test_random_head_takes_unit_horizontal_steps() -> None:
    head = RandomHead(CONTEXT_DIM, HORIZON, seed=3)
    out = head.generate(_intent())
    steps = out.diff(dim=1, prepend=torch.zeros(4, 1, 3))
    torch.testing.assert_close(steps.norm(dim=-1), torch.ones(4, HORIZON))
    assert torch.all(out[..., 2] == 0)
    # seeded: a fresh head with the same seed repeats the draw; the next draw differs
    torch.testing.assert_close(RandomHead(CONTEXT_DIM, HORIZON, seed=3).generate(_intent()), out)
    assert not torch.allclose(head.generate(_intent()), out)


def test_random_head_directions_come_from_the_noise() -> None:
    noise = torch.zeros(1, 3, 3)
    noise[0, 0, :2] = torch.tensor([3.0, 0.0])  # forward
    noise[0, 1, :2] = torch.tensor([0.0, -0.5])  # left
    noise[0, 2, :2] = torch.tensor([1.0, 1.0])  # forward-right
    out = RandomHead(CONTEXT_DIM, 3).generate(_intent(1), noise=noise)
    r = 1 / math.sqrt(2)
    expected = torch.tensor([[[1.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.0 + r, -1.0 + r, 0.0]]])
    torch.testing.assert_close(out, expected)
    with pytest.raises(ValueError, match=r"noise must be \[B, T, 2 or 3\]"):
        RandomHead(CONTEXT_DIM, 3).generate(_intent(1), noise=torch.zeros(1, 4, 3))


def test_baseline_loss_measures_the_prediction() -> None:
    expert = torch.arange(1, HORIZON + 1, dtype=torch.float32)[None, :, None] * torch.tensor([1.0, 0.0, 0.0])
    intent = Intent(torch.zeros(1, CONTEXT_DIM), expert[:, 4].clone())
    out = FixedHead(CONTEXT_DIM, HORIZON).loss(intent, expert)
    assert all(
        out[k].item() == pytest.approx(0.0, abs=1e-5) for k in ("pos", "vel", "acc", "head", "tar", "loss")
    )
