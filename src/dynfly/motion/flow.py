"""Flow matching on the straight path from noise to data, and fixed-step ODE samplers.

Convention (the paper's): ``tau = 0`` is noise ``Z``, ``tau = 1`` is data ``C``; ``X_tau = (1 - tau) Z + tau C``
and the target field is ``C - Z``. The samplers integrate ``dX/dtau = v(X, tau)`` from ``tau = 0`` in ``S`` equal
steps; they never read a tensor value on the host, so they can run inside a CUDA graph.

Two calling conventions:
- :func:`sample` calls ``velocity_fn(x, tau)``;
- :func:`sample_on_grid` calls ``velocity_fn(x, k, tau)`` where ``k`` indexes :func:`evaluation_times`, so a model
  can precompute everything that depends on the flow time only (e.g. time embeddings) once per grid.
``tau`` is always a float32 tensor ``[B]`` on the state's device.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from dynfly.errors import ConfigError

#: fixed-step solvers of :func:`sample` (velocity evaluations per step: euler 1, midpoint 2, heun 2).
SOLVERS: tuple[str, ...] = ("euler", "midpoint", "heun")
_EVALS_PER_STEP = {"euler": 1, "midpoint": 2, "heun": 2}


def interpolate(z: Tensor, c: Tensor, tau: Tensor) -> Tensor:
    """``X_tau = (1 - tau) z + tau c`` for ``z, c`` ``[B, ...]`` and ``tau`` ``[B]`` (broadcast over the rest)."""
    tau = _broadcast_time(tau, z)
    return (1.0 - tau) * z + tau * c


def target_field(z: Tensor, c: Tensor) -> Tensor:
    """The conditional flow-matching target ``u = c - z`` (constant along the straight path)."""
    return c - z


def check_solver(method: str, steps: int) -> None:
    """Raise a clear error for an unknown solver or a step count below 1."""
    if method not in SOLVERS:
        raise ConfigError(f"head.solver={method!r}: unknown; known solvers: {', '.join(SOLVERS)}")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"head.steps={steps!r}: the sampler needs an integer number of steps >= 1")


def evaluation_times(steps: int, method: str = "euler") -> list[float]:
    """Flow times of every velocity evaluation, in the order :func:`sample_on_grid` makes them.

    With ``h = 1 / S`` and ``tau_i = i h``: euler ``[tau_0, .., tau_{S-1}]``; midpoint ``tau_i, tau_i + h/2`` per
    step; heun ``tau_i, tau_i + h`` per step (the last evaluation is at ``tau = 1``).
    """
    check_solver(method, steps)
    h = 1.0 / steps
    times: list[float] = []
    for i in range(steps):
        tau = i * h
        if method == "euler":
            times.append(tau)
        elif method == "midpoint":
            times += [tau, tau + 0.5 * h]
        else:
            times += [tau, (i + 1) * h]
    return times


def time_grid(steps: int, method: str = "euler", device: torch.device | str | None = None) -> Tensor:
    """:func:`evaluation_times` as a float32 tensor ``[K]`` (``K = S`` for euler, ``2 S`` otherwise)."""
    return torch.tensor(evaluation_times(steps, method), dtype=torch.float32, device=device)


def sample_on_grid(
    velocity_fn: Callable[[Tensor, int, Tensor], Tensor],
    noise: Tensor,
    steps: int = 10,
    method: str = "euler",
    taus: Tensor | None = None,
) -> Tensor:
    """Integrate from ``noise`` ``[B, ...]`` at ``tau = 0`` to ``tau = 1``; ``velocity_fn(x, k, tau[B])``.

    ``taus``: the precomputed :func:`time_grid` on the state's device (pass it when capturing a CUDA graph, where
    no host-to-device copy may happen). The state keeps the dtype of ``noise``; velocities are cast to it.
    """
    check_solver(method, steps)
    if taus is None:
        taus = time_grid(steps, method, device=noise.device)
    expected = steps * _EVALS_PER_STEP[method]
    if taus.shape != (expected,):
        raise ValueError(f"sample_on_grid: taus must have shape ({expected},), got {tuple(taus.shape)}")
    batch = noise.shape[0]
    h = 1.0 / steps
    x = noise

    def vel(x_in: Tensor, k: int) -> Tensor:
        return velocity_fn(x_in, k, taus[k].expand(batch)).to(x.dtype)

    for i in range(steps):
        if method == "euler":
            x = x + h * vel(x, i)
        elif method == "midpoint":
            v0 = vel(x, 2 * i)
            x = x + h * vel(x + 0.5 * h * v0, 2 * i + 1)
        else:
            v0 = vel(x, 2 * i)
            v1 = vel(x + h * v0, 2 * i + 1)
            x = x + 0.5 * h * (v0 + v1)
    return x


def sample(
    velocity_fn: Callable[[Tensor, Tensor], Tensor],
    noise: Tensor,
    steps: int = 10,
    method: str = "euler",
) -> Tensor:
    """Integrate ``dX/dtau = velocity_fn(X, tau[B])`` from ``noise`` ``[B, ...]`` over ``tau`` in ``[0, 1]``."""
    return sample_on_grid(lambda x, _k, tau: velocity_fn(x, tau), noise, steps, method)


def _broadcast_time(tau: Tensor, like: Tensor) -> Tensor:
    """``tau`` ``[B]`` (or a scalar) reshaped to ``[B, 1, ..., 1]`` to broadcast against ``like`` ``[B, ...]``."""
    tau = torch.as_tensor(tau, dtype=like.dtype, device=like.device)
    return tau.reshape(tau.shape + (1,) * (like.dim() - tau.dim()))
