"""Report rows at their edges: a ratio exactly at the target passes, and the table marks pass and fail."""

from __future__ import annotations

import io
import re

import pytest

from dynfly.bench.report import Report, latency_row, speedup_row


def test_a_ratio_exactly_at_the_target_passes() -> None:
    """The target is a minimum ratio: meeting it (a latency exactly at the budget) is a pass."""
    assert speedup_row("s", "x", 2.0, "peer", 2.0, "it/s", 1.0).passed is True
    at_budget = latency_row("s", "graph", 0.003, "issue budget", 0.003, 1.0)
    assert at_budget.ratio == pytest.approx(1.0) and at_budget.passed is True
    assert latency_row("s", "graph", 0.004, "issue budget", 0.003, 1.0).passed is False


def test_table_marks_passing_and_failing_rows() -> None:
    """Each row's line shows its ratio, its target and yes / no by the ratio against the target."""
    from rich.console import Console

    rows = [
        speedup_row("s", "alpha", 4.0, "peer", 2.0, "it/s", 1.5),
        speedup_row("s", "beta", 1.0, "peer", 2.0, "it/s", 1.5),
        speedup_row("s", "gamma", 3.0, "peer", 1.0, "it/s", None),
    ]
    out = io.StringIO()
    Report(rows, {"mode": "smoke"}).print_table(Console(file=out, width=200, color_system=None))
    lines = {
        name: next(line for line in out.getvalue().splitlines() if name in line)
        for name in ("alpha", "beta", "gamma")
    }
    words = {name: set(re.findall(r"[\w.=>]+", line)) for name, line in lines.items()}
    assert {"yes", "2", "1.5"} <= words["alpha"] and "no" not in words["alpha"]
    assert {"no", "0.5", "1.5"} <= words["beta"] and "yes" not in words["beta"]
    assert not {"yes", "no"} & words["gamma"]  # informative row: no target, no mark
