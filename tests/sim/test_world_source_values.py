"""The embedded world's settings and splits by value: every setting keys the cache and reaches the generator,
each split's episodes take its maps in turn and differ from the other splits', the stored arrays give back
exactly what was stored, and the lockstep's diverging count."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.data.cache import ArrayCache
from dynfly.data.episode import Episode, instruction_features
from dynfly.data.source import SPLITS, keep_fraction
from dynfly.data.text import tokenize
from dynfly.errors import ConfigError
from dynfly.sim import source
from dynfly.sim.city import City
from dynfly.sim.config import WorldConfig
from dynfly.sim.episodes import sample_episode
from dynfly.sim.lockstep import END_REASONS, RUNNING, ChunkState
from dynfly.sim.source import EmbeddedSource
from dynfly.sim.storage import arrays_to_cities, arrays_to_episodes, cities_to_arrays, episodes_to_arrays

#: a changed value of every WorldConfig field
CHANGED = {
    "seed": 1,
    "n_maps": 9,
    "unseen_maps": 3,
    "unseen_categories": ("statue", "tent"),
    "map_size": 500.0,
    "path_length": (80.0, 400.0),
    "episodes": {"train": 121, "val": 40, "test_seen": 40, "unseen_map": 40, "unseen_object": 40},
    "resolution": 32,
    "block": (35.0, 56.0),
    "street": (12.0, 19.0),
    "stop_distance": 12.0,
    "drone_radius": 1.0,
    "version": WorldConfig().version + 1,
}

#: valid settings of EmbeddedSource, none of them its default
SETTINGS = {
    "seed": 3,
    "n_maps": 5,
    "unseen_maps": 2,
    "unseen_categories": ("tent",),
    "map_size": 300.0,
    "path_length": (60.0, 300.0),
    "episodes": {"train": 5, "val": 2, "test_seen": 3, "unseen_map": 2, "unseen_object": 2},
    "resolution": 12,
    "block": (30.0, 50.0),
    "street": (10.0, 16.0),
    "stop_distance": 12.0,
    "drone_radius": 0.75,
}


def _source_settings(config: WorldConfig) -> dict:
    """The EmbeddedSource arguments that rebuild ``config``."""
    settings = dataclasses.asdict(config)
    settings.pop("version")
    return settings


def test_the_changed_values_cover_every_setting() -> None:
    """The table of changed values names every field of WorldConfig, so the key test below sees each one."""
    assert set(CHANGED) == {f.name for f in dataclasses.fields(WorldConfig)}


@pytest.mark.parametrize("name", list(CHANGED))
def test_every_setting_changes_the_cache_key_and_folder(name: str, tmp_path: Path) -> None:
    """A world generated with any one setting changed lives under another cache key and folder (a setting left
    out of the key would serve the old world)."""
    default = WorldConfig()
    changed = dataclasses.replace(default, **{name: CHANGED[name]})
    assert changed.key()[name] != default.key()[name]
    assert (
        ArrayCache(tmp_path, changed.key(), "embedded").dir
        != ArrayCache(tmp_path, default.key(), "embedded").dir
    )


def test_the_source_passes_every_setting_to_its_config(tmp_path: Path) -> None:
    """Each EmbeddedSource argument arrives in its WorldConfig (and so in the cache key) with its value; nothing
    is generated on construction."""
    src = EmbeddedSource(tmp_path, progress=False, **SETTINGS)
    assert _source_settings(src.config) == SETTINGS
    assert src.cache.hash == ArrayCache(tmp_path, WorldConfig.from_settings(**SETTINGS).key()).hash
    assert not any(tmp_path.iterdir())


def test_a_zero_stop_distance_is_named() -> None:
    """A stop distance of 0 m (no episode could ever stop) is refused, naming the setting."""
    with pytest.raises(ConfigError, match=r"data\.source\.stop_distance=0\.0"):
        WorldConfig.from_settings(stop_distance=0.0)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"block": (35.0,)}, r"data\.source\.block=\[35\.0\]: must be \[min, max\]"),
        ({"street": (12.0,)}, r"data\.source\.street=\[12\.0\]: must be \[min, max\]"),
        ({"block": (50.0, 40.0)}, r"data\.source\.block=\[50\.0, 40\.0\]: must be \[min, max\] with 0 < min"),
        ({"resolution": 2.5}, r"data\.source\.resolution=2\.5: views need an integer"),
    ],
)
def test_a_malformed_block_street_or_resolution_is_named(settings: dict, message: str) -> None:
    """A one-number block or street range was an IndexError of the map-size check, a fractional resolution was
    accepted: each is refused naming its setting, from the config and from the source alike."""
    with pytest.raises(ConfigError, match=message):
        WorldConfig.from_settings(**settings)
    with pytest.raises(ConfigError, match=message):
        EmbeddedSource("unused", progress=False, **settings)


@pytest.mark.parametrize(("setting", "value", "least"), [("vocab", 1, 2), ("instruction_length", 0, 1)])
def test_a_tokenizer_setting_too_small_is_named(setting: str, value: int, least: int) -> None:
    """A vocabulary of 1 has no word id besides padding (it divided by zero when the dataset was built)."""
    with pytest.raises(
        ConfigError, match=rf"data\.source\.{setting}={value}: expected an integer >= {least}"
    ):
        EmbeddedSource("unused", progress=False, **{setting: value})


class _Stop(Exception):
    pass


def test_the_generator_samples_episodes_with_the_stop_distance_and_drone_radius(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """generate() hands the configured stop distance and drone radius to the episode sampler (not its
    defaults, 18 m and 0.5 m)."""
    calls: list[inspect.BoundArguments] = []

    def spy(*args: object, **kwargs: object) -> None:
        calls.append(inspect.signature(sample_episode).bind(*args, **kwargs))
        raise _Stop

    monkeypatch.setattr(source, "sample_episode", spy)
    config = WorldConfig.from_settings(
        n_maps=2,
        unseen_maps=1,
        map_size=200.0,
        path_length=(40.0, 160.0),
        stop_distance=12.0,
        drone_radius=0.75,
    )
    with pytest.raises(_Stop):
        source.generate(config)
    assert calls[0].arguments["stop_distance"] == 12.0 and calls[0].arguments["drone_radius"] == 0.75


def test_the_seed_changes_the_cities_and_the_same_seed_repeats_them(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cities of generate() follow the world seed: seed 0 twice gives the same boxes, seed 5 others."""
    made: list[list[np.ndarray]] = []
    real = source.generate_city

    def recording(*args: object, **kwargs: object) -> City:
        city = real(*args, **kwargs)
        made[-1].append(city.boxes)
        return city

    def stop(*args: object, **kwargs: object) -> None:
        raise _Stop

    monkeypatch.setattr(source, "generate_city", recording)
    monkeypatch.setattr(source, "Planner", stop)
    for seed in (0, 0, 5):
        made.append([])
        config = WorldConfig.from_settings(
            seed=seed, n_maps=2, unseen_maps=1, map_size=200.0, path_length=(40.0, 160.0)
        )
        with pytest.raises(_Stop):
            source.generate(config)
    first, again, other = made
    assert len(first) == 2
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert not any(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(first, other, strict=True))


