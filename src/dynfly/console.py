"""The rich console every dynfly table prints to."""

from __future__ import annotations

from typing import Any


def wide_console(console: Any = None) -> Any:
    """``console``, or a new rich Console on stdout that is 220 columns wide when stdout is not a terminal
    (log files and CI), so wide paper tables are not squeezed into 80 columns."""
    from rich.console import Console

    if console is not None:
        return console
    console = Console()
    return console if console.is_terminal else Console(width=220)
