"""Hand-built episode logs shared by the metric tests (a straight 100 m reference along north)."""

from __future__ import annotations

import numpy as np

from dynfly.types import EpisodeLog

TARGET = np.array([100.0, 0.0, 0.0])


def line(x0: float, x1: float, y: float = 0.0) -> np.ndarray:
    """Points every 1 m from (x0, y, 0) to (x1, y, 0), both ends included."""
    xs = np.arange(x0, x1 + 0.5) if x1 >= x0 else np.arange(x0, x1 - 0.5, -1.0)
    return np.stack([xs, np.full_like(xs, y), np.zeros_like(xs)], axis=1)


REFERENCE = line(0, 100)  # 101 points, length 100 m


def make_log(
    flown: np.ndarray,
    *,
    stopped: bool,
    end_reason: str,
    commanded: np.ndarray | None = None,
    split: str = "test_seen",
    difficulty: str = "easy",
    episode_id: str = "ep",
) -> EpisodeLog:
    return EpisodeLog(
        episode_id=episode_id,
        split=split,
        difficulty=difficulty,
        reference=REFERENCE,
        target_position=TARGET,
        flown=flown,
        commanded=flown[5::5] if commanded is None else commanded,
        stopped=stopped,
        end_reason=end_reason,
        steps=max(1, len(flown) // 5),
    )


def reduce_like_ddp(metrics: list) -> dict:
    """What ``Metric.sync`` computes across processes: each state gathered ([P, ...]) then reduced by its
    declared ``dist_reduce_fx``; the first metric is loaded with the result and computed."""
    import torch

    first = metrics[0]
    for name, reduce in first._reductions.items():
        gathered = torch.stack([getattr(m, name) for m in metrics])
        setattr(first, name, reduce(gathered))
    return first.compute()
