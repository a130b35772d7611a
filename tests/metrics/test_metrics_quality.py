"""SmoothMean/Var and TurnMean/Var on hand paths, the episode average, and the open-loop ADE/FDE metric."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from episode_fixtures import line, make_log, reduce_like_ddp

from dynfly.metrics.open_loop import OpenLoopError
from dynfly.metrics.quality import TrajectoryQuality, batch_quality, path_quality, quality_values


def test_straight_line_is_perfectly_smooth() -> None:
    got = path_quality(line(0, 20))
    assert got["SmoothMean"] == pytest.approx(0.0, abs=1e-12)
    assert got["SmoothVar"] == pytest.approx(0.0, abs=1e-12)
    assert got["TurnMean"] == pytest.approx(0.0, abs=1e-4)  # eps bias 2 sqrt(eps) ~ 6.3e-5 rad
    assert got["TurnVar"] == pytest.approx(0.0, abs=1e-8)


def test_right_angle_turn() -> None:
    got = path_quality(np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]]))
    assert got["TurnMean"] == pytest.approx(math.pi / 2)
    assert got["SmoothMean"] == pytest.approx(math.sqrt(2.0))  # |(1,1) - 2 (1,0) + 0|
    assert got["TurnVar"] == 0.0 and got["SmoothVar"] == 0.0


def test_l_shape_means_and_population_variances() -> None:
    # angles (0, pi/2, 0), second-difference norms (0, sqrt 2, 0)
    got = path_quality(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]]))
    assert got["TurnMean"] == pytest.approx(math.pi / 6, abs=1e-4)
    assert got["TurnVar"] == pytest.approx(math.pi**2 / 18, abs=1e-4)
    assert got["SmoothMean"] == pytest.approx(math.sqrt(2.0) / 3)
    assert got["SmoothVar"] == pytest.approx(4.0 / 9.0)


def test_duplicates_removed_and_short_paths_undefined() -> None:
    corner = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])
    assert path_quality(corner)["TurnMean"] == pytest.approx(math.pi / 2)
    assert all(
        math.isnan(v) for v in path_quality(np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]])).values()
    )


def test_episode_average_skips_undefined_episodes() -> None:
    logs = [
        make_log(line(0, 20), stopped=True, end_reason="stop"),
        make_log(np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]]), stopped=False, end_reason="collision"),
        make_log(np.array([[0.0, 0, 0]]), stopped=False, end_reason="stuck"),
    ]
    per_episode = quality_values(logs)
    assert math.isnan(per_episode["TurnMean"][2])
    metric = TrajectoryQuality()
    metric.update(logs)
    got = metric.compute()
    assert int(metric.episodes) == 2
    assert float(got["TurnMean"]) == pytest.approx(math.pi / 4, abs=1e-4)  # mean of (0, pi/2): per episode
    assert float(got["SmoothMean"]) == pytest.approx(math.sqrt(2.0) / 2)
    left, right = TrajectoryQuality(), TrajectoryQuality()
    left.update(logs[:1])
    right.update([log.flown for log in logs[1:]])  # plain [N, 3] paths work too
    for name, value in reduce_like_ddp([left, right]).items():
        assert float(value) == pytest.approx(float(got[name]))


def test_open_loop_error() -> None:
    expert = torch.zeros(2, 4, 3)
    predicted = torch.zeros(2, 4, 3)
    predicted[0, :, 0] = torch.tensor([0.0, 1.0, 2.0, 3.0])  # errors 0,1,2,3: ADE 1.5, FDE 3
    predicted[1, :, 1] = 4.0  # ADE 4, FDE 4
    metric = OpenLoopError()
    metric.update(predicted[:1], expert[:1])
    other = OpenLoopError()
    other.update(predicted[1:], expert[1:])
    got = reduce_like_ddp([metric, other])
    assert float(got["ADE"]) == pytest.approx((1.5 + 4.0) / 2)
    assert float(got["FDE"]) == pytest.approx((3.0 + 4.0) / 2)
    with pytest.raises(ValueError, match=r"\[B, T, 3\]"):
        metric.update(torch.zeros(2, 4, 3), torch.zeros(2, 5, 3))


def test_batched_predictions_match_per_path_values() -> None:
    rng = np.random.default_rng(0)
    batch = torch.tensor(np.cumsum(rng.normal(size=(5, 7, 3)), axis=1))
    per_path = [path_quality(p.numpy()) for p in batch]
    vectorised = TrajectoryQuality()
    vectorised.update(batch)
    looped = TrajectoryQuality()
    looped.update(list(batch.numpy()))
    for name, value in vectorised.compute().items():
        assert float(value) == pytest.approx(np.mean([r[name] for r in per_path]), rel=1e-9)
        assert float(value) == pytest.approx(float(looped.compute()[name]), rel=1e-9)


def test_a_plan_that_repeats_a_point_gets_path_qualitys_values_not_a_90_degree_turn() -> None:
    """A plan that stops repeats its last point: the zero-length step was a 90-degree turn in the vectorised
    values (TurnMean 1.047 for this straight plan), where path_quality removes the repeat first."""
    stopping = torch.tensor([[[1.0, 0, 0], [2, 0, 0], [3, 0, 0], [3, 0, 0], [3, 0, 0]]])
    corner = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0]]])
    rng = np.random.default_rng(1)
    moving = torch.tensor(np.cumsum(rng.normal(size=(1, 5, 3)), axis=1))
    batch = torch.cat([stopping, corner, moving])
    values = batch_quality(batch)
    for b, path in enumerate(batch):
        for name, expected in path_quality(path.numpy()).items():
            assert float(values[name][b]) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert float(values["TurnMean"][0]) == pytest.approx(0.0, abs=1e-4)
    assert float(values["TurnMean"][1]) == pytest.approx(math.pi / 4, abs=1e-4)  # repeat removed: pi/2, 0


def test_paths_of_fewer_than_three_distinct_points_are_left_out_of_the_batch_average() -> None:
    metric = TrajectoryQuality()
    metric.update(torch.zeros(2, 2, 3))  # horizon 2: no second difference (validation crashed here)
    metric.update(torch.zeros(1, 7, 3))  # a plan that stays put
    assert int(metric.episodes) == 0 and all(math.isnan(float(v)) for v in metric.compute().values())
    assert all(torch.isnan(v).all() for v in batch_quality(torch.zeros(2, 2, 3)).values())
    turn = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [1, 1, 0]]])
    metric.update(torch.cat([turn, torch.zeros(1, 3, 3)]))
    assert int(metric.episodes) == 1
    assert float(metric.compute()["TurnMean"]) == pytest.approx(math.pi / 2)


def test_a_nan_plan_makes_the_average_nan_rather_than_being_left_out() -> None:
    metric = TrajectoryQuality()
    metric.update(torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0]], [[float("nan")] * 3] * 3]))
    assert int(metric.episodes) == 2 and math.isnan(float(metric.compute()["SmoothMean"]))


def test_one_plain_path_and_a_bad_episode_log() -> None:
    metric = TrajectoryQuality()
    metric.update(torch.tensor([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]]))  # one [N, 3] path, not N paths
    assert int(metric.episodes) == 1 and float(metric.compute()["TurnMean"]) == pytest.approx(math.pi / 2)
    bad = make_log(np.array([[0.0, 0, 0], [np.nan, 0, 0], [1.0, 1.0, 0]]), stopped=False, end_reason="stuck")
    with pytest.raises(ValueError, match=r"EpisodeLog '.*': flown contains NaN or Inf"):
        metric.update([bad])


def test_a_plan_with_two_distinct_points_is_left_out_of_the_batch_average() -> None:
    """Counting plans with ``>= 2`` distinct points took in a plan whose only move is one step: its values are NaN,
    so the batch's means came out NaN instead of the good plan's values."""
    good = torch.tensor([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [2, 2, 0]])
    one_step = torch.tensor([[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0]])
    metric = TrajectoryQuality()
    metric.update(torch.stack([good, one_step]))
    assert int(metric.episodes) == 1
    want = path_quality(good.numpy())
    for name, value in metric.compute().items():
        assert float(value) == pytest.approx(want[name], rel=1e-12, abs=1e-12)
    assert float(metric.compute()["SmoothMean"]) == pytest.approx(math.sqrt(2.0) / 3)
