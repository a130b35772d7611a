"""The Bezier plugin head: its Bernstein basis against the textbook formula and de Casteljau, the end-point
interpolation, the dynfly contract, and that its loss falls on a tiny batch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.special import comb

from dynfly.motion.losses import DynamicAwareLoss
from dynfly.plugins import SOURCE_FOLDER, activate, check_head
from dynfly.plugins.discovery import folder_plugins
from dynfly.types import Intent

PLUGIN_DIR = Path(__file__).resolve().parents[1]
activate(p for p in folder_plugins(PLUGIN_DIR.parent, SOURCE_FOLDER) if p.name == PLUGIN_DIR.name)

from bezier_head import BezierHead, bernstein_basis  # noqa: E402  (importable once the plugin is active)


def de_casteljau(ctrl: np.ndarray, u: float) -> np.ndarray:
    """The Bezier curve of ``ctrl`` ``[N, 3]`` at ``u`` by repeated linear interpolation."""
    points = ctrl.astype(np.float64)
    while len(points) > 1:
        points = (1.0 - u) * points[:-1] + u * points[1:]
    return points[0]


@pytest.mark.parametrize(("n_ctrl", "horizon"), [(2, 2), (4, 7), (6, 7), (9, 5)])
def test_basis_matches_the_bernstein_formula(n_ctrl: int, horizon: int) -> None:
    degree = n_ctrl - 1
    u = np.linspace(0.0, 1.0, horizon)[:, None]
    k = np.arange(n_ctrl)[None, :]
    expected = comb(degree, k) * u**k * (1.0 - u) ** (degree - k)
    basis = bernstein_basis(n_ctrl, horizon, dtype=torch.float64).numpy()
    np.testing.assert_allclose(basis, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(basis.sum(axis=1), np.ones(horizon), atol=1e-12)
    assert basis[0, 0] == 1.0 and basis[-1, -1] == 1.0


def test_decoding_equals_de_casteljau_and_interpolates_the_end_points() -> None:
    torch.manual_seed(0)
    head = BezierHead(context_dim=8, horizon=7, hidden_dim=16, n_ctrl=5)
    ctrl = torch.randn(3, 5, 3, dtype=torch.float64)
    waypoints = head.decode(ctrl).numpy()
    for b in range(3):
        for t, u in enumerate(np.linspace(0.0, 1.0, 7)):
            np.testing.assert_allclose(waypoints[b, t], de_casteljau(ctrl[b].numpy(), u), atol=1e-12)
    np.testing.assert_allclose(waypoints[:, 0], ctrl[:, 0].numpy(), atol=1e-12)
    np.testing.assert_allclose(waypoints[:, -1], ctrl[:, -1].numpy(), atol=1e-12)


def test_untrained_head_predicts_zero_and_keeps_the_contract() -> None:
    head = BezierHead(context_dim=8, horizon=7, hidden_dim=16)
    intent = Intent(torch.randn(4, 3, 8), torch.randn(4, 3))
    out = head.generate(intent)
    assert out.shape == (4, 7, 3)
    assert torch.equal(out, torch.zeros(4, 7, 3))
    check_head(head, context_dim=8, horizon=7, origin="bezier_head", tokens=3)


def test_loss_terms_are_the_dynamic_aware_loss_of_the_decoded_curve() -> None:
    torch.manual_seed(1)
    dyn = DynamicAwareLoss()
    head = BezierHead(context_dim=8, horizon=7, dyn_loss=dyn, hidden_dim=16)
    torch.nn.init.normal_(head.net[-1].weight)
    intent = Intent(torch.randn(4, 8), torch.randn(4, 3))
    expert = torch.randn(4, 7, 3)
    terms = head.loss(intent, expert)
    expected = dyn.compute(head.generate(intent), expert, intent.target)
    assert set(terms) == set(expected)
    for name, value in expected.items():
        torch.testing.assert_close(terms[name], value)


def test_loss_falls_on_a_tiny_batch() -> None:
    torch.manual_seed(2)
    head = BezierHead(context_dim=8, horizon=7, hidden_dim=32, n_ctrl=6)
    context, target = torch.randn(8, 8), torch.randn(8, 3)
    # expert: smooth curves toward the target, so that a degree-5 Bezier can fit them
    u = torch.linspace(0.0, 1.0, 7)[None, :, None]
    expert = u * target[:, None, :] * 1.5 + 0.3 * torch.sin(3.0 * u) * torch.randn(8, 1, 3)
    intent = Intent(context, expert[:, 4])
    optim = torch.optim.Adam(head.parameters(), lr=1e-2)
    first = head.loss(intent, expert)["loss"].item()
    for _ in range(150):
        optim.zero_grad()
        head.loss(intent, expert)["loss"].backward()
        optim.step()
    last = head.loss(intent, expert)["loss"].item()
    assert last < 0.1 * first


def test_bad_settings_are_named() -> None:
    with pytest.raises(ValueError, match=r"head\.n_ctrl=1"):
        BezierHead(context_dim=8, horizon=7, n_ctrl=1)
    with pytest.raises(ValueError, match=r"head\.layers=0"):
        BezierHead(context_dim=8, horizon=7, layers=0)
