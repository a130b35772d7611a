"""Open-uniform clamped B-splines on a normalised time grid, and the pseudo control-point fit.

A trajectory of ``T`` waypoints ``Y`` ``[T, 3]`` is represented by ``N`` control points ``C`` ``[N, 3]`` through the
basis matrix ``Phi`` ``[T, N]``: ``Y = Phi @ C``. Row ``t`` of ``Phi`` holds the degree-``K`` basis functions
``N_{j,K}(u_t)`` at ``u_t = t / (T - 1)`` over the knot vector with the first and last knots repeated ``K + 1``
times and the interior knots uniform. Pseudo control-point labels are ``C* = Phi^+ Y*`` (minimum-norm when
``N > T``), or a regularised least-squares fit (``ridge``, ``smooth``). Batched tensors carry a leading ``B``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from dynfly.errors import ConfigError
from dynfly.motion.precision import float32_under_autocast

#: fitting methods of :func:`fitting_matrix`.
FIT_METHODS: tuple[str, ...] = ("pinv", "ridge", "smooth")


def resolve_degree(degree: int | str | None, n_ctrl: int) -> int:
    """The spline degree ``K`` for ``n_ctrl`` control points.

    ``"auto"`` (or ``None``) gives ``min(3, n_ctrl - 1)`` (cubic where possible). An explicit degree must satisfy
    ``1 <= degree <= n_ctrl - 1``: a clamped spline of degree K needs at least K + 1 control points.
    """
    _check_n_ctrl(n_ctrl)
    if degree is None or degree == "auto":
        return min(3, n_ctrl - 1)
    if isinstance(degree, str):
        if not degree.strip().isdigit():
            raise ConfigError(f"head.degree={degree!r}: expected 'auto' or a positive integer")
        degree = int(degree)
    if isinstance(degree, bool) or not isinstance(degree, int):
        raise ConfigError(f"head.degree={degree!r}: expected 'auto' or a positive integer")
    if degree < 1:
        raise ConfigError(f"head.degree={degree}: the degree must be at least 1")
    if degree >= n_ctrl:
        raise ConfigError(
            f"head.degree={degree} with head.n_ctrl={n_ctrl}: a clamped B-spline of degree K needs at least "
            f"K + 1 control points, so the degree must be at most n_ctrl - 1 = {n_ctrl - 1} (or 'auto')"
        )
    return degree


def knot_vector(n_ctrl: int, degree: int, dtype: torch.dtype = torch.float64) -> Tensor:
    """Open-uniform clamped knots ``[n_ctrl + degree + 1]`` on ``[0, 1]``.

    For 8 control points of degree 3: ``[0, 0, 0, 0, .2, .4, .6, .8, 1, 1, 1, 1]``.
    """
    _check_n_ctrl(n_ctrl)
    degree = resolve_degree(degree, n_ctrl)
    n_interior = n_ctrl - degree - 1
    interior = torch.arange(1, n_interior + 1, dtype=torch.float64) / (n_interior + 1)
    knots = torch.cat(
        [torch.zeros(degree + 1, dtype=torch.float64), interior, torch.ones(degree + 1, dtype=torch.float64)]
    )
    return knots.to(dtype)


def basis_matrix(
    n_ctrl: int, degree: int | str | None, horizon: int, dtype: torch.dtype = torch.float32
) -> Tensor:
    """The basis ``Phi`` ``[horizon, n_ctrl]`` evaluated at ``u_t = t / (horizon - 1)``.

    Cox-de Boor recursion in float64 on half-open knot spans, except that ``u = 1`` falls into the last
    non-empty span (so the last row is ``[0, ..., 0, 1]``, not zero). Rows are normalised to sum to 1
    (partition of unity, exact up to rounding).
    """
    _check_horizon(horizon)
    degree = resolve_degree(degree, n_ctrl)
    knots = knot_vector(n_ctrl, degree)
    u = torch.arange(horizon, dtype=torch.float64) / (horizon - 1)
    # degree 0: indicator of the span [xi_i, xi_{i+1}); the last non-empty span is closed at u = 1.
    n_spans = knots.numel() - 1
    left, right = knots[:-1], knots[1:]
    basis = ((u[:, None] >= left[None]) & (u[:, None] < right[None])).to(torch.float64)
    last_span = n_ctrl - 1  # knots[n_ctrl - 1] < knots[n_ctrl] = 1 for every clamped vector
    basis[u >= 1.0, :] = 0.0
    basis[u >= 1.0, last_span] = 1.0
    for k in range(1, degree + 1):
        n_funcs = n_spans - k
        nxt = torch.zeros(horizon, n_funcs, dtype=torch.float64)
        for i in range(n_funcs):
            den_left = knots[i + k] - knots[i]
            den_right = knots[i + k + 1] - knots[i + 1]
            if den_left > 0:
                nxt[:, i] += (u - knots[i]) / den_left * basis[:, i]
            if den_right > 0:
                nxt[:, i] += (knots[i + k + 1] - u) / den_right * basis[:, i + 1]
        basis = nxt
    basis = basis / basis.sum(dim=1, keepdim=True)
    return basis.to(dtype)


def fitting_matrix(basis: Tensor, method: str = "pinv", weight: float = 1e-3) -> Tensor:
    """The matrix ``F`` ``[n_ctrl, T]`` with pseudo-labels ``C* = F @ Y*`` for a basis ``[T, n_ctrl]``.

    ``pinv``: Moore-Penrose pseudo-inverse (least squares; minimum-norm control points when ``n_ctrl > T``).
    ``ridge``: Tikhonov, ``(Phi^T Phi + weight I)^-1 Phi^T``.
    ``smooth``: second-difference penalty on the control polygon, ``(Phi^T Phi + weight D^T D)^-1 Phi^T`` with
    ``D`` ``[n_ctrl - 2, n_ctrl]`` (positive definite for ``T >= 2``: only polygons linear in the index,
    ``c_j = a + b j``, escape ``D``; they decode to ``a + b g(u)`` with ``g`` strictly increasing, which vanishes
    on two or more samples only when ``a = b = 0``).
    Computed in float64, returned in the basis dtype.
    """
    if basis.dim() != 2:
        raise ValueError(f"fitting_matrix: basis must be [T, n_ctrl], got shape {tuple(basis.shape)}")
    if method not in FIT_METHODS:
        raise ConfigError(f"head.fit_method={method!r}: unknown; known methods: {', '.join(FIT_METHODS)}")
    phi = basis.detach().to(device="cpu", dtype=torch.float64)
    n_ctrl = phi.shape[1]
    if method == "pinv":
        fit = torch.linalg.pinv(phi)
    else:
        if not weight > 0:
            raise ConfigError(f"head.fit_weight={weight}: method {method!r} needs a positive weight")
        if method == "ridge":
            penalty = torch.eye(n_ctrl, dtype=torch.float64)
        else:
            diff = second_difference_matrix(n_ctrl)
            penalty = diff.T @ diff
        fit = torch.linalg.solve(phi.T @ phi + weight * penalty, phi.T)
    return fit.to(device=basis.device, dtype=basis.dtype)


def second_difference_matrix(n: int, dtype: torch.dtype = torch.float64) -> Tensor:
    """``D`` ``[max(n - 2, 0), n]`` with rows ``[.., 1, -2, 1, ..]``: ``D @ C`` are second differences."""
    rows = max(n - 2, 0)
    diff = torch.zeros(rows, n, dtype=dtype)
    for i in range(rows):
        diff[i, i], diff[i, i + 1], diff[i, i + 2] = 1.0, -2.0, 1.0
    return diff


def fit_control_points(
    waypoints: Tensor, basis: Tensor, method: str = "pinv", weight: float = 1e-3
) -> Tensor:
    """Pseudo control-point labels ``[B, n_ctrl, 3]`` of waypoints ``[B, T, 3]`` (one batched matmul).

    Heads that fit every step should precompute :func:`fitting_matrix` once and call :func:`apply_fit`.
    """
    return apply_fit(waypoints, fitting_matrix(basis, method, weight).to(waypoints.dtype))


@float32_under_autocast
def apply_fit(waypoints: Tensor, fit: Tensor) -> Tensor:
    """``fit`` ``[n_ctrl, T]`` applied to waypoints ``[B, T, 3]`` -> control points ``[B, n_ctrl, 3]`` in the
    waypoints' dtype (as :func:`decode` takes its basis to the control points').

    Under autocast: computed in (at least) float32 with autocast disabled (:mod:`dynfly.motion.precision`)."""
    if waypoints.shape[-2] != fit.shape[1]:
        raise ValueError(
            f"apply_fit: waypoints have T={waypoints.shape[-2]} steps, the basis expects {fit.shape[1]}"
        )
    return torch.matmul(fit.to(waypoints.dtype), waypoints)


@float32_under_autocast
def decode(ctrl: Tensor, basis: Tensor) -> Tensor:
    """Control points ``[B, n_ctrl, 3]`` -> waypoints ``[B, T, 3]`` through the basis ``[T, n_ctrl]``.

    Under autocast: computed in (at least) float32 with autocast disabled (a bf16 decode rounds positions by
    centimetres), so the waypoints are float32 there; elsewhere in ``ctrl``'s dtype."""
    if ctrl.shape[-2] != basis.shape[1]:
        raise ValueError(
            f"decode: {ctrl.shape[-2]} control points given, the basis has n_ctrl={basis.shape[1]}"
        )
    return torch.matmul(basis.to(ctrl.dtype), ctrl)


def _check_n_ctrl(n_ctrl: int) -> None:
    if isinstance(n_ctrl, bool) or not isinstance(n_ctrl, int) or n_ctrl < 2:
        raise ConfigError(
            f"head.n_ctrl={n_ctrl!r}: a B-spline needs an integer number of control points >= 2"
        )


def _check_horizon(horizon: int) -> None:
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 2:
        raise ConfigError(
            f"horizon={horizon!r}: the basis needs an integer horizon T >= 2 (u_t = t / (T - 1))"
        )
