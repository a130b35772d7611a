"""The embedded world's generator settings, validated; their canonical dict keys the on-disk cache."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

from dynfly.data.source import SPLITS
from dynfly.errors import ConfigError
from dynfly.sim.catalog import CATEGORY_NAMES

DEFAULT_EPISODES: dict[str, int] = {
    "train": 120,
    "val": 40,
    "test_seen": 40,
    "unseen_map": 40,
    "unseen_object": 40,
}
GENERATOR_VERSION = 2  # bump when generated content changes for the same settings


def map_names(n_maps: int) -> list[str]:
    return [f"Town{k + 1:02d}" for k in range(n_maps)]


@dataclass(frozen=True)
class WorldConfig:
    """Settings of the generated benchmark (lengths in metres).

    ``unseen_maps``: how many of the ``n_maps`` maps (the last ones) are held out for ``unseen_map``;
    ``unseen_categories``: object categories held out for ``unseen_object``;
    ``path_length``: (min, max) reference path length; ``block`` / ``street``: (min, max) block side and street width.
    """

    seed: int = 0
    n_maps: int = 8
    unseen_maps: int = 2
    unseen_categories: tuple[str, ...] = ("statue", "fountain", "tent")
    map_size: float = 480.0
    path_length: tuple[float, float] = (80.0, 500.0)
    episodes: dict[str, int] = field(default_factory=lambda: dict(DEFAULT_EPISODES))
    resolution: int = 16
    block: tuple[float, float] = (35.0, 55.0)
    street: tuple[float, float] = (12.0, 18.0)
    stop_distance: float = 18.0
    drone_radius: float = 0.5
    version: int = GENERATOR_VERSION

    @classmethod
    def from_settings(cls, **settings) -> WorldConfig:
        """Builds from plain or OmegaConf values (lists / mappings are converted), then validates."""
        conv = {}
        for key, value in settings.items():
            if isinstance(value, Mapping):
                value = {str(k): v for k, v in value.items()}
            elif isinstance(value, Sequence) and not isinstance(value, str):
                value = tuple(value)
            conv[key] = value
        if conv.get("episodes", 0) is None:
            conv.pop("episodes")
        config = cls(**conv)
        config.validate()
        return config

    def validate(self) -> None:
        """Raises ValueError naming the offending setting."""

        def fail(setting: str, value, why: str) -> None:
            raise ConfigError(f"data.source.{setting}={value!r}: {why}")

        if self.n_maps < 2:
            fail("n_maps", self.n_maps, "need at least 2 maps (one seen, one unseen)")
        if not 1 <= self.unseen_maps < self.n_maps:
            fail("unseen_maps", self.unseen_maps, f"must be in [1, n_maps - 1] = [1, {self.n_maps - 1}]")
        unknown = [c for c in self.unseen_categories if c not in CATEGORY_NAMES]
        if unknown:
            fail(
                "unseen_categories",
                list(self.unseen_categories),
                f"unknown {unknown}; known: {list(CATEGORY_NAMES)}",
            )
        if not 1 <= len(set(self.unseen_categories)) < len(CATEGORY_NAMES):
            fail(
                "unseen_categories",
                list(self.unseen_categories),
                "hold out at least one and not every category",
            )
        lo, hi = (float(v) for v in self.path_length) if len(self.path_length) == 2 else (math.nan, math.nan)
        if not 20.0 <= lo < hi:
            fail("path_length", list(self.path_length), "must be [min, max] with 20 <= min < max (metres)")
        for name, pair in (("block", self.block), ("street", self.street)):
            if len(pair) != 2 or not 0 < pair[0] <= pair[1]:
                fail(name, list(pair), "must be [min, max] with 0 < min <= max (metres)")
        reach = (
            0.8 * self.map_size * math.sqrt(2.0)
        )  # longest start-to-target distance the map offers, with margins
        if hi / 1.3 > reach or self.map_size < 2 * self.block[1] + 3 * self.street[1]:
            fail(
                "map_size",
                self.map_size,
                f"too small for path_length max {hi:g} m (needs map_size >= {hi / 1.3 / (0.8 * math.sqrt(2)):.0f})"
                f" and for two blocks of {self.block[1]:g} m between streets",
            )
        if set(self.episodes) - set(SPLITS):
            fail(
                "episodes",
                dict(self.episodes),
                f"unknown split(s) {sorted(set(self.episodes) - set(SPLITS))}",
            )
        for split in SPLITS:
            n = self.episodes.get(split, 0)
            if not isinstance(n, int) or isinstance(n, bool) or n < 1:
                fail(f"episodes.{split}", n, "every split needs a positive integer number of episodes")
        if isinstance(self.resolution, bool) or not isinstance(self.resolution, int) or self.resolution < 2:
            fail("resolution", self.resolution, "views need an integer of at least 2 pixels a side")
        if self.street[0] < 4 * self.drone_radius + 6.0:
            fail("street", list(self.street), "streets narrower than ~8 m leave no free flight corridor")
        if self.stop_distance <= 0:
            fail("stop_distance", self.stop_distance, "must be positive")

    def key(self) -> dict:
        """Canonical plain dict of every setting (what the cache hash covers)."""
        d = asdict(self)
        d["unseen_categories"] = sorted(self.unseen_categories)
        d["episodes"] = {s: int(self.episodes[s]) for s in SPLITS}
        return d

    @property
    def seen_maps(self) -> list[str]:
        return map_names(self.n_maps)[: self.n_maps - self.unseen_maps]

    @property
    def held_out_maps(self) -> list[str]:
        return map_names(self.n_maps)[self.n_maps - self.unseen_maps :]
