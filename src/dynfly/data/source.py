"""The data-source protocol: what the datamodule and the closed loop ask of a source of samples.

Split names are :data:`SPLITS`; ``test_unseen`` is reported as the union of ``unseen_map`` and ``unseen_object``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

from torch.utils.data import Dataset

from dynfly.data.episode import Episode
from dynfly.errors import ConfigError

SPLITS: tuple[str, ...] = ("train", "val", "test_seen", "unseen_map", "unseen_object")
EVAL_SPLITS: tuple[str, ...] = ("test_seen", "unseen_map", "unseen_object")


@runtime_checkable
class DataSource(Protocol):
    """A source of samples in the :mod:`dynfly.data.schema` layout.

    ``dataset(split, horizon, history, fraction)`` returns a map-style dataset; ``fraction`` < 1 keeps that share of
    the split's episodes, chosen deterministically by episode id (the paper's 25% low-data setting).
    ``episodes(split)`` lists the split's episodes (empty for sources without episodes, e.g. features).
    ``world()`` returns the closed-loop world (an object with ``rollout(policy, episodes, **cfg)``) or None when
    closed-loop evaluation is not possible for this source (real data needs its simulator).
    """

    name: str

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> Dataset: ...

    def episodes(self, split: str) -> list[Episode]: ...

    def world(self) -> Any | None: ...


def check_split(split: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLITS)}")
    return split


def check_splits(setting: str, names: Sequence[str]) -> list[str]:
    """``names`` as a list, every one of :data:`SPLITS`; a :class:`ConfigError` starting with ``setting`` (how the
    user wrote the list, e.g. ``eval.splits``) names the unknown ones."""
    unknown = [name for name in names if name not in SPLITS]
    if unknown:
        raise ConfigError(f"{setting}: unknown split(s) {unknown}; known: {', '.join(SPLITS)}")
    return list(names)


def _ranked(episode_ids: list[str]) -> list[str]:
    """The ids in the order of a hash that is stable across runs and machines."""
    import zlib

    return sorted(episode_ids, key=lambda e: (zlib.crc32(e.encode()), e))


def keep_fraction(episode_ids: list[str], fraction: float) -> set[str]:
    """The ids kept at ``fraction`` of the episodes: the lowest stable hashes, so 25% is a subset of 50%."""
    if not 0.0 < fraction <= 1.0:
        raise ConfigError(f"data.fraction must be in (0, 1], got {fraction}")
    ranked = _ranked(episode_ids)
    n = max(1, round(fraction * len(ranked))) if ranked else 0
    return set(ranked[:n])


def held_out(episode_ids: list[str], fraction: float) -> set[str]:
    """The ids held out of training at ``fraction``: ``round(fraction * n)`` of them, never all, taken from the
    highest stable hashes (the end of the ranking whose start :func:`keep_fraction` takes)."""
    if not 0.0 <= fraction < 1.0:
        raise ConfigError(f"data.source.val_holdout must be in [0, 1), got {fraction}")
    ranked = _ranked(episode_ids)
    n = min(round(fraction * len(ranked)), max(len(ranked) - 1, 0))
    return set(ranked[len(ranked) - n :]) if n else set()
