"""Small path helpers shared by the navigation and quality metrics (numpy, world frame, metres)."""

from __future__ import annotations

from typing import Any

import numpy as np


def as_points(x: Any, name: str, *, allow_empty: bool = False) -> np.ndarray:
    """``x`` as a float64 ``[N, 3]`` array; a clear error names ``name`` when the shape or values are wrong."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[0] == 0 and allow_empty:
        return arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must be an [N, 3] array of positions, got shape {arr.shape}")
    if arr.shape[0] == 0 and not allow_empty:
        raise ValueError(f"{name} is empty; at least one position is needed")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or Inf")
    return arr


def dedupe_consecutive(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """``points`` [N, 3] without consecutive repeats (a point within ``tol`` metres of its predecessor is dropped)."""
    if len(points) <= 1:
        return points
    moved = np.linalg.norm(np.diff(points, axis=0), axis=1) > tol
    return points[np.concatenate([[True], moved])]


def path_length(points: np.ndarray) -> float:
    """Sum of the segment lengths of a polyline ``[N, 3]`` (0 for fewer than two points)."""
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
