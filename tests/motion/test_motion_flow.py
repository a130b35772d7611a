"""The straight flow path and the fixed-step samplers, checked against closed-form solutions."""

from __future__ import annotations

import pytest
import torch

from dynfly.motion import flow


def test_interpolate_and_target_field() -> None:
    z = torch.tensor([[[0.0, 2.0]], [[1.0, 1.0]]])  # [B=2, 1, 2]
    c = torch.tensor([[[4.0, -2.0]], [[3.0, 5.0]]])
    tau = torch.tensor([0.25, 1.0])
    expected = torch.tensor([[[1.0, 1.0]], [[3.0, 5.0]]])  # 0.75 z + 0.25 c ; c
    torch.testing.assert_close(flow.interpolate(z, c, tau), expected)
    torch.testing.assert_close(flow.interpolate(z, c, torch.zeros(2)), z)  # tau = 0 is noise
    torch.testing.assert_close(flow.target_field(z, c), c - z)
    # moving along the path at the target field's speed: d/dtau X_tau = c - z
    delta = 1e-3
    slope = (flow.interpolate(z, c, tau - delta) - flow.interpolate(z, c, tau - 2 * delta)) / delta
    torch.testing.assert_close(slope, c - z, atol=1e-3, rtol=0)


def test_evaluation_times() -> None:
    assert flow.evaluation_times(4, "euler") == [0.0, 0.25, 0.5, 0.75]
    assert flow.evaluation_times(2, "midpoint") == [0.0, 0.25, 0.5, 0.75]
    assert flow.evaluation_times(2, "heun") == [0.0, 0.5, 0.5, 1.0]
    grid = flow.time_grid(10, "euler")
    assert grid.dtype == torch.float32 and grid.shape == (10,)
    torch.testing.assert_close(grid, torch.arange(10, dtype=torch.float32) / 10)


@pytest.mark.parametrize("method", ["euler", "midpoint"])
@pytest.mark.parametrize("steps", [1, 3, 10])
def test_straight_field_lands_on_the_data(method: str, steps: int) -> None:
    """The marginal field of a point mass at c, (c - x) / (1 - tau), carries any noise exactly onto c.

    (It is 0 / 0 at tau = 1, where Heun's last evaluation sits; Heun is checked on the conditional field below.)
    """
    gen = torch.Generator().manual_seed(0)
    c = torch.randn(4, 8, 3, dtype=torch.float64, generator=gen)
    noise = torch.randn(4, 8, 3, dtype=torch.float64, generator=gen)

    def field(x: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        assert tau.dtype == torch.float32 and tau.shape == (4,)
        assert float(tau.max()) < 1.0
        return (c - x) / (1.0 - tau.double())[:, None, None]

    # exact in exact arithmetic; tau arrives in float32 (e.g. 1/3 rounded at ~3e-8), hence 1e-6
    torch.testing.assert_close(flow.sample(field, noise, steps, method), c, atol=1e-6, rtol=0)


@pytest.mark.parametrize("method", flow.SOLVERS)
def test_conditional_field_lands_on_the_data(method: str) -> None:
    """Along the straight path the conditional field is the constant c - z: every solver lands on c."""
    gen = torch.Generator().manual_seed(1)
    c = torch.randn(4, 8, 3, dtype=torch.float64, generator=gen)
    noise = torch.randn(4, 8, 3, dtype=torch.float64, generator=gen)
    out = flow.sample(lambda x, tau: flow.target_field(noise, c), noise, 7, method)
    torch.testing.assert_close(out, c, atol=1e-12, rtol=0)


@pytest.mark.parametrize(
    ("method", "growth"),
    [
        ("euler", lambda h: 1 + h),
        ("midpoint", lambda h: 1 + h + h * h / 2),
        ("heun", lambda h: 1 + h + h * h / 2),
    ],
)
def test_step_rules_on_exponential_growth(method: str, growth) -> None:
    """dx/dtau = x: one step multiplies by 1 + h (Euler) or 1 + h + h^2/2 (both second-order rules)."""
    steps = 5
    x0 = torch.tensor([[1.0], [-2.0]], dtype=torch.float64)
    out = flow.sample(lambda x, tau: x, x0, steps, method)
    torch.testing.assert_close(out, x0 * growth(1.0 / steps) ** steps, atol=1e-12, rtol=0)


def test_time_dependent_field_is_integrated_at_the_right_times() -> None:
    """dx/dtau = tau: Euler gives sum_i i h^2 = (S - 1) / (2 S); midpoint and Heun are exact (1/2)."""
    x0 = torch.zeros(3, 1, dtype=torch.float64)
    steps = 4
    field = lambda x, tau: tau.double()[:, None].expand_as(x)  # noqa: E731
    torch.testing.assert_close(flow.sample(field, x0, steps, "euler"), x0 + (steps - 1) / (2 * steps))
    torch.testing.assert_close(flow.sample(field, x0, steps, "midpoint"), x0 + 0.5)
    torch.testing.assert_close(flow.sample(field, x0, steps, "heun"), x0 + 0.5)


def test_sample_on_grid_passes_the_grid_index() -> None:
    calls: list[tuple[int, float]] = []
    grid = flow.evaluation_times(3, "midpoint")

    def field(x: torch.Tensor, k: int, tau: torch.Tensor) -> torch.Tensor:
        calls.append((k, float(tau[0])))
        assert torch.all(tau == tau[0])
        return torch.zeros_like(x)

    flow.sample_on_grid(field, torch.zeros(2, 4, 3), 3, "midpoint")
    assert [k for k, _ in calls] == list(range(6))
    assert [t for _, t in calls] == pytest.approx(grid)


def test_state_dtype_is_kept() -> None:
    out = flow.sample(
        lambda x, tau: torch.ones_like(x, dtype=torch.float32), torch.zeros(2, 3, dtype=torch.float64)
    )
    assert out.dtype == torch.float64
    torch.testing.assert_close(out, torch.ones(2, 3, dtype=torch.float64))


def test_bad_solver_and_steps_are_errors() -> None:
    with pytest.raises(ValueError, match=r"head\.solver='rk4'.*euler, midpoint, heun"):
        flow.sample(lambda x, tau: x, torch.zeros(1, 3), 10, "rk4")
    with pytest.raises(ValueError, match=r"head\.steps=0"):
        flow.sample(lambda x, tau: x, torch.zeros(1, 3), 0)
    with pytest.raises(ValueError, match=r"taus must have shape \(10,\)"):
        flow.sample_on_grid(lambda x, k, tau: x, torch.zeros(1, 3), 10, "euler", taus=torch.zeros(5))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_sampler_makes_no_host_synchronisation_on_cuda() -> None:
    noise = torch.randn(4, 8, 3, device="cuda")
    c = torch.randn(4, 8, 3, device="cuda")
    taus = flow.time_grid(10, "heun", device="cuda")
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        out = flow.sample_on_grid(lambda x, k, tau: c - noise, noise, 10, "heun", taus=taus)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    torch.testing.assert_close(out, c, atol=1e-5, rtol=0)
