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
