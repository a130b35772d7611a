"""The tables of a sweep whose jobs ran an open-loop test alone (a source without a world: ``data=openuav``
without its simulator, ``data=features``).

Such a job's ``metrics.json`` holds ``open_loop_test.<split>.<metric>`` (ADE, FDE and the plans' quality, one
value per split over all its samples) and an empty ``closed_loop``. A table or figure of the sweep file that names
closed-loop metrics (the shipped sweeps name the paper's SR, NDTW, ...) would print a column of empty cells for
each: here such a block keeps the metrics an open-loop test has, at the Full level (the only one it has), or falls
back to the open-loop defaults, and says what it replaced. The published rows are left out, being closed-loop.
"""

from __future__ import annotations

from collections.abc import Sequence

from dynfly.aggregate.jobs import Job
from dynfly.metrics.names import OPEN_LOOP_METRICS, QUALITY_METRICS

#: the metrics of a job's open-loop test (``dynfly.open_loop_test``)
OPEN_LOOP_TEST_METRICS: tuple[str, ...] = (*OPEN_LOOP_METRICS, *QUALITY_METRICS)
#: the default columns of a sweep whose jobs ran an open-loop test alone
OPEN_LOOP_TABLE_METRICS: tuple[str, ...] = (*OPEN_LOOP_METRICS, "SmoothMean", "TurnMean")


def without_closed_loop(jobs: Sequence[Job]) -> list[Job]:
    """The finished ``jobs`` whose results hold no closed-loop report (the tables read nothing from them)."""
    return [j for j in jobs if j.ok and not (j.result or {}).get("closed_loop")]


def open_loop_only(jobs: Sequence[Job]) -> bool:
    """True when no finished job of ``jobs`` has a closed-loop report and one at least has an open-loop test."""
    finished = [j for j in jobs if j.ok]
    open_loop = without_closed_loop(finished)
    return len(open_loop) == len(finished) and any((j.result or {}).get("open_loop_test") for j in open_loop)


def open_loop_metrics(named: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """``named`` metrics (None: none named) split into those an open-loop test has, in their order, and those it
    has not; the kept list is the open-loop defaults where ``named`` keeps none."""
    named = list(named or ())
    kept = [m for m in named if m in OPEN_LOOP_TEST_METRICS]
    return kept or list(OPEN_LOOP_TABLE_METRICS), [m for m in named if m not in OPEN_LOOP_TEST_METRICS]


def as_open_loop(key: str, spec: dict) -> dict:
    """The ``metrics``, ``difficulties``, ``paper`` and ``note`` of table ``key`` (its ``dynfly_table.tables``
    entry ``spec``) for jobs that ran an open-loop test alone: the open-loop metrics it names (or the defaults)
    at the Full level, without the published rows; ``note`` says what of the entry changed (None: nothing)."""
    metrics, dropped = open_loop_metrics(spec.get("metrics"))
    changes = [f"{', '.join(metrics)} in place of the closed-loop {', '.join(dropped)}"] if dropped else []
    levels = [level for level in spec.get("difficulties") or () if level != "full"]
    if levels:
        changes.append(f"the Full level only (no {', '.join(levels)})")
    if spec.get("paper"):
        changes.append(f"no published rows (the paper's {spec['paper']} table is closed-loop)")
    note = f"table {key}: its jobs ran an open-loop test alone, so it shows " + "; ".join(changes)
    return {"metrics": metrics, "difficulties": ["full"], "paper": None, "note": note if changes else None}


def figure_as_open_loop(figure: dict) -> tuple[dict, str | None]:
    """A ``dynfly_table.figure`` block for jobs that ran an open-loop test alone: its open-loop metrics (or the
    defaults) at the Full level, and a note naming what it replaced (None when nothing)."""
    metrics, dropped = open_loop_metrics(figure.get("metrics"))
    level = figure.get("difficulty", "full")
    changes = [f"{', '.join(metrics)} in place of the closed-loop {', '.join(dropped)}"] if dropped else []
    if level != "full":
        changes.append(f"the Full level in place of {level}")
    note = "figure: its jobs ran an open-loop test alone, so it draws " + "; ".join(changes)
    return {**figure, "metrics": metrics, "difficulty": "full"}, note if changes else None
