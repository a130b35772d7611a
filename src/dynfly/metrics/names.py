"""Names and directions of the closed-loop metrics, shared by the report, the aggregator and the paper tables.

Importing this module is cheap (no torch, no torchmetrics), so the sweep aggregator can use it.
"""

from __future__ import annotations

#: Navigation metrics in the paper's column order (NE in metres, the others in percent).
NAVIGATION_METRICS: tuple[str, ...] = ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL")
#: Trajectory-quality metrics (Smooth*: metres per step^2, Turn*: radians).
QUALITY_METRICS: tuple[str, ...] = ("SmoothMean", "SmoothVar", "TurnMean", "TurnVar")
CLOSED_LOOP_METRICS: tuple[str, ...] = NAVIGATION_METRICS + QUALITY_METRICS
#: Open-loop waypoint errors (metres).
OPEN_LOOP_METRICS: tuple[str, ...] = ("ADE", "FDE")

#: Metrics where a smaller value is better; every other metric is better when larger.
LOWER_IS_BETTER: frozenset[str] = frozenset({"NE", "ADE", "FDE", *QUALITY_METRICS})

#: Reported splits in the paper's row order; ``test_unseen`` is the union of the two unseen splits.
REPORT_SPLITS: tuple[str, ...] = ("test_seen", "unseen_map", "unseen_object", "test_unseen")
UNSEEN_SPLITS: tuple[str, ...] = ("unseen_map", "unseen_object")
DIFFICULTIES: tuple[str, ...] = ("full", "easy", "hard")

SPLIT_LABELS: dict[str, str] = {
    "test_seen": "Test Seen",
    "unseen_map": "Unseen Map",
    "unseen_object": "Unseen Object",
    "test_unseen": "Test Unseen",
}
DIFFICULTY_LABELS: dict[str, str] = {"full": "Full", "easy": "Easy", "hard": "Hard"}


def lower_is_better(metric: str) -> bool:
    """True when a smaller value of ``metric`` is better (NE, ADE/FDE, the quality metrics)."""
    return metric in LOWER_IS_BETTER


def arrow(metric: str) -> str:
    """The paper's direction mark for a column header: a down arrow for lower-is-better, else an up arrow."""
    return "↓" if lower_is_better(metric) else "↑"
