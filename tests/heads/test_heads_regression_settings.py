"""The MLP and B-spline heads' settings take effect: ``degree`` sets the basis (against SciPy), ``dropout`` adds
dropout layers, and ``generate`` records no autograd graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON
from scipy.interpolate import BSpline
from torch import nn

from dynfly.heads import BSplineHead, MLPHead
from dynfly.heads.base import RegressionHead
from dynfly.types import Intent

REGRESSION_HEADS = {
    "mlp": lambda **kw: MLPHead(CONTEXT_DIM, HORIZON, hidden_dim=32, **kw),
    "bspline": lambda **kw: BSplineHead(CONTEXT_DIM, HORIZON, hidden_dim=32, **kw),
}


def _intent(batch: int = 6) -> Intent:
    gen = torch.Generator().manual_seed(4)
    return Intent(torch.randn(batch, 2, CONTEXT_DIM, generator=gen), torch.randn(batch, 3, generator=gen))


def _clamped_uniform_knots(n_ctrl: int, degree: int) -> np.ndarray:
    """The documented knots: ``degree + 1`` zeros and ones around ``n_ctrl - degree - 1`` uniform interior knots."""
    interior = np.arange(1, n_ctrl - degree) / (n_ctrl - degree)
    return np.concatenate([np.zeros(degree + 1), interior, np.ones(degree + 1)])


@pytest.mark.parametrize("n_ctrl", [5, 8])
def test_bspline_head_degree_sets_its_basis_as_scipy_evaluates_it(n_ctrl: int) -> None:
    """``head.degree`` ignored (the basis built at ``"auto"``) made degree 1 and 2 silently cubic: the basis rows are
    SciPy's clamped B-spline design matrix of that degree at ``u_t = t / (T - 1)``."""
    u = np.arange(HORIZON) / (HORIZON - 1)
    intent = _intent()
    for degree in (1, 2, 3):
        head = BSplineHead(CONTEXT_DIM, HORIZON, n_ctrl=n_ctrl, degree=degree, hidden_dim=32).eval()
        expected = BSpline.design_matrix(u, _clamped_uniform_knots(n_ctrl, degree), degree).toarray()
        assert head.degree == degree and head.basis.shape == (HORIZON, n_ctrl)
        np.testing.assert_allclose(head.basis.double().numpy(), expected, atol=1e-6, rtol=0)
        ctrl = head.control_points(intent.context.mean(dim=1), intent.target)
        torch.testing.assert_close(
            head.generate(intent), torch.einsum("tn,bnc->btc", torch.from_numpy(expected).float(), ctrl)
        )


def test_a_linear_bspline_head_interpolates_its_control_points() -> None:
    """Degree 1 on T - 1 = 6 uniform knot spans and 7 control points: the waypoints are the control points."""
    head = BSplineHead(CONTEXT_DIM, HORIZON, n_ctrl=HORIZON, degree=1, hidden_dim=32).eval()
    torch.testing.assert_close(head.basis, torch.eye(HORIZON), atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", sorted(REGRESSION_HEADS))
def test_dropout_setting_adds_dropout_after_every_hidden_layer(name: str) -> None:
    """``head.dropout`` dropped from the MLP builder was silently ignored: no ``nn.Dropout`` layers, and train-mode
    forwards were deterministic."""
    head: RegressionHead = REGRESSION_HEADS[name](dropout=0.5, layers=2)
    drops = [m for m in head.modules() if isinstance(m, nn.Dropout)]
    assert [d.p for d in drops] == [0.5, 0.5]
    assert not any(isinstance(m, nn.Dropout) for m in REGRESSION_HEADS[name](layers=2).modules())
    intent = _intent(batch=16)
    context, target = intent.context.mean(dim=1), intent.target
    torch.manual_seed(0)
    head.train()
    with torch.no_grad():
        first, second = head(context, target), head(context, target)
    assert (first - second).abs().max() > 1e-3  # fresh dropout masks per forward
    head.eval()
    with torch.no_grad():
        torch.testing.assert_close(head(context, target), head(context, target), rtol=0, atol=0)


@pytest.mark.parametrize("name", sorted(REGRESSION_HEADS))
def test_regression_generate_records_no_graph_with_grad_enabled(name: str) -> None:
    """Without ``@torch.no_grad()`` on ``RegressionHead.generate`` the plans required grad and held an autograd graph
    through the head's weights (memory growing over a closed-loop rollout)."""
    head: RegressionHead = REGRESSION_HEADS[name]().eval()
    intent = _intent()
    with torch.enable_grad():
        plan = head.generate(intent)
        trained = head(intent.context.mean(dim=1), intent.target)
    assert trained.requires_grad  # the forward itself does record one
    assert not plan.requires_grad and plan.grad_fn is None
    torch.testing.assert_close(plan, trained.detach())