def test_each_split_takes_its_maps_in_turn(tiny_source: EmbeddedSource) -> None:
    """Episode k of a split is flown in map ``k % len(maps)`` of the split's maps (seen maps, or the held-out
    ones for unseen_map), so every map of the split is used."""
    config = tiny_source.config
    assert config.seen_maps + config.held_out_maps == [f"Town{k + 1:02d}" for k in range(config.n_maps)]
    for split in SPLITS:
        maps = config.held_out_maps if split == "unseen_map" else config.seen_maps
        names = [e.map_name for e in tiny_source.episodes(split)]
        assert names == [maps[k % len(maps)] for k in range(len(names))], split
        assert set(names) == set(maps), split


def test_the_splits_in_the_same_maps_draw_different_episodes(tiny_source: EmbeddedSource) -> None:
    """train, val and test_seen fly the same maps and categories, yet no two of their episodes share a start
    and a target (each split draws its own episodes)."""
    starts = [
        (tuple(e.reference[0]), tuple(e.target_position))
        for split in ("train", "val", "test_seen")
        for e in tiny_source.episodes(split)
    ]
    assert len(set(starts)) == len(starts)


@pytest.mark.parametrize("fraction", [0.5, 0.8, 0.9, 1.0])
def test_a_fraction_keeps_exactly_its_episodes(tiny_source: EmbeddedSource, fraction: float) -> None:
    """The dataset at ``fraction`` holds exactly the episodes keep_fraction ranks first (0.9 of 6 is 5, not
    all 6)."""
    ids = [e.episode_id for e in tiny_source.episodes("train")]
    kept = [e.episode_id for e in tiny_source.dataset("train", 7, 4, fraction).episodes]
    assert set(kept) == keep_fraction(ids, fraction) and len(kept) == len(set(kept))
    assert len(kept) == max(1, round(fraction * len(ids)))


def test_samples_use_the_sources_instruction_length_and_vocab(tiny_source: EmbeddedSource) -> None:
    """The tokenizer settings of the source (not part of the cache key: the cached world is reused) shape the
    samples' instruction ids and the closed-loop world's."""
    root = tiny_source.cache.dir.parent
    other = EmbeddedSource(
        root, progress=False, instruction_length=16, vocab=64, **_source_settings(tiny_source.config)
    )
    episode = other.episodes("train")[0]
    assert not other.cache.built
    sample = other.dataset("train", 7, 4)[0]
    np.testing.assert_array_equal(sample[schema.INSTRUCTION], tokenize(episode.instruction, 16, 64))
    world = other.world()
    assert (world.instruction_length, world.vocab) == (16, 64)


