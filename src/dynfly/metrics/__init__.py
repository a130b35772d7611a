"""Closed- and open-loop metrics of dynfly (exact DTW, OpenUAV navigation metrics, trajectory quality).

The torchmetrics classes and the report are imported lazily, so ``dynfly.metrics.names`` and
``dynfly.metrics.dtw`` stay cheap to import.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "dtw_batch": "dynfly.metrics.dtw",
    "dtw_ragged": "dynfly.metrics.dtw",
    "NavigationMetrics": "dynfly.metrics.navigation",
    "navigation_values": "dynfly.metrics.navigation",
    "episode_success": "dynfly.metrics.navigation",
    "TrajectoryQuality": "dynfly.metrics.quality",
    "path_quality": "dynfly.metrics.quality",
    "batch_quality": "dynfly.metrics.quality",
    "quality_values": "dynfly.metrics.quality",
    "OpenLoopError": "dynfly.metrics.open_loop",
    "closed_loop_report": "dynfly.metrics.report",
    "print_report": "dynfly.metrics.report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'dynfly.metrics' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
