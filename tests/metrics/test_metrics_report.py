"""closed_loop_report layout (splits, difficulties, keys, empty cells) and print_report's tables."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from episode_fixtures import line, make_log
from rich.console import Console

from dynfly.metrics.names import CLOSED_LOOP_METRICS
from dynfly.metrics.navigation import navigation_values
from dynfly.metrics.report import closed_loop_report, print_report


def logs():
    return [
        make_log(
            line(0, 90), stopped=True, end_reason="stop", split="test_seen", difficulty="easy", episode_id="a"
        ),
        make_log(line(0, 30), stopped=False, end_reason="collision", split="test_seen", difficulty="easy"),
        make_log(line(0, 85), stopped=False, end_reason="step_limit", split="unseen_map", difficulty="hard"),
        make_log(line(0, 95), stopped=True, end_reason="stop", split="unseen_object", difficulty="easy"),
    ]


def test_report_shape_and_values() -> None:
    episodes = logs()
    report = closed_loop_report(episodes)
    assert list(report) == ["test_seen", "unseen_map", "unseen_object", "test_unseen"]
    for cells in report.values():
        assert list(cells) == ["full", "easy", "hard"]
        for cell in cells.values():
            assert set(cell) == {*CLOSED_LOOP_METRICS, "n"}
    values = navigation_values(episodes)
    assert report["test_seen"]["full"]["n"] == 2
    assert report["test_seen"]["full"]["SR"] == pytest.approx(50.0)
    assert report["test_seen"]["full"]["NE"] == pytest.approx((10.0 + 70.0) / 2)
    # test_unseen is the union of unseen_map and unseen_object
    assert report["test_unseen"]["full"]["n"] == 2
    assert report["test_unseen"]["full"]["NDTW"] == pytest.approx(values["NDTW"][2:].mean())
    assert report["test_unseen"]["hard"]["n"] == 1 and report["test_unseen"]["easy"]["SR"] == 100.0
    # an empty cell: n = 0 and NaN everywhere
    empty = report["test_seen"]["hard"]
    assert empty["n"] == 0 and all(math.isnan(empty[m]) for m in CLOSED_LOOP_METRICS)


def test_absent_splits_are_omitted() -> None:
    report = closed_loop_report(logs()[:2])
    assert list(report) == ["test_seen"]
    assert closed_loop_report([]) == {}


def test_bad_difficulty_is_named() -> None:
    bad = logs()[0]
    bad.difficulty = "medium"
    with pytest.raises(ValueError, match=r"'a'.*medium"):
        closed_loop_report([bad])


def test_print_report_has_the_paper_columns() -> None:
    buffer = io.StringIO()
    print_report(closed_loop_report(logs()), console=Console(file=buffer, width=400))
    text = buffer.getvalue()
    for header in ("NDTW↑", "NE↓", "SPL↑", "SmoothVar↓", "TurnMean↓", "Full", "Easy", "Hard"):
        assert header in text
    assert "Test Unseen" in text and "Unseen Object" in text
    assert f"{np.float64(40.0):.2f}" in text  # test_seen NE full = (10 + 70) / 2


def test_print_report_on_a_narrow_console_keeps_full_columns_unfolded_and_says_where_the_rest_are() -> None:
    buffer = io.StringIO()
    print_report(
        closed_loop_report(logs()), console=Console(file=buffer, width=100), where="run/metrics.json"
    )
    text = buffer.getvalue()
    assert "Easy" not in text.replace("Easy / Hard", "") and "Hard" not in text.replace("Easy / Hard", "")
    assert text.count("Full only; Easy / Hard in run/metrics.json") == 2
    assert f"{np.float64(40.0):.2f}" in text and "Unseen Object" in text  # cells and split names not folded
    assert max(len(line) for line in text.splitlines()) <= 100


def test_test_unseen_is_reported_when_only_unseen_map_was_evaluated() -> None:
    """``test_unseen`` needs ANY unseen split, not all of them: with ``all`` it went missing when only
    unseen_map was evaluated."""
    episodes = [
        make_log(line(0, 90), stopped=True, end_reason="stop", split="test_seen"),
        make_log(line(0, 85), stopped=False, end_reason="step_limit", split="unseen_map", difficulty="hard"),
        make_log(line(0, 95), stopped=True, end_reason="stop", split="unseen_map", difficulty="easy"),
    ]
    report = closed_loop_report(episodes)
    assert list(report) == ["test_seen", "unseen_map", "test_unseen"]
    for level in ("full", "easy", "hard"):
        assert report["test_unseen"][level] == pytest.approx(report["unseen_map"][level], nan_ok=True)
    assert report["test_unseen"]["full"]["n"] == 2
    assert report["test_unseen"]["full"]["NE"] == pytest.approx((15.0 + 5.0) / 2)
    assert report["test_unseen"]["full"]["SR"] == pytest.approx(50.0)


def test_other_splits_are_reported_under_their_own_name() -> None:
    """Episodes of a split outside the paper's (e.g. ``val``) were dropped from the report."""
    episodes = [
        make_log(line(0, 90), stopped=True, end_reason="stop", split="test_seen"),
        make_log(line(0, 85), stopped=False, end_reason="step_limit", split="val", difficulty="hard"),
        make_log(line(0, 30), stopped=False, end_reason="collision", split="val", difficulty="easy"),
    ]
    report = closed_loop_report(episodes)
    assert list(report) == ["test_seen", "val"]
    val = report["val"]["full"]
    values = navigation_values(episodes[1:])
    assert val["n"] == 2
    assert val["NE"] == pytest.approx((15.0 + 70.0) / 2)
    assert val["OSR"] == pytest.approx(50.0) and val["SR"] == 0.0
    assert val["NDTW"] == pytest.approx(values["NDTW"].mean())
    assert report["val"]["hard"]["NE"] == pytest.approx(15.0) and report["val"]["easy"]["n"] == 1
    assert list(closed_loop_report(episodes[1:])) == ["val"]


def test_quality_means_leave_out_episodes_without_quality_values() -> None:
    """An episode with fewer than three distinct flown points has NaN quality values; without the NaN filter
    its cell's quality means came out NaN instead of the mean over the other episodes."""
    episodes = [
        make_log(line(0, 20), stopped=False, end_reason="collision", episode_id="straight"),
        make_log(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]]), stopped=False, end_reason="collision"),
        make_log(np.array([[0.0, 0, 0], [0, 0, 0]]), stopped=False, end_reason="stuck", episode_id="stuck"),
    ]
    full = closed_loop_report(episodes)["test_seen"]["full"]
    assert full["n"] == 3
    assert full["TurnMean"] == pytest.approx(math.pi / 4, abs=1e-4)  # mean of (0, pi/2)
    assert full["SmoothMean"] == pytest.approx(math.sqrt(2.0) / 2)  # mean of (0, sqrt 2)
    assert full["SmoothVar"] == pytest.approx(0.0, abs=1e-12) and full["TurnVar"] == pytest.approx(
        0.0, abs=1e-8
    )
