"""B-spline basis against SciPy, the pseudo-label fit against NumPy, and the clear errors of bad settings."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.interpolate import BSpline

from dynfly.motion import bspline


def _random_cases(count: int, seed: int = 0) -> list[tuple[int, int, int]]:
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(count):
        n_ctrl = int(rng.integers(2, 14))
        degree = int(rng.integers(1, n_ctrl))
        horizon = int(rng.integers(2, 16))
        cases.append((n_ctrl, degree, horizon))
    return cases


CASES = [(2, 1, 2), (2, 1, 7), (8, 3, 7), (8, 3, 8), (4, 3, 7), (12, 3, 7), (5, 4, 9), *_random_cases(25)]


@pytest.mark.parametrize(("n_ctrl", "degree", "horizon"), CASES)
def test_basis_matches_scipy_design_matrix(n_ctrl: int, degree: int, horizon: int) -> None:
    phi = bspline.basis_matrix(n_ctrl, degree, horizon, dtype=torch.float64).numpy()
    knots = bspline.knot_vector(n_ctrl, degree).numpy()
    u = np.arange(horizon) / (horizon - 1)
    reference = BSpline.design_matrix(u, knots, degree).toarray()
    assert phi.shape == (horizon, n_ctrl)
    np.testing.assert_allclose(phi, reference, atol=1e-12)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-12)
    # clamped ends: u = 0 is the first control point, u = 1 the last (not an all-zero row)
    np.testing.assert_array_equal(phi[0], np.eye(n_ctrl)[0])
    np.testing.assert_array_equal(phi[-1], np.eye(n_ctrl)[-1])


def test_knot_vector_of_the_default_cubic() -> None:
    knots = bspline.knot_vector(8, 3)
    expected = torch.tensor([0, 0, 0, 0, 0.2, 0.4, 0.6, 0.8, 1, 1, 1, 1], dtype=torch.float64)
    torch.testing.assert_close(knots, expected)


def test_two_control_points_are_linear_interpolation() -> None:
    phi = bspline.basis_matrix(2, "auto", 5)
    u = torch.linspace(0, 1, 5)
    torch.testing.assert_close(phi, torch.stack([1 - u, u], dim=1))


def test_basis_dtype() -> None:
    assert bspline.basis_matrix(8, 3, 7).dtype == torch.float32
    assert bspline.basis_matrix(8, 3, 7, dtype=torch.float64).dtype == torch.float64


@pytest.mark.parametrize(("n_ctrl", "expected"), [(2, 1), (3, 2), (4, 3), (8, 3), (12, 3)])
def test_resolve_degree_auto(n_ctrl: int, expected: int) -> None:
    assert bspline.resolve_degree("auto", n_ctrl) == expected
    assert bspline.resolve_degree(None, n_ctrl) == expected


def test_degree_not_below_n_ctrl_is_an_error() -> None:
    with pytest.raises(ValueError, match=r"head\.degree=4 with head\.n_ctrl=4.*at most n_ctrl - 1 = 3"):
        bspline.resolve_degree(4, 4)
    with pytest.raises(ValueError, match=r"head\.degree=9 with head\.n_ctrl=8"):
        bspline.basis_matrix(8, 9, 7)
    with pytest.raises(ValueError, match=r"head\.degree=0"):
        bspline.resolve_degree(0, 8)
    with pytest.raises(ValueError, match=r"head\.degree='cubic'"):
        bspline.resolve_degree("cubic", 8)
    assert bspline.resolve_degree("2", 8) == 2


def test_bad_n_ctrl_and_horizon_are_errors() -> None:
    with pytest.raises(ValueError, match=r"head\.n_ctrl=1.*>= 2"):
        bspline.basis_matrix(1, "auto", 7)
    with pytest.raises(ValueError, match=r"horizon=1.*T >= 2"):
        bspline.basis_matrix(8, "auto", 1)


@pytest.mark.parametrize(("n_ctrl", "horizon"), [(8, 7), (8, 8), (4, 7), (12, 7), (2, 5)])
def test_pinv_pseudo_labels_match_numpy(n_ctrl: int, horizon: int) -> None:
    phi = bspline.basis_matrix(n_ctrl, "auto", horizon, dtype=torch.float64)
    waypoints = torch.randn(5, horizon, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    labels = bspline.fit_control_points(waypoints, phi, "pinv")
    expected = np.einsum("nt,btc->bnc", np.linalg.pinv(phi.numpy()), waypoints.numpy())
    np.testing.assert_allclose(labels.numpy(), expected, atol=1e-10)
    fit = bspline.fitting_matrix(phi, "pinv")
    assert fit.shape == (n_ctrl, horizon)
    np.testing.assert_allclose(bspline.apply_fit(waypoints, fit).numpy(), expected, atol=1e-10)


def test_a_float32_fit_applies_to_float64_waypoints_in_float64() -> None:
    """As decode takes its basis to the control points' dtype (it was torch's dtype error)."""
    phi = bspline.basis_matrix(8, "auto", 7, dtype=torch.float64)
    waypoints = torch.randn(3, 7, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    fit = bspline.fitting_matrix(phi, "pinv")
    labels = bspline.apply_fit(waypoints, fit.float())
    assert labels.dtype == torch.float64
    torch.testing.assert_close(labels, bspline.apply_fit(waypoints, fit.float().double()), rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"^apply_fit: waypoints have T=7 steps, the basis expects 5"):
        bspline.apply_fit(waypoints, torch.zeros(8, 5))


def test_pinv_labels_have_minimum_norm_when_underdetermined() -> None:
    phi = bspline.basis_matrix(8, 3, 7, dtype=torch.float64)
    null = torch.linalg.svd(phi).Vh[-1]  # the one-dimensional null space (rank 7)
    torch.testing.assert_close(phi @ null, torch.zeros(7, dtype=torch.float64), atol=1e-12, rtol=0)
    waypoints = torch.randn(1, 7, 3, dtype=torch.float64)
    labels = bspline.fit_control_points(waypoints, phi)[0]
    for shift in (-0.5, 0.3, 2.0):
        other = labels + shift * null[:, None]
        torch.testing.assert_close(phi @ other, waypoints[0])  # also an exact fit ...
        assert other.norm() > labels.norm()  # ... with a larger norm


@pytest.mark.parametrize(("n_ctrl", "horizon"), [(8, 7), (8, 8), (12, 7), (7, 7), (2, 2)])
def test_fit_then_decode_reconstructs_when_n_ctrl_at_least_horizon(n_ctrl: int, horizon: int) -> None:
    phi = bspline.basis_matrix(n_ctrl, "auto", horizon, dtype=torch.float64)
    waypoints = torch.randn(4, horizon, 3, dtype=torch.float64).cumsum(dim=1)
    decoded = bspline.decode(bspline.fit_control_points(waypoints, phi, "pinv"), phi)
    torch.testing.assert_close(decoded, waypoints, atol=1e-9, rtol=0)
    for method in ("ridge", "smooth"):
        approx = bspline.decode(bspline.fit_control_points(waypoints, phi, method, weight=1e-6), phi)
        torch.testing.assert_close(approx, waypoints, atol=1e-3, rtol=0)


def test_fewer_control_points_give_the_least_squares_fit() -> None:
    phi = bspline.basis_matrix(4, 3, 9, dtype=torch.float64)
    waypoints = torch.randn(3, 9, 3, dtype=torch.float64)
    labels = bspline.fit_control_points(waypoints, phi)
    for b in range(3):
        expected = np.linalg.lstsq(phi.numpy(), waypoints[b].numpy(), rcond=None)[0]
        np.testing.assert_allclose(labels[b].numpy(), expected, atol=1e-10)


def test_ridge_and_smooth_match_their_closed_forms() -> None:
    phi = bspline.basis_matrix(8, 3, 7, dtype=torch.float64)
    p = phi.numpy()
    weight = 0.05
    ridge = np.linalg.solve(p.T @ p + weight * np.eye(8), p.T)
    np.testing.assert_allclose(bspline.fitting_matrix(phi, "ridge", weight).numpy(), ridge, atol=1e-12)
    d = np.zeros((6, 8))
    for i in range(6):
        d[i, i : i + 3] = [1.0, -2.0, 1.0]
    smooth = np.linalg.solve(p.T @ p + weight * d.T @ d, p.T)
    np.testing.assert_allclose(bspline.fitting_matrix(phi, "smooth", weight).numpy(), smooth, atol=1e-12)
    # a hovering (constant) trajectory has a constant control polygon, which the second-difference penalty
    # leaves alone: it is fitted exactly even with a large weight
    hover = torch.tensor([2.0, -1.0, 0.5], dtype=torch.float64).expand(1, 7, 3)
    refit = bspline.decode(bspline.fit_control_points(hover, phi, "smooth", weight=10.0), phi)
    torch.testing.assert_close(refit, hover, atol=1e-9, rtol=0)


def test_fit_errors_are_clear() -> None:
    phi = bspline.basis_matrix(8, 3, 7)
    with pytest.raises(ValueError, match=r"head\.fit_method='lstsq'.*pinv, ridge, smooth"):
        bspline.fitting_matrix(phi, "lstsq")
    with pytest.raises(ValueError, match=r"head\.fit_weight=0.*positive"):
        bspline.fitting_matrix(phi, "ridge", 0.0)
    with pytest.raises(ValueError, match=r"waypoints have T=6 steps, the basis expects 7"):
        bspline.fit_control_points(torch.zeros(2, 6, 3), phi)
    with pytest.raises(ValueError, match=r"5 control points given, the basis has n_ctrl=8"):
        bspline.decode(torch.zeros(2, 5, 3), phi)


def test_decode_is_the_basis_product() -> None:
    phi = bspline.basis_matrix(8, 3, 7)
    ctrl = torch.randn(3, 8, 3)
    expected = torch.einsum("tn,bnc->btc", phi, ctrl)
    torch.testing.assert_close(bspline.decode(ctrl, phi), expected)


def _metre_scale_ctrl(batch: int = 6, n_ctrl: int = 8) -> torch.Tensor:
    """Control points a few metres to tens of metres out: where bf16 (8 mantissa bits) rounds by centimetres."""
    gen = torch.Generator().manual_seed(3)
    return (torch.randn(batch, n_ctrl, 3, generator=gen) * 3).cumsum(dim=1)


@pytest.mark.parametrize("ctrl_dtype", [torch.float32, torch.bfloat16])
def test_decode_under_autocast_is_the_float32_decode(ctrl_dtype: torch.dtype) -> None:
    """bf16-mixed training / validation: the decode runs in float32, not in autocast's bf16 matmul."""
    basis = bspline.basis_matrix(8, 3, 7)
    ctrl = _metre_scale_ctrl().to(ctrl_dtype)
    expected = bspline.decode(ctrl.float(), basis)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.matmul(basis, ctrl.float()).dtype == torch.bfloat16  # what an unguarded decode did
        out = bspline.decode(ctrl, basis)
    assert out.dtype == torch.float32 and torch.equal(out, expected)


def test_fit_under_autocast_is_the_float32_fit() -> None:
    basis = bspline.basis_matrix(8, 3, 7)
    waypoints = bspline.decode(_metre_scale_ctrl(), basis)
    fit = bspline.fitting_matrix(basis)
    expected = bspline.apply_fit(waypoints, fit)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = bspline.apply_fit(waypoints, fit)
    assert out.dtype == torch.float32 and torch.equal(out, expected)


def test_decode_outside_autocast_keeps_the_input_dtype() -> None:
    basis = bspline.basis_matrix(8, 3, 7)
    ctrl = _metre_scale_ctrl()
    for dtype in (torch.float64, torch.float32, torch.bfloat16):
        assert bspline.decode(ctrl.to(dtype), basis).dtype == dtype
    torch.testing.assert_close(bspline.decode(ctrl, basis), torch.matmul(basis, ctrl), atol=0, rtol=0)
