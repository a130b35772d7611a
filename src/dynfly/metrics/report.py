"""The closed-loop report: every metric per split and difficulty, shaped like the paper's tables.

``closed_loop_report(logs)`` returns ``report[split][difficulty][metric]`` with

- split in ``test_seen``, ``unseen_map``, ``unseen_object`` and ``test_unseen`` (the union of the two unseen
  splits); a split with no episode in ``logs`` is omitted (``test_unseen`` is present when either unseen split is);
  episodes of any other split (e.g. ``val``) are reported under their own split name after these;
- difficulty in ``full`` (all episodes of the split), ``easy``, ``hard``;
- metric: NDTW, SDTW, NE, SR, OSR, SPL (percent, NE in metres), SmoothMean, SmoothVar, TurnMean, TurnVar, and
  ``n`` (the number of episodes in the cell).

Every value is the mean over the cell's episodes. An empty cell (e.g. a split with no hard episode) reports
``n = 0`` and NaN for every metric; the quality metrics average only the episodes that have them (NaN when none).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from dynfly.metrics.names import (
    CLOSED_LOOP_METRICS,
    DIFFICULTIES,
    DIFFICULTY_LABELS,
    NAVIGATION_METRICS,
    QUALITY_METRICS,
    REPORT_SPLITS,
    SPLIT_LABELS,
    UNSEEN_SPLITS,
    arrow,
)
from dynfly.metrics.navigation import navigation_values
from dynfly.metrics.quality import quality_values
from dynfly.types import EpisodeLog

Report = dict[str, dict[str, dict[str, float]]]


def closed_loop_report(logs: Sequence[EpisodeLog], eta: float = 3.0, success_radius: float = 20.0) -> Report:
    """Mean metrics of ``logs`` per split, difficulty and metric (see the module docstring for the layout)."""
    for log in logs:
        if log.difficulty not in ("easy", "hard"):
            raise ValueError(
                f"EpisodeLog {log.episode_id!r}: difficulty must be 'easy' or 'hard', got {log.difficulty!r}"
            )
    values = navigation_values(logs, eta, success_radius) | quality_values(logs)
    splits = np.array([log.split for log in logs], dtype=object)
    difficulty = np.array([log.difficulty for log in logs], dtype=object)

    members: dict[str, np.ndarray] = {}
    for split in REPORT_SPLITS[:-1]:
        if np.any(splits == split):
            members[split] = splits == split
    if any(s in members for s in UNSEEN_SPLITS):
        members["test_unseen"] = np.isin(splits, UNSEEN_SPLITS)
    for split in dict.fromkeys(splits.tolist()):
        if split not in members and split not in REPORT_SPLITS:
            members[split] = splits == split

    report: Report = {}
    for split, in_split in members.items():
        report[split] = {}
        for level in DIFFICULTIES:
            cell = in_split if level == "full" else in_split & (difficulty == level)
            report[split][level] = _cell(values, cell)
    return report


def _cell(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, float]:
    n = int(mask.sum())
    out: dict[str, float] = {"n": n}
    for name in CLOSED_LOOP_METRICS:
        picked = values[name][mask]
        picked = picked[~np.isnan(picked)]
        out[name] = float(picked.mean()) if len(picked) else float("nan")
    return out


def format_value(value: Any, digits: int = 2) -> str:
    """A table cell: ``-`` for a missing or NaN value, else the number with ``digits`` decimals."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.{digits}f}"


def print_report(report: Report, console: Any = None, where: str = "metrics.json") -> None:
    """Print ``report`` as two rich tables like the paper's: navigation metrics and trajectory quality.

    Rows are splits, column groups Full / Easy / Hard, headers carry the better-direction arrow; ``n`` is shown
    per group. On a console too narrow for all three groups the Full group is printed, with a caption pointing to
    ``where`` for the rest. ``console`` is a ``rich.console.Console`` (default:
    :func:`~dynfly.console.wide_console`).
    """
    from dynfly.console import print_within_width, wide_console

    console = wide_console(console)
    groups = (("Closed-loop navigation", NAVIGATION_METRICS, 2), ("Trajectory quality", QUALITY_METRICS, 3))
    for title, metrics, digits in groups:
        print_within_width(
            console,
            lambda levels, title=title, metrics=metrics, digits=digits: _report_table(
                report, title, metrics, digits, levels or DIFFICULTIES
            ),
            where,
        )


def _report_table(
    report: Report, title: str, metrics: Sequence[str], digits: int, levels: Sequence[str]
) -> Any:
    """One rich table of ``report``: a row per split, for each difficulty in ``levels`` its ``n`` and ``metrics``."""
    from rich.table import Table

    table = Table(title=title, show_lines=False)
    table.add_column("Split", style="bold")
    for level in levels:
        label = DIFFICULTY_LABELS[level]
        table.add_column(f"{label}\nn", justify="right")
        for metric in metrics:
            table.add_column(f"{label}\n{metric}{arrow(metric)}", justify="right")
    for split, cells in report.items():
        row = [SPLIT_LABELS.get(split, split)]
        for level in levels:
            cell = cells[level]
            row.append(str(int(cell["n"])))
            row.extend(format_value(cell[m], digits) for m in metrics)
        table.add_row(*row)
    return table