def _stored_episode(k: int, frames: int, rng: np.random.Generator) -> Episode:
    """A rendered-looking episode with float64 values float32 cannot hold exactly."""
    logs = 5 * frames - 4
    reference = np.cumsum(rng.normal(0.0, 0.7, (logs, 3)), axis=0) + 0.1
    return Episode(
        episode_id=f"train-Town01-{k:05d}",
        map_name="Town01",
        instruction=f"Fly to the car {k}.1 m away. ",
        object_category="car",
        target_position=reference[-1] + 0.3,
        reference=reference,
        orientation=rng.normal(size=(logs, 4)),
        image_index=np.arange(0, logs, 5, dtype=np.int64),
        depth=rng.integers(0, 256, (frames, 5, 3, 3), dtype=np.uint8),
        semantic=rng.integers(0, 9, (frames, 5, 3, 3), dtype=np.uint8),
        extras={"target_box": 40 + k},
    )


def test_stored_episodes_and_cities_come_back_exactly(tmp_path: Path) -> None:
    """Episodes and cities written to the cache's npz file and read back equal the originals field by field,
    dtypes, frame counts, ragged rows and open blocks included."""
    rng = np.random.default_rng(0)
    episodes = [_stored_episode(k, frames, rng) for k, frames in enumerate([3, 1, 4])]
    cities = []
    for name, (n_boxes, n_buildings, n_open) in {"Town01": (5, 3, 2), "Town02": (4, 4, 3)}.items():
        lo = rng.uniform(0.0, 100.0, (n_boxes, 3)) + 0.1
        semantic = np.array([2] * n_buildings + [3, 5][: n_boxes - n_buildings], np.uint8)
        cities.append(
            City(
                name,
                200.0,
                np.concatenate([lo, lo + rng.uniform(1.0, 9.0, (n_boxes, 3))], axis=1),
                semantic,
                n_buildings,
                semantic[n_buildings:].astype(np.int64) - schema.SEMANTIC_OBJECT0,
                rng.uniform(0.0, 200.0, (n_open, 4)) + 0.1,
            )
        )
    cache = ArrayCache(tmp_path, {"stored": 1})
    cache.save({**cities_to_arrays(cities), **episodes_to_arrays(episodes, "train")})
    arrays = ArrayCache(tmp_path, {"stored": 1}).load()
    assert arrays is not None
    back = arrays_to_episodes(arrays, "train", "somewhere")
    assert len(back) == len(episodes)
    for got, want in zip(back, episodes, strict=True):
        for name in ("episode_id", "map_name", "instruction", "object_category"):
            assert getattr(got, name) == getattr(want, name), name
        for name in ("target_position", "reference", "orientation", "image_index", "depth", "semantic"):
            value, expected = getattr(got, name), getattr(want, name)
            assert value.dtype == expected.dtype, name
            np.testing.assert_array_equal(value, expected, err_msg=name)
        assert got.extras["target_box"] == want.extras["target_box"] and got.source == "somewhere"
        assert got.n_frames == want.n_frames
    for got, want in zip(arrays_to_cities(arrays), cities, strict=True):
        assert (got.name, got.size, got.n_buildings) == (want.name, want.size, want.n_buildings)
        for name in ("boxes", "semantic", "object_category", "open_blocks"):
            value, expected = getattr(got, name), getattr(want, name)
            assert value.dtype == expected.dtype, name
            np.testing.assert_array_equal(value, expected, err_msg=name)


def test_steps_at_an_unchanged_distance_are_not_diverging() -> None:
    """The diverging count grows only on steps that end strictly farther from the target: flying around the
    target at a constant 10 m (quarter turns, exact distances) never diverges, however long."""
    reference = np.array([[10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    episode = Episode(
        episode_id="circle",
        map_name="M",
        instruction="circle",
        object_category="car",
        target_position=np.zeros(3),
        reference=reference,
        orientation=np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)),
        image_index=np.array([0]),
        extras={"target_box": 0},
    )
    state = ChunkState([episode], [instruction_features("circle", 8, 64)], 0, resolution=2)
    corners = np.array([[0.0, 10.0, 0.0], [-10.0, 0.0, 0.0], [0.0, -10.0, 0.0], [10.0, 0.0, 0.0]])
    rows, no = np.array([0]), np.zeros(1, bool)
    for step in range(3 * 10):
        before = state.pos[rows].copy()
        state.pos[0] = corners[step % 4]
        state.end_step(rows, before, no, no)
        assert state.reason[0] == RUNNING, (step, END_REASONS[state.reason[0]])
    assert state.growing[0] == 0
