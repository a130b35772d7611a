"""Value checks of WorldConfig's cache key and validation, and of EmbeddedSource passing settings through."""

from __future__ import annotations

import dataclasses

import pytest

from dynfly.errors import ConfigError
from dynfly.sim import source
from dynfly.sim.config import WorldConfig
from dynfly.sim.source import EmbeddedSource


@pytest.mark.parametrize(
    "change",
    [{"drone_radius": 1.0}, {"stop_distance": 12.0}, {"block": (40.0, 60.0)}],
    ids=["drone_radius", "stop_distance", "block"],
)
def test_key_changes_with_setting(change: dict) -> None:
    """Guards a setting left out of the cache key (a changed world served from the old cache)."""
    default = WorldConfig()
    changed = dataclasses.replace(default, **change)
    assert changed.key() != default.key()
    name = next(iter(change))
    assert changed.key()[name] != default.key()[name]


def test_no_unseen_maps_is_rejected() -> None:
    """Guards unseen_maps=0 passing validation (an empty unseen_map split)."""
    with pytest.raises(ConfigError, match="unseen_maps"):
        WorldConfig.from_settings(n_maps=3, unseen_maps=0)


def test_narrow_street_is_rejected() -> None:
    """Guards the minimum street width check (4 * drone_radius + 6 m) being dropped or loosened."""
    with pytest.raises(ConfigError, match="street"):
        WorldConfig.from_settings(street=(7, 9))


class _Stop(Exception):
    pass


def test_generate_passes_block_and_street(monkeypatch: pytest.MonkeyPatch) -> None:
    """Guards generate() calling generate_city without the configured block / street sizes."""
    calls: list[tuple] = []

    def spy(*args: object, **kwargs: object) -> None:
        calls.append((args, kwargs))
        raise _Stop

    monkeypatch.setattr(source, "generate_city", spy)
    config = WorldConfig.from_settings(block=(60, 70), street=(14, 16))
    with pytest.raises(_Stop):
        source.generate(config)
    args, kwargs = calls[0]
    passed = list(args) + list(kwargs.values())
    assert (60.0, 70.0) in passed
    assert (14.0, 16.0) in passed


def test_world_uses_drone_radius(tmp_path) -> None:
    """Guards EmbeddedSource.world() ignoring drone_radius (the default 0.5 m used for collisions)."""
    src = EmbeddedSource(tmp_path, drone_radius=1.0, progress=False)
    src._cities, src._splits = [], {}  # nothing generated: the world needs no cities for this check
    assert src.world().drone_radius == 1.0
