"""Features shards written by hand, each with its own ``episode_ids``: the reader maps every shard's ``episode``
indexes onto the split's merged ids (first appearance, shards in manifest order)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from dynfly.data import schema
from dynfly.data.features import FORMAT, MANIFEST, VERSION, FeaturesSource

HORIZON, WIDTH = 7, 4


def _write_features(path: Path, shards: list[tuple[list[str], list[int]]]) -> Path:
    """A features folder whose train split is ``shards``: (its episode_ids, its samples' ``episode`` indexes into
    them); sample j of shard s has context filled with 10 s + j, frame 100 s + j."""
    path.mkdir(parents=True)
    names = []
    for s, (ids, episode) in enumerate(shards):
        n = len(episode)
        j = torch.arange(n, dtype=torch.float32)
        tensors = {
            schema.CONTEXT: (10 * s + j)[:, None].repeat(1, WIDTH),
            schema.PRED_TARGET: torch.zeros(n, 3),
            schema.WAYPOINTS: torch.zeros(n, HORIZON, 3),
            schema.TARGET: torch.zeros(n, 3),
            schema.EPISODE: torch.tensor(episode, dtype=torch.int64),
            schema.FRAME: 100 * s + torch.arange(n, dtype=torch.int64),
        }
        names.append(f"train-{s:05d}.safetensors")
        save_file(tensors, str(path / names[-1]), metadata={"split": "train", "episode_ids": json.dumps(ids)})
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "horizon": HORIZON,
        "context_shape": [WIDTH],
        "splits": {"train": names},
        "info": {},
    }
    (path / MANIFEST).write_text(json.dumps(manifest))
    return path


@pytest.mark.parametrize(
    ("shards", "ids", "episodes"),
    [
        # each shard's own episode 0 is another episode: read as 0 and 1, not both 0
        ([(["a"], [0, 0]), (["b"], [0])], ["a", "b"], [0, 0, 1]),
        # ids shared between shards: "b" is 1 in both, "c" (shard 1's index 1) becomes 2
        ([(["a", "b"], [1, 0]), (["b", "c"], [0, 1, 1])], ["a", "b", "c"], [1, 0, 1, 2, 2]),
        # a shard listing its ids in another order
        ([(["x", "y"], [0, 1]), (["y", "x"], [0, 1])], ["x", "y"], [0, 1, 1, 0]),
    ],
)
def test_each_shards_episode_indexes_are_remapped_to_the_split_ids(
    tmp_path: Path, shards: list[tuple[list[str], list[int]]], ids: list[str], episodes: list[int]
) -> None:
    """Without the per-shard remap, shards with their own episode_ids gave colliding episode indexes (shard 1's
    episode 0 read as shard 0's)."""
    ds = FeaturesSource(_write_features(tmp_path / "f", shards)).dataset("train", HORIZON, 4)
    assert ds.episode_ids == ids
    assert [int(ds[i][schema.EPISODE]) for i in range(len(ds))] == episodes
    names = [shard_ids[e] for shard_ids, episode in shards for e in episode]
    assert [ds.episode_ids[e] for e in episodes] == names  # each sample keeps its shard's episode name
    frames = [100 * s + j for s, (_, episode) in enumerate(shards) for j in range(len(episode))]
    assert [int(ds[i][schema.FRAME]) for i in range(len(ds))] == frames  # the shards' rows, in order
    contexts = [float(10 * s + j) for s, (_, episode) in enumerate(shards) for j in range(len(episode))]
    assert [float(ds[i][schema.CONTEXT][0]) for i in range(len(ds))] == contexts


def test_a_fraction_of_hand_written_shards_keeps_whole_episodes(tmp_path: Path) -> None:
    """With colliding indexes, keeping episode "a" also kept shard 1's samples of "b"."""
    from dynfly.data.source import keep_fraction

    path = _write_features(tmp_path / "f", [(["a"], [0, 0]), (["b"], [0])])
    half = FeaturesSource(path).dataset("train", HORIZON, 4, fraction=0.5)
    (kept,) = keep_fraction(["a", "b"], 0.5)
    assert kept == "b"  # crc32("b") < crc32("a")
    assert [half.episode_ids[int(half[i][schema.EPISODE])] for i in range(len(half))] == ["b"]
    assert [int(half[i][schema.FRAME]) for i in range(len(half))] == [100]
