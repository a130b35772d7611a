"""ResultTable.mark_best (direction per metric, ties at the printed precision) and to_latex's escaping."""

from __future__ import annotations

import pytest

from dynfly.metrics.names import QUALITY_METRICS
from dynfly.metrics.tables import Block, Cell, ResultTable, Row, to_latex, to_markdown


def table_of(metric: str, means: list[float], labels: list[str] | None = None) -> ResultTable:
    """A one-column table (Test Seen, Full, ``metric``) with one measured row per mean."""
    column = ("test_seen", "full", metric)
    labels = labels or [f"method {i}" for i in range(len(means))]
    rows = [Row(label, {column: Cell(mean=m, std=0.1, n=3)}) for label, m in zip(labels, means)]
    return ResultTable(key="t", title="Results", columns=[column], blocks=[Block("measured", rows)])


def best_flags(table: ResultTable) -> list[bool]:
    return [cell.best for row in table.blocks[0].rows for cell in row.cells.values()]


@pytest.mark.parametrize("metric", QUALITY_METRICS)
def test_the_smallest_quality_value_is_marked_best(metric: str) -> None:
    """Lower is better for every quality metric: a fixed lower-is-better set of NE/ADE/FDE bolded the worst
    (largest) SmoothMean / TurnMean."""
    assert best_flags(table_of(metric, [0.5, 0.3, 0.9]).mark_best()) == [False, True, False]


def test_direction_of_navigation_metrics() -> None:
    """NE is better when smaller, SR when larger."""
    assert best_flags(table_of("NE", [12.0, 9.5, 30.0]).mark_best()) == [False, True, False]
    assert best_flags(table_of("SR", [12.0, 9.5, 30.0]).mark_best()) == [False, False, True]


@pytest.mark.parametrize(
    ("metric", "means", "flags"),
    [
        ("NE", [27.601, 27.604, 28.0], [True, True, False]),  # both print 27.60
        ("SR", [27.601, 27.604, 20.0], [True, True, False]),
        ("TurnMean", [0.1231, 0.1234, 0.2], [True, True, False]),  # 3 decimals: both print 0.123
        ("NE", [27.601, 27.606, 28.0], [True, False, False]),  # 27.60 vs 27.61: no tie
    ],
)
def test_ties_at_the_printed_precision_are_all_marked(
    metric: str, means: list[float], flags: list[bool]
) -> None:
    """Comparing unrounded means marked only one of two values that print the same (27.601 and 27.604 -> 27.60),
    so the table bolded one of two identical-looking numbers."""
    table = table_of(metric, means).mark_best()
    assert best_flags(table) == flags
    assert to_markdown(table).count("**") == 2 * sum(flags)


def test_latex_escapes_underscores_in_labels() -> None:
    r"""A row label such as ``head=flow_matching`` must come out as ``flow\_matching``: a bare ``_`` outside math
    mode stops LaTeX."""
    table = table_of("NE", [10.0, 12.0], labels=["a_b", "head=flow_matching"])
    text = to_latex(table)
    assert r"a\_b" in text and r"head=flow\_matching" in text
    assert "_" not in text.replace(r"\_", "")
