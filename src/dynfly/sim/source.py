"""The embedded benchmark as a :class:`~dynfly.data.source.DataSource`: cities, episodes and their rendered views,
generated once per configuration and cached on disk, plus the closed-loop world over the same cities.

Splits (OpenUAV's rules): ``train``, ``val`` and ``test_seen`` fly to objects of seen categories in seen maps;
``unseen_map`` to objects of seen categories in the held-out maps; ``unseen_object`` to objects of the held-out
categories in seen maps.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping, Sequence

import numpy as np

from dynfly.checks import count
from dynfly.console import progress_bar
from dynfly.data.cache import ArrayCache
from dynfly.data.episode import Episode, EpisodeDataset
from dynfly.data.source import SPLITS, check_split, keep_fraction
from dynfly.errors import ConfigError
from dynfly.sim.catalog import CATEGORY_NAMES, category_index
from dynfly.sim.city import City, generate_city
from dynfly.sim.config import WorldConfig, map_names
from dynfly.sim.episodes import render, sample_episode
from dynfly.sim.planner import Planner
from dynfly.sim.render import Renderer
from dynfly.sim.rollout import ClosedLoopWorld
from dynfly.sim.storage import arrays_to_cities, arrays_to_episodes, cities_to_arrays, episodes_to_arrays

log = logging.getLogger(__name__)


def generate(config: WorldConfig, progress: bool = False) -> tuple[list[City], dict[str, list[Episode]]]:
    """Every city and every split's rendered episodes of ``config`` (deterministic in ``config.seed``)."""
    names = map_names(config.n_maps)
    cities = [
        generate_city(n, config.map_size, [config.seed, 1000 + k], config.block, config.street)
        for k, n in enumerate(names)
    ]
    by_name = {c.name: c for c in cities}
    planners = {c.name: Planner(c.boxes, c.size) for c in cities}
    held_out = [category_index(c) for c in config.unseen_categories]
    seen = [k for k in range(len(CATEGORY_NAMES)) if k not in held_out]
    plan = {
        "train": (config.seen_maps, seen),
        "val": (config.seen_maps, seen),
        "test_seen": (config.seen_maps, seen),
        "unseen_map": (config.held_out_maps, seen),
        "unseen_object": (config.seen_maps, held_out),
    }
    renderer = Renderer(config.resolution)
    splits: dict[str, list[Episode]] = {}
    with progress_bar("embedded world", progress) as bar:
        for s_idx, split in enumerate(SPLITS):
            maps, categories = plan[split]
            n = config.episodes[split]
            task = bar.add_task(split, total=n)
            episodes = []
            for k in range(n):
                city = by_name[maps[k % len(maps)]]
                rng = np.random.default_rng([config.seed, s_idx, k])
                ep = sample_episode(
                    city,
                    planners[city.name],
                    categories,
                    config.path_length,
                    rng,
                    f"{split}-{city.name}-{k:05d}",
                    config.stop_distance,
                    config.drone_radius,
                )
                if ep is None:
                    raise ConfigError(
                        f"data.source: no valid episode {k} of split {split!r} in map {city.name} "
                        f"(path_length={list(config.path_length)}, map_size={config.map_size}); widen path_length "
                        "or enlarge map_size"
                    )
                episodes.append(ep)
                bar.advance(task)
            for name in maps:
                render([e for e in episodes if e.map_name == name], by_name[name], renderer)
            splits[split] = episodes
    return cities, splits


class EmbeddedSource:
    """The embedded OpenUAV-like benchmark, cached under ``root`` (see :class:`~dynfly.sim.config.WorldConfig`
    for the generator settings). Nothing is generated or read until a split, the world or the cities are asked for.

    ``instruction_length`` / ``vocab``: the tokenizer's settings (not part of the cache key).
    """

    name = "embedded"

    def __init__(
        self,
        root: str | os.PathLike,
        seed: int = 0,
        n_maps: int = 8,
        unseen_maps: int = 2,
        unseen_categories: Sequence[str] = ("statue", "fountain", "tent"),
        map_size: float = 480.0,
        path_length: Sequence[float] = (80.0, 500.0),
        episodes: Mapping[str, int] | None = None,
        resolution: int = 16,
        block: Sequence[float] = (35.0, 55.0),
        street: Sequence[float] = (12.0, 18.0),
        stop_distance: float = 18.0,
        drone_radius: float = 0.5,
        progress: bool = True,
        instruction_length: int = 48,
        vocab: int = 1024,
    ) -> None:
        self.config = WorldConfig.from_settings(
            seed=int(seed),
            n_maps=int(n_maps),
            unseen_maps=int(unseen_maps),
            unseen_categories=tuple(str(c) for c in unseen_categories),
            map_size=float(map_size),
            path_length=tuple(float(v) for v in path_length),
            episodes=None if episodes is None else {str(k): v for k, v in dict(episodes).items()},
            resolution=resolution,
            block=tuple(float(v) for v in block),
            street=tuple(float(v) for v in street),
            stop_distance=float(stop_distance),
            drone_radius=float(drone_radius),
        )
        self.cache = ArrayCache(root, self.config.key(), prefix="embedded")
        self.progress = progress
        self.instruction_length = count("data.source.instruction_length", instruction_length, 1)
        self.vocab = count("data.source.vocab", vocab, 2)  # word ids 1..vocab-1, 0 pads
        self._cities: list[City] | None = None
        self._splits: dict[str, list[Episode]] | None = None
        self.generation_seconds: float | None = None

    def _build(self):
        start = time.perf_counter()
        cities, splits = generate(self.config, self.progress)
        arrays = cities_to_arrays(cities)
        for split, eps in splits.items():
            arrays.update(episodes_to_arrays(eps, split))
        self.generation_seconds = time.perf_counter() - start
        counts = {s: len(e) for s, e in splits.items()}
        counts["frames"] = int(sum(e.n_frames for eps in splits.values() for e in eps))
        log.info("generated the embedded world in %.1f s: %s", self.generation_seconds, counts)
        return arrays, counts

    def _load(self) -> None:
        if self._splits is not None:
            return
        arrays = self.cache.load_or_build(self._build)
        self._cities = arrays_to_cities(arrays)
        source = str(self.cache.data_path)
        self._splits = {s: arrays_to_episodes(arrays, s, source) for s in SPLITS}

    def episodes(self, split: str) -> list[Episode]:
        check_split(split)
        self._load()
        assert self._splits is not None
        return self._splits[split]

    def cities(self) -> dict[str, City]:
        self._load()
        assert self._cities is not None
        return {c.name: c for c in self._cities}

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> EpisodeDataset:
        """One sample per (episode, image frame but the last) of the split's kept episodes."""
        episodes = self.episodes(split)
        kept = keep_fraction([e.episode_id for e in episodes], fraction)  # also checks 0 < fraction <= 1
        if len(kept) < len(episodes):
            episodes = [e for e in episodes if e.episode_id in kept]
        return EpisodeDataset(episodes, horizon, history, self.instruction_length, self.vocab)

    def world(self) -> ClosedLoopWorld:
        """The closed-loop world over this source's cities."""
        return ClosedLoopWorld(
            self.cities(),
            resolution=self.config.resolution,
            drone_radius=self.config.drone_radius,
            instruction_length=self.instruction_length,
            vocab=self.vocab,
        )
