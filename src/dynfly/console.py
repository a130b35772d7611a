"""The rich console every dynfly table prints to, and the rule for tables wider than it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def wide_console(console: Any = None) -> Any:
    """``console``, or a new rich Console on stdout that is 220 columns wide when stdout is not a terminal
    (log files and CI), so wide paper tables are not squeezed into 80 columns."""
    from rich.console import Console

    if console is not None:
        return console
    console = Console()
    return console if console.is_terminal else Console(width=220)


def print_within_width(console: Any, wide: Any, narrow: Callable[[], Any], note: str) -> None:
    """Print the rich table ``wide`` where its columns fit ``console``'s width unwrapped; else ``narrow()`` (the same
    rows, fewer columns), captioned with ``note`` (where the other columns are), so that no cell is folded."""
    from rich.measure import Measurement

    # measured against any width: at the console's own, rich clamps the maximum to it
    unbounded = console.options.update_width(1 << 20)
    if Measurement.get(console, unbounded, wide).maximum <= console.width:
        console.print(wide)
        return
    table = narrow()
    table.caption = note
    console.print(table)
