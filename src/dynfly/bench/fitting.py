"""Section 4: pseudo-label fitting over a whole training split, batched, against per-trajectory scipy fits.

Ours: :func:`dynfly.motion.bspline.fit_control_points` on ``[B, T, 3]`` (one pseudo-inverse, one batched matmul).
Peer: what a per-trajectory pipeline does, ``BSpline.design_matrix`` + ``scipy.linalg.lstsq`` (minimum-norm,
the same labels as the pseudo-inverse) per trajectory, timed on a subset and extrapolated per trajectory.
"""

from __future__ import annotations

import numpy as np
import torch

from dynfly.bench.report import Row, skipped, speedup_row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure

try:  # the peer; the section is reported as skipped without it
    from scipy.interpolate import BSpline
    from scipy.linalg import lstsq
except ImportError:  # pragma: no cover - scipy comes with the dev extras
    BSpline = lstsq = None

SECTION = "4 pseudo-labels"
TARGET = 100.0


def scipy_fit(waypoints: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """Control points ``[n_ctrl, 3]`` of one trajectory ``[T, 3]``: its design matrix built and solved by scipy
    (the knots, shared by every trajectory, are the caller's: no dynfly or import work inside the timed loop)."""
    horizon = waypoints.shape[0]
    u = np.arange(horizon) / (horizon - 1)
    phi = BSpline.design_matrix(u, knots, degree).toarray()
    return lstsq(phi, waypoints)[0]


def run(s: BenchSettings) -> list[Row]:
    from dynfly.motion.bspline import basis_matrix, fit_control_points, knot_vector, resolve_degree

    if BSpline is None:
        return [skipped(SECTION, "fit whole split vs scipy", "traj/s", "scipy is not installed", TARGET)]
    degree = resolve_degree("auto", s.n_ctrl)
    knots = knot_vector(s.n_ctrl, degree).numpy().astype(np.float64)
    rng = np.random.default_rng(0)
    n = s.fit_trajectories
    steps = rng.normal(size=(n, s.horizon, 3)).astype(np.float32)
    waypoints = torch.from_numpy(np.cumsum(steps, axis=1))

    def ours() -> torch.Tensor:
        return fit_control_points(waypoints, basis_matrix(s.n_ctrl, degree, s.horizon))

    t_ours = measure(ours, repeats=s.repeats, warmup=1)
    k = min(s.fit_scipy_subset, n)
    subset = waypoints[:k].numpy().astype(np.float64)
    t_peer = measure(lambda: [scipy_fit(y, knots, degree) for y in subset], repeats=s.repeats, warmup=1)
    reference = np.stack([scipy_fit(y, knots, degree) for y in subset])
    err = float(np.abs(ours()[:k].double().numpy() - reference).max())
    return [
        speedup_row(
            SECTION,
            f"fit {n} trajectories [T={s.horizon},3] -> {s.n_ctrl} ctrl",
            n / t_ours.seconds,
            "scipy lstsq per trajectory",
            k / t_peer.seconds,
            "traj/s",
            TARGET,
            details={
                "ours_ms_whole_split": t_ours.seconds * 1e3,
                "scipy_s_whole_split_extrapolated": t_peer.seconds / k * n,
                "scipy_subset": k,
                "max_abs_diff_vs_scipy_m": err,
            },
        )
    ]
