"""The open-loop test of a world-less source: ADE / FDE against a hand-computed offset, every split, and train
recording it where OpenUAV has no closed loop (it evaluated nothing and reported success)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from openuav_tree import straight, write_episode

from dynfly.data import schema
from dynfly.data.datamodule import DynflyDataModule
from dynfly.data.openuav import OpenUAVSource
from dynfly.metrics.quality import path_quality
from dynfly.open_loop_test import open_loop_test, open_loop_test_without_world
from helpers import composed


@pytest.fixture()
def tree(tmp_path):
    seen = write_episode(
        tmp_path,
        "NewYorkCity",
        "a",
        *straight(41, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), [0, 0, 0, 1]),
        [40, 0, -10],
    )
    unseen = write_episode(
        tmp_path,
        "Carla_Town03",
        "b",
        *straight(31, np.array([0, 0, -5.0]), np.array([0, 1.0, 0]), [0, 0, 0, 1]),
        [0, 30, -5],
    )
    entries = [{"json": str(seen), "frame": f} for f in range(8)]
    (tmp_path / "trainset.json").write_text(json.dumps(entries))
    (tmp_path / "seen_valset.json").write_text(json.dumps(entries[:5]))
    (tmp_path / "unseen_valset.json").write_text(
        json.dumps([{"json": str(unseen), "frame": f} for f in range(4)])
    )
    return tmp_path


def test_ade_and_fde_of_a_known_offset_on_every_split(tree, caplog) -> None:
    data = DynflyDataModule(OpenUAVSource(tree, val_holdout=0.0), horizon=7, history=4, batch_size=3)

    def shifted(
        batch: dict[str, torch.Tensor],
    ) -> torch.Tensor:  # every waypoint 3 m right, 4 m down: 5 m off
        return batch[schema.WAYPOINTS].float() + torch.tensor([0.0, 3.0, 4.0])

    with caplog.at_level("WARNING"):
        result = open_loop_test(shifted, data, ["test_seen", "unseen_map", "unseen_object"])
    # no unseen_object episode: skipped, and said so; test_unseen pools the unseen splits tested
    assert set(result) == {"test_seen", "unseen_map", "test_unseen"}
    assert result["test_seen"]["n"] == 5 and result["unseen_map"]["n"] == result["test_unseen"]["n"] == 4
    for split in result.values():
        assert math.isclose(split["ADE"], 5.0, rel_tol=1e-6) and math.isclose(split["FDE"], 5.0, rel_tol=1e-6)
        assert math.isclose(split["SmoothMean"], 0.0, abs_tol=1e-6)  # the straight expert paths, shifted
    assert any("split unseen_object skipped" in r.getMessage() for r in caplog.records)


def test_test_unseen_pools_the_samples_of_both_unseen_splits(tree) -> None:
    """As the closed-loop report's Test Unseen: every metric is the mean over the samples of unseen_map and
    unseen_object together, so the split with more samples weighs more (here 4 at 1 m / step and 2 at 3 m / step:
    ADE and FDE differ per split; the pooled value is their sample-weighted mean, not the mean of the two)."""
    other = write_episode(
        tree,
        "NewYorkCity",
        "c",
        *straight(31, np.array([0, 0, -5.0]), np.array([3.0, 0, 0]), [0, 0, 0, 1]),
        [90, 0, -5],
    )
    unseen = json.loads((tree / "unseen_valset.json").read_text())
    unseen += [{"json": str(other), "frame": f} for f in range(2)]
    (tree / "unseen_valset.json").write_text(json.dumps(unseen))
    data = DynflyDataModule(OpenUAVSource(tree, val_holdout=0.0), horizon=7, history=4, batch_size=3)

    def hover(batch: dict[str, torch.Tensor]) -> torch.Tensor:  # stays where it is: off by the expert's path
        return torch.zeros_like(batch[schema.WAYPOINTS].float())

    result = open_loop_test(hover, data, ["unseen_map", "unseen_object"])
    by_map, by_object, pooled = result["unseen_map"], result["unseen_object"], result["test_unseen"]
    assert (by_map["n"], by_object["n"], pooled["n"]) == (4, 2, 6)
    for metric in ("ADE", "FDE"):
        assert not math.isclose(by_map[metric], by_object[metric])
        assert math.isclose(pooled[metric], (4 * by_map[metric] + 2 * by_object[metric]) / 6, rel_tol=1e-9)
    assert math.isclose(by_map["FDE"], 7.0, rel_tol=1e-6)  # horizon 7 at 1 m / step
    assert math.isclose(by_object["FDE"], 21.0, rel_tol=1e-6)  # and at 3 m / step


def test_the_plan_quality_is_the_policys_not_the_experts(tree) -> None:
    """SmoothMean / TurnMean of the open-loop test are those of the predicted plans: a policy that zig-zags
    (every other waypoint 1 m to the side) reports its own plans' values (hand: SmoothMean 2, TurnMean
    2 atan(1) = pi / 2 at 1 m steps), not the straight expert's zeros."""
    data = DynflyDataModule(OpenUAVSource(tree, val_holdout=0.0), horizon=7, history=4, batch_size=3)

    def zigzag(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        expert = batch[schema.WAYPOINTS].float()
        side = torch.zeros_like(expert)
        side[:, 1::2, 1] = 1.0  # body frame: y is to the right
        return torch.linspace(1.0, 7.0, 7)[None, :, None] * torch.tensor([1.0, 0.0, 0.0]) + side

    result = open_loop_test(zigzag, data, ["test_seen"])["test_seen"]
    plan = zigzag({schema.WAYPOINTS: torch.zeros(1, 7, 3)})[0].numpy()
    want = path_quality(plan)
    for name in ("SmoothMean", "SmoothVar", "TurnMean", "TurnVar"):
        assert math.isclose(result[name], want[name], rel_tol=1e-9, abs_tol=1e-12)
    assert math.isclose(result["SmoothMean"], 2.0, rel_tol=1e-9)  # |(0, +-2, 0)| at every interior point
    assert math.isclose(result["TurnMean"], math.pi / 2, rel_tol=1e-6)  # (1, 1), (1, -1): 90 deg


def test_train_records_the_open_loop_test_where_there_is_no_world(tree, tmp_path) -> None:
    from dynfly.train import train

    overrides = [
        "debug=fast",
        "head=mlp",
        "data=openuav",
        f"data.source.root={tree}",
        "data.source.split_files.val=seen_valset.json",
    ]
    with composed(overrides, output_dir=tmp_path / "run") as cfg:
        metrics = train(cfg)
        world = OpenUAVSource(tree).world()
    assert world is None and metrics["closed_loop"] == {}
    test = metrics["open_loop_test"]
    assert set(test) == {"test_seen", "unseen_map", "test_unseen"} and test["test_seen"]["n"] == 5
    assert all(math.isfinite(split["ADE"]) and split["ADE"] > 0 for split in test.values())
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["open_loop_test"] == test
    assert open_loop_test_without_world(None, None, cfg.eval) == {}  # the expert flies nothing to test
