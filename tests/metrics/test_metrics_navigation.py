"""SR, OSR, NE, SPL, NDTW, SDTW on hand-built episodes with hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from episode_fixtures import REFERENCE, line, make_log, reduce_like_ddp
from torchmetrics.utilities.data import dim_zero_sum

from dynfly.metrics.dtw import dtw
from dynfly.metrics.navigation import NavigationMetrics, episode_success, navigation_values


def one(log, **kwargs) -> dict[str, float]:
    return {k: float(v[0]) for k, v in navigation_values([log], **kwargs).items()}


def test_success_stopping_short_of_the_goal() -> None:
    log = make_log(line(0, 90), stopped=True, end_reason="stop")
    got = one(log)
    assert episode_success(log)
    assert got["SR"] == 100.0 and got["OSR"] == 100.0
    assert got["NE"] == pytest.approx(10.0)
    assert got["SPL"] == pytest.approx(100.0 * 80.0 / 90.0)  # L_gt = 100 - 20, L_pred = 90
    # reference points 91..100 all align with the last flown point 90: DTW = 1 + 2 + ... + 10 = 55
    assert got["NDTW"] == pytest.approx(100.0 * math.exp(-55.0 / (3.0 * 101)))
    assert got["SDTW"] == pytest.approx(got["NDTW"])
    assert one(log, eta=20.0)["NDTW"] == pytest.approx(100.0 * math.exp(-55.0 / (20.0 * 101)))


def test_oracle_only_success_and_a_far_stop() -> None:
    # never stopped: the commanded waypoint at x=85 is 15 m from the target, so OSR but not SR
    drifted = make_log(line(0, 85), stopped=False, end_reason="step_limit")
    got = one(drifted)
    assert got["SR"] == 0.0 and got["OSR"] == 100.0
    assert got["SPL"] == 0.0 and got["SDTW"] == 0.0 and got["NDTW"] > 0.0
    assert got["NE"] == pytest.approx(15.0)
    # stopped 30 m short: the stop cannot be a success; OSR is over the commanded waypoints only
    early = make_log(line(0, 70), stopped=True, end_reason="stop", commanded=line(0, 70)[::5])
    got = one(early)
    assert got["SR"] == 0.0 and got["OSR"] == 0.0 and got["NE"] == pytest.approx(30.0)


def test_osr_is_over_the_commanded_waypoints_not_the_flown_path() -> None:
    """TravelUAV's rule: a waypoint commanded 15 m from the target counts though the drone never flew it, and a
    flown pass by the target counts for nothing when no commanded waypoint came within the radius."""
    commanded_near = make_log(
        line(0, 70), stopped=False, end_reason="collision", commanded=np.array([[85.0, 0, 0]])
    )
    assert one(commanded_near)["OSR"] == 100.0
    flown_near = make_log(line(0, 95), stopped=False, end_reason="step_limit", commanded=line(0, 70)[::5])
    assert one(flown_near)["OSR"] == 0.0


def test_collision() -> None:
    log = make_log(line(0, 30), stopped=False, end_reason="collision")
    got = one(log)
    assert (got["SR"], got["OSR"], got["SPL"], got["SDTW"]) == (0.0, 0.0, 0.0, 0.0)
    assert got["NE"] == pytest.approx(70.0)
    assert got["NDTW"] == pytest.approx(100.0 * math.exp(-dtw(line(0, 30), REFERENCE) / 303.0))


def test_detour_lowers_spl() -> None:
    # 50 m north, 15 m east, 50 m north: 115 m flown, stopping 15 m from the target
    east = np.array([[50.0, y, 0.0] for y in range(1, 16)])
    flown = np.concatenate([line(0, 50), east, line(51, 100, 15)])
    log = make_log(flown, stopped=True, end_reason="stop")
    got = one(log)
    assert got["SR"] == 100.0
    assert got["SPL"] == pytest.approx(100.0 * 80.0 / 115.0)
    assert got["NE"] == pytest.approx(15.0)


def test_consecutive_duplicates_do_not_change_ndtw() -> None:
    flown = line(0, 90) + np.array([0.0, 5.0, 0.0])
    hovering = np.concatenate([flown[:40], np.repeat(flown[40:41], 10, axis=0), flown[41:]])
    a = one(make_log(flown, stopped=True, end_reason="stop"))
    b = one(make_log(hovering, stopped=True, end_reason="stop"))
    assert a["NDTW"] == pytest.approx(b["NDTW"])
    assert dtw(hovering, REFERENCE) > dtw(flown, REFERENCE)  # the duplicates would have cost 45 m more


def test_short_reference_gives_zero_spl_not_nan() -> None:
    log = make_log(line(0, 5), stopped=True, end_reason="stop")
    log.reference = line(0, 10)
    log.target_position = np.array([10.0, 0.0, 0.0])
    assert one(log)["SPL"] == 0.0  # L_gt = 10 - 20 < 0


def test_metric_class_means_and_merged_state() -> None:
    logs = [
        make_log(line(0, 90), stopped=True, end_reason="stop"),
        make_log(line(0, 85), stopped=False, end_reason="step_limit"),
        make_log(line(0, 30), stopped=False, end_reason="collision"),
    ]
    per_episode = navigation_values(logs)
    whole = NavigationMetrics()
    whole.update(logs)
    got = whole.compute()
    for name, values in per_episode.items():
        assert float(got[name]) == pytest.approx(values.mean())
    assert float(got["SR"]) == pytest.approx(100.0 / 3)
    # two "processes" with their own episodes, reduced by the declared sum reductions
    left, right = NavigationMetrics(), NavigationMetrics()
    left.update(logs[:1])
    right.update(logs[1:])
    assert all(fx is dim_zero_sum for fx in left._reductions.values())
    for name, value in reduce_like_ddp([left, right]).items():
        assert float(value) == pytest.approx(float(got[name]))
    with pytest.warns(UserWarning, match="before the ``update``"):
        assert math.isnan(float(NavigationMetrics().compute()["NE"]))


def test_bad_logs_are_named() -> None:
    log = make_log(line(0, 10), stopped=True, end_reason="stop", episode_id="city3/ep7")
    log.flown = np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"city3/ep7.*flown"):
        navigation_values([log])
    with pytest.raises(ValueError, match="ndtw_eta"):
        navigation_values([], eta=0.0)
