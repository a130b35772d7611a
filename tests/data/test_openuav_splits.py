"""The OpenUAV split selection by value: the frame-range check of split entries, the data fraction, the unseen
maps and the validation hold-out, each on a small tree written in the documented format."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from openuav_tree import straight, write_episode

from dynfly.data import schema
from dynfly.data.datamodule import DynflyDataModule
from dynfly.data.openuav import OpenUAVFormatError, OpenUAVSource
from dynfly.data.source import held_out, keep_fraction

YAW90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
LEVEL = [0.0, 0.0, 0.0, 1.0]


def _episode(root: Path, map_name: str, uuid: str, n: int = 31) -> Path:
    """A straight 1 m/frame episode of ``n`` log frames (an image every 5th: 7 image frames for n = 31)."""
    return write_episode(
        root,
        map_name,
        uuid,
        *straight(n, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), YAW90),
        [n - 1.0, 0, -10],
    )


def _split(root: Path, name: str, entries: list[tuple[Path, int]]) -> None:
    (root / name).write_text(json.dumps([{"json": str(rel), "frame": f} for rel, f in entries]))


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    """NewYorkCity/a (train, 7 image frames), and the unseen Carla_Town03/b and BrushifyUrban/c."""
    a = _episode(tmp_path, "NewYorkCity", "a")
    b = _episode(tmp_path, "Carla_Town03", "b")
    c = _episode(tmp_path, "BrushifyUrban", "c", n=21)
    _split(tmp_path, "trainset.json", [(a, f) for f in range(7)])
    _split(tmp_path, "seen_valset.json", [(a, 0)])
    _split(tmp_path, "unseen_valset.json", [(b, 0), (b, 1), (c, 0)])
    return tmp_path


# ---------------------------------------------------------------------------------------------- frame range
def test_an_entry_at_the_frame_count_is_skipped_and_reported(tree: Path) -> None:
    """Frame 7 of a 7-frame episode (one past the last, 6) was accepted and failed later, in the DataLoader; it
    must be left out, with the split file, the entry and the reason, and counted in the summary."""
    a = Path("NewYorkCity/a/merged_data.json")
    _split(tree, "trainset.json", [(a, f) for f in range(8)])  # frames 0..6 are the episode's, 7 is not
    src = OpenUAVSource(tree, val_holdout=0.0)
    data = src.dataset("train", 7, 4)
    assert len(data) == 7 and [f for _, f in data.frames] == list(range(7))  # the last frame (6) is kept
    assert [(s.file, s.field, s.reason) for s in src.skipped] == [
        (
            str(tree / "trainset.json"),
            "frame of NewYorkCity/a/merged_data.json",
            "frame 7 out of range: the episode has 7 image frames",
        )
    ]
    assert src.summary()["train"] == {
        "episodes": 1,
        "samples": 7,
        "skipped_entries": 1,
        "skipped_episodes": 0,
    }
    with pytest.raises(
        OpenUAVFormatError,
        match=r"trainset\.json: field 'frame of NewYorkCity/a/merged_data\.json': frame 7 out of range: "
        r"the episode has 7 image frames",
    ):
        OpenUAVSource(tree, strict=True, val_holdout=0.0).dataset("train", 7, 4)


# ---------------------------------------------------------------------------------------------- data fraction
def test_a_data_fraction_keeps_the_documented_training_episodes(tmp_path: Path) -> None:
    """data.fraction=0.25 trained on all 8 episodes when the fraction was ignored: it must keep the 2 episodes
    keep_fraction picks (the lowest crc32 ranks: e4 and e0), each with both of its samples, re-indexed 0, 1."""
    rels = [_episode(tmp_path, "NewYorkCity", f"e{i}") for i in range(8)]
    _split(tmp_path, "trainset.json", [(r, f) for r in rels for f in (0, 1)])
    src = OpenUAVSource(tmp_path, val_holdout=0.0)
    ids = [f"NewYorkCity/e{i}" for i in range(8)]
    assert keep_fraction(ids, 0.25) == {"NewYorkCity/e0", "NewYorkCity/e4"}  # by hand from the crc32 ranking
    for data in (
        src.dataset("train", 7, 4, fraction=0.25),
        DynflyDataModule(src, horizon=7, history=4, fraction=0.25).dataset("train"),
    ):
        kept = [e.episode_id for e in data.episodes]
        assert kept == ["NewYorkCity/e0", "NewYorkCity/e4"]  # in split-file order
        assert sorted(data.frames) == [(0, 0), (0, 1), (1, 0), (1, 1)] and len(data) == 4
        assert [int(data[i][schema.EPISODE]) for i in range(4)] == [0, 0, 1, 1]
    full = src.dataset("train", 7, 4)  # the other splits and fraction 1 keep everything
    assert len(full.episodes) == 8 and len(full) == 16


# ---------------------------------------------------------------------------------------------- unseen maps
@pytest.mark.parametrize(
    ("unseen_maps", "maps", "objects"),
    [
        (None, ["Carla_Town03/b"], ["BrushifyUrban/c"]),  # the default: Carla_Town03 and ModularPark
        (["BrushifyUrban"], ["BrushifyUrban/c"], ["Carla_Town03/b"]),
        (["BrushifyUrban", "Carla_Town03"], ["Carla_Town03/b", "BrushifyUrban/c"], []),
        ([], [], ["Carla_Town03/b", "BrushifyUrban/c"]),
    ],
)
def test_the_unseen_maps_setting_splits_the_unseen_file(
    tree: Path, unseen_maps: list[str] | None, maps: list[str], objects: list[str]
) -> None:
    """A custom unseen_maps was replaced by the default tuple: BrushifyUrban/c stayed in unseen_object."""
    settings = {} if unseen_maps is None else {"unseen_maps": unseen_maps}
    src = OpenUAVSource(tree, **settings)
    assert [e.episode_id for e in src.episodes("unseen_map")] == maps
    assert [e.episode_id for e in src.episodes("unseen_object")] == objects
    samples = {"Carla_Town03/b": 2, "BrushifyUrban/c": 1}
    assert len(src.dataset("unseen_map", 7, 4)) == sum(samples[m] for m in maps)


# ---------------------------------------------------------------------------------------------- hold-out
def test_a_large_hold_out_of_two_episodes_keeps_one_for_training(tmp_path: Path) -> None:
    """val_holdout=0.75 of 2 episodes is round(1.5) = 2: without the cap at n - 1 both were held out and
    training was empty. One (the higher crc32: "a", its path too) must be held out and the other trained on."""
    assert held_out(["a", "b"], 0.75) == {"a"}  # crc32("a") = 3904355907 > crc32("b") = 1908338681
    assert held_out(["b", "a"], 0.75) == {"a"} and held_out(["a"], 0.75) == set()
    a, b = _episode(tmp_path, "NewYorkCity", "a"), _episode(tmp_path, "NewYorkCity", "b")
    _split(tmp_path, "trainset.json", [(a, 0), (a, 1), (b, 0), (b, 1), (b, 2)])
    src = OpenUAVSource(tmp_path, val_holdout=0.75)
    assert [e.episode_id for e in src.episodes("val")] == ["NewYorkCity/a"]
    assert [e.episode_id for e in src.episodes("train")] == ["NewYorkCity/b"]
    assert len(src.dataset("val", 7, 4)) == 2 and len(src.dataset("train", 7, 4)) == 3
