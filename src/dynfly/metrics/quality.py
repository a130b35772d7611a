"""Trajectory quality of flown paths (the DynFly paper's SmoothMean / SmoothVar / TurnMean / TurnVar).

Over one path ``p`` [N, 3] (world frame, metres, consecutive duplicates removed first, since a repeated point
has no direction):

- smoothness: ``a_i = p[i+2] - 2 p[i+1] + p[i]``; SmoothMean / SmoothVar are the mean / variance of ``|a_i|``;
- turning: ``theta_i = arccos(clip(d_i . d_{i+1} / ((|d_i| + eps)(|d_{i+1}| + eps)), -1, 1))`` with
  ``d_i = p[i+1] - p[i]``; TurnMean / TurnVar are the mean / variance of ``theta_i`` (radians).

Variances are population variances (``ddof=0``). Aggregation over episodes: each metric is computed PER EPISODE
and then averaged over episodes, so every episode weighs the same whatever its length (like SR or NE).
A path with fewer than three distinct points has no second difference: its values are NaN and it is left out
of the episode average (``TrajectoryQuality`` counts only episodes with values).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from dynfly.metrics.episode_mean import EpisodeMean
from dynfly.metrics.names import QUALITY_METRICS
from dynfly.metrics.paths import as_points, dedupe_consecutive
from dynfly.types import EpisodeLog

# Guards zero-length steps; on a straight path with 1 m steps it adds 2 sqrt(eps) ~ 6.3e-5 rad to each angle.
TURN_EPS: float = 1e-9
#: a step this short or shorter (metres) repeats its point, which :func:`path_quality` removes first
REPEAT_TOL: float = 1e-9


def path_quality(points: Any, eps: float = TURN_EPS) -> dict[str, float]:
    """SmoothMean, SmoothVar, TurnMean, TurnVar of one path ``points`` [N, 3]; NaN for < 3 distinct points."""
    p = dedupe_consecutive(as_points(points, "path"), REPEAT_TOL)
    if len(p) < 3:
        return {name: float("nan") for name in QUALITY_METRICS}
    second = np.linalg.norm(p[2:] - 2.0 * p[1:-1] + p[:-2], axis=1)
    d = np.diff(p, axis=0)
    norms = np.linalg.norm(d, axis=1)
    cosine = (d[:-1] * d[1:]).sum(axis=1) / ((norms[:-1] + eps) * (norms[1:] + eps))
    theta = np.arccos(np.clip(cosine, -1.0, 1.0))
    return {
        "SmoothMean": float(second.mean()),
        "SmoothVar": float(second.var()),
        "TurnMean": float(theta.mean()),
        "TurnVar": float(theta.var()),
    }


def batch_quality(points: torch.Tensor, eps: float = TURN_EPS) -> dict[str, torch.Tensor]:
    """The four quality values of each of B equal-length paths ``points`` [B, T, 3] -> ``{metric: [B]}`` float64,
    the values :func:`path_quality` gives each path: vectorised for paths without a repeated point (predicted
    waypoints, as a rule), :func:`path_quality`'s own for the few with one (a plan that stops repeats its last
    point; its zero-length step would otherwise count as a 90-degree turn). NaN for a path with fewer than three
    distinct points (every path when T < 3), and NaN values propagate."""
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"batch_quality expects paths [B, T, 3], got shape {tuple(points.shape)}")
    p = points.detach().double()
    if p.shape[1] < 3:
        return {name: torch.full(p.shape[:1], float("nan"), dtype=torch.float64) for name in QUALITY_METRICS}
    second = torch.linalg.vector_norm(p[:, 2:] - 2.0 * p[:, 1:-1] + p[:, :-2], dim=-1)  # [B, T-2]
    d = p[:, 1:] - p[:, :-1]
    norms = torch.linalg.vector_norm(d, dim=-1)  # [B, T-1]
    cosine = (d[:, :-1] * d[:, 1:]).sum(-1) / ((norms[:, :-1] + eps) * (norms[:, 1:] + eps))
    theta = torch.arccos(cosine.clamp(-1.0, 1.0))
    values = {
        "SmoothMean": second.mean(1),
        "SmoothVar": second.var(1, unbiased=False),
        "TurnMean": theta.mean(1),
        "TurnVar": theta.var(1, unbiased=False),
    }
    repeats = (norms <= REPEAT_TOL).any(1) & torch.isfinite(p).all(2).all(1)  # [B]
    for b in torch.nonzero(repeats).flatten().tolist():
        for name, value in path_quality(p[b].cpu().numpy(), eps).items():
            values[name][b] = value
    return values


def distinct_points(points: torch.Tensor) -> torch.Tensor:
    """The number of points of each path ``points`` [B, T, 3] left once consecutive repeats are removed -> [B]
    (a step with a NaN counts as a move, so a non-finite path keeps its NaN values in an average)."""
    steps = torch.linalg.vector_norm(points[:, 1:] - points[:, :-1], dim=-1)
    return 1 + (~(steps <= REPEAT_TOL)).sum(1)


def _flown(log: EpisodeLog) -> np.ndarray:
    """``log.flown`` as ``[N, 3]`` points, an error naming the episode when they are not."""
    return as_points(log.flown, f"EpisodeLog {log.episode_id!r}: flown")


def quality_values(logs: Sequence[EpisodeLog]) -> dict[str, np.ndarray]:
    """Per-episode quality of each log's ``flown`` path -> ``{metric: [E] float64}`` (NaN where undefined)."""
    rows = [path_quality(_flown(log)) for log in logs]
    return {name: np.array([r[name] for r in rows], dtype=np.float64) for name in QUALITY_METRICS}


class TrajectoryQuality(EpisodeMean):
    """Episode-averaged SmoothMean, SmoothVar, TurnMean, TurnVar.

    ``update`` takes episode logs (their ``flown`` paths), plain paths ``[N, 3]`` (one, or a sequence), or a batch
    of predicted waypoints ``[B, T, 3]`` (vectorised by :func:`batch_quality`). States are sums of the
    per-episode values and the count of episodes that have values (``dist_reduce_fx="sum"``). ``compute``
    returns ``{metric: scalar tensor}``; NaN when no episode had three distinct points.
    """

    higher_is_better = False

    def __init__(self, eps: float = TURN_EPS, **kwargs) -> None:
        super().__init__(QUALITY_METRICS, **kwargs)
        self.eps = float(eps)

    def update(self, paths: Sequence[EpisodeLog | Any] | torch.Tensor) -> None:
        if isinstance(paths, torch.Tensor) and paths.ndim == 3:  # a batch of predicted waypoints [B, T, 3]
            values = batch_quality(paths, self.eps)
            defined = distinct_points(paths.detach()) >= 3  # [B]
            self.accumulate(
                {name: values[name][defined].sum() for name in QUALITY_METRICS}, int(defined.sum())
            )
            return
        if isinstance(paths, torch.Tensor | np.ndarray) and paths.ndim == 2:  # one path [N, 3]
            paths = [paths]
        rows = [path_quality(_flown(p) if isinstance(p, EpisodeLog) else p, self.eps) for p in paths]
        rows = [r for r in rows if not np.isnan(r["SmoothMean"])]
        self.accumulate({name: sum(r[name] for r in rows) for name in QUALITY_METRICS}, len(rows))
