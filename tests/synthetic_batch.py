"""A tiny fixed synthetic batch cut from a hand-made episode (a curving path with random depth / semantics)."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import default_collate

from dynfly.data.episode import Episode, EpisodeDataset
from dynfly.geometry import yaw_to_quat


def make_episode(n_log: int = 160, size: tuple[int, int] = (16, 16), seed: int = 0) -> Episode:
    """A path that turns left then right (log frames 1 m apart), images every 5 log frames."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_log, dtype=np.float64)
    ref = np.stack([t, 12.0 * np.sin(t / 25.0), -10.0 - 2.0 * np.sin(t / 40.0)], axis=-1)
    yaw = np.arctan2(np.gradient(ref[:, 1]), np.gradient(ref[:, 0]))
    image_index = np.arange(0, n_log, 5)
    f = len(image_index)
    return Episode(
        episode_id="synthetic/0",
        map_name="synthetic",
        instruction="fly to the red car behind the tall building on your left",
        object_category="car",
        target_position=ref[-1],
        reference=ref,
        orientation=yaw_to_quat(yaw),
        image_index=image_index,
        depth=rng.integers(20, 255, (f, 5, *size), dtype=np.uint8),
        semantic=rng.integers(0, 6, (f, 5, *size), dtype=np.uint8),
    )


def make_batch(n: int = 32, size: tuple[int, int] = (16, 16), horizon: int = 7) -> dict[str, torch.Tensor]:
    ds = EpisodeDataset([make_episode(size=size)], horizon=horizon, history=4)
    return default_collate([ds[i % len(ds)] for i in range(n)])
