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


def test_ne_is_measured_to_the_reference_end_not_the_target() -> None:
    """NE against the target object instead of the reference path's last point went unseen while every fixture
    ended its reference on the target; here the target lies 5 m east of the reference end."""
    log = make_log(line(0, 90), stopped=True, end_reason="stop")
    log.target_position = np.array([100.0, 5.0, 0.0])
    got = one(log)
    assert got["NE"] == pytest.approx(10.0)  # |(90, 0, 0) - (100, 0, 0)|, not sqrt(10^2 + 5^2)
    assert got["SR"] == 100.0  # SR is still measured to the target: sqrt(125) m < 20 m


def test_success_distance_is_three_dimensional() -> None:
    """A horizontal-only success distance counts a stop 25 m straight above the target as a success."""
    climb = np.array([[100.0, 0.0, -z] for z in range(1, 26)])  # NED: up is -z
    log = make_log(
        np.concatenate([line(0, 100), climb]), stopped=True, end_reason="stop", commanded=line(0, 50)
    )
    assert not episode_success(log)
    got = one(log)
    assert got["SR"] == 0.0 and got["SPL"] == 0.0 and got["SDTW"] == 0.0
    assert got["NE"] == pytest.approx(25.0)


@pytest.mark.parametrize(("radius", "osr"), [(10.0, 0.0), (20.0, 100.0)])
def test_osr_uses_the_success_radius(radius: float, osr: float) -> None:
    """OSR compared against a fixed 20 m instead of ``success_radius``: a waypoint 15 m from the target counted
    with a 10 m radius."""
    log = make_log(line(0, 70), stopped=False, end_reason="collision", commanded=np.array([[85.0, 0, 0]]))
    assert one(log, success_radius=radius)["OSR"] == osr


def test_spl_subtracts_the_success_radius_from_the_reference_length() -> None:
    """SPL's ``L_gt`` used a fixed 20 m instead of ``success_radius`` (80 / 97 here instead of 95 / 97)."""
    log = make_log(line(0, 97), stopped=True, end_reason="stop")
    got = one(log, success_radius=5.0)
    assert got["SR"] == 100.0  # 3 m from the target
    assert got["SPL"] == pytest.approx(100.0 * 95.0 / 97.0)  # L_gt = 100 - 5, L_pred = 97


@pytest.mark.parametrize(
    ("waypoint", "radius"),
    [([90.0, 0.0, 0.0], 10.0), ([97.0, 4.0, 0.0], 5.0), ([80.0, 0.0, 0.0], 20.0)],
)
def test_a_waypoint_exactly_at_the_radius_counts_for_osr(waypoint: list[float], radius: float) -> None:
    """OSR's rule is ``<= success_radius``: a strict ``<`` dropped a waypoint exactly on the radius (distances
    10, 5 (a 3-4-5 triangle) and 20 m, exact in floating point)."""
    log = make_log(line(0, 30), stopped=False, end_reason="collision", commanded=np.array([waypoint]))
    assert one(log, success_radius=radius)["OSR"] == 100.0
    assert one(log, success_radius=np.nextafter(radius, 0.0))["OSR"] == 0.0


def test_metric_class_passes_its_success_radius_on() -> None:
    """NavigationMetrics dropped ``success_radius`` when calling navigation_values, so every radius gave the
    default 20 m's values (SR 100 / 2 here instead of 0)."""
    logs = [
        make_log(line(0, 90), stopped=True, end_reason="stop"),  # 10 m from the target: success at 20, not 5
        make_log(line(0, 85), stopped=False, end_reason="step_limit"),  # commanded x=85: OSR at 20, not 5
    ]
    metric = NavigationMetrics(success_radius=5.0)
    metric.update(logs)
    got = metric.compute()
    at_five = navigation_values(logs, success_radius=5.0)
    at_twenty = navigation_values(logs, success_radius=20.0)
    for name, values in at_five.items():
        assert float(got[name]) == pytest.approx(values.mean())
    assert float(got["SR"]) == 0.0 and float(got["OSR"]) == 0.0 and float(got["SPL"]) == 0.0
    assert at_twenty["SR"].mean() == 50.0 and at_twenty["OSR"].mean() == 100.0
