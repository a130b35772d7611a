"""The embedded data source: split rules, samples, fractions, malformed settings, and the default config's mix."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.data.source import SPLITS, DataSource
from dynfly.sim.catalog import CATEGORY_NAMES
from dynfly.sim.city import generate_city
from dynfly.sim.config import WorldConfig
from dynfly.sim.episodes import sample_episode
from dynfly.sim.planner import Planner
from dynfly.sim.source import EmbeddedSource


def test_splits_follow_the_seen_unseen_rules(tiny_source):
    assert isinstance(tiny_source, DataSource)
    held_out = set(tiny_source.config.unseen_categories)
    unseen_maps = set(tiny_source.config.held_out_maps)
    for split in SPLITS:
        episodes = tiny_source.episodes(split)
        assert len(episodes) == tiny_source.config.episodes[split]
        for e in episodes:
            assert (e.map_name in unseen_maps) == (split == "unseen_map")
            assert (e.object_category in held_out) == (split == "unseen_object")
            assert e.depth.shape == (e.n_frames, 5, 8, 8) and e.depth.dtype == np.uint8
    ids = [e.episode_id for s in SPLITS for e in tiny_source.episodes(s)]
    assert len(set(ids)) == len(ids)


def test_dataset_samples_and_fraction(tiny_source):
    ds = tiny_source.dataset("train", horizon=7, history=4)
    episodes = tiny_source.episodes("train")
    assert len(ds) == sum(e.n_frames - 1 for e in episodes)
    sample = ds[3]
    assert sample[schema.DEPTH].shape == (5, 8, 8) and sample[schema.WAYPOINTS].shape == (7, 3)
    assert sample[schema.DEPTH].max() <= schema.DEPTH_MAX
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(sample[schema.WAYPOINTS], axis=0), axis=1), 1.0, atol=1e-5
    )
    half = tiny_source.dataset("train", 7, 4, fraction=0.5)
    assert len(half.episodes) == 3 and {e.episode_id for e in half.episodes} <= {
        e.episode_id for e in episodes
    }
    with pytest.raises(ValueError, match=r"data.fraction must be in \(0, 1\], got 1.5"):
        tiny_source.dataset("train", 7, 4, fraction=1.5)


@pytest.mark.parametrize(
    ("settings", "named"),
    [
        (
            {"episodes": {"train": 3, "val": 0, "test_seen": 1, "unseen_map": 1, "unseen_object": 1}},
            "episodes.val",
        ),
        ({"episodes": {"train": 3, "val": 1, "test_seen": 1, "unseen_map": 1}}, "episodes.unseen_object"),
        ({"episodes": {"train": 3, "tests": 1}}, "data.source.episodes"),
        ({"map_size": 150.0}, "data.source.map_size"),
        ({"map_size": 200.0, "path_length": (80.0, 500.0)}, "data.source.map_size"),
        ({"path_length": (300.0, 100.0)}, "data.source.path_length"),
        ({"unseen_categories": ["dragon"]}, "data.source.unseen_categories"),
        ({"unseen_categories": list(CATEGORY_NAMES)}, "data.source.unseen_categories"),
        ({"n_maps": 2, "unseen_maps": 2}, "data.source.unseen_maps"),
        ({"resolution": 1}, "data.source.resolution"),
    ],
)
def test_malformed_settings_name_the_setting(tmp_path, settings, named):
    with pytest.raises(ValueError, match=named.replace(".", r"\.")):
        EmbeddedSource(tmp_path, progress=False, **settings)
    assert not any(tmp_path.iterdir())  # nothing generated


def test_unknown_split(tiny_source):
    with pytest.raises(ValueError, match="unknown split"):
        tiny_source.episodes("test")


def test_default_config_reaches_both_easy_and_hard():
    """The default generator settings, planned (not rendered) for a few episodes of two maps."""
    config = WorldConfig()
    lengths = []
    for m in range(2):
        city = generate_city(
            f"Town0{m + 1}", config.map_size, [config.seed, 1000 + m], config.block, config.street
        )
        planner = Planner(city.boxes, city.size)
        for k in range(15):
            e = sample_episode(
                city, planner, list(range(7)), config.path_length, np.random.default_rng([9, m, k]), "e"
            )
            assert e is not None
            lengths.append(e.length)
    lengths = np.asarray(lengths)
    assert (lengths <= 250).mean() >= 0.25 and (lengths > 250).mean() >= 0.25


@pytest.mark.slow
def test_default_world_generates_with_easy_and_hard_in_every_eval_split(tmp_path):
    source = EmbeddedSource(tmp_path, progress=False)
    for split in ("test_seen", "unseen_map", "unseen_object"):
        difficulty = [e.difficulty for e in source.episodes(split)]
        assert difficulty.count("easy") >= 8 and difficulty.count("hard") >= 8
    assert len(source.dataset("train", 7, 4)) > 5000
    assert source.generation_seconds < 60.0
