"""The rich console every dynfly table prints to, the rule for tables wider than it, and the progress bars."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def wide_console(console: Any = None) -> Any:
    """``console``, or a new rich Console on stdout that is 220 columns wide when stdout is not a terminal
    (log files and CI), so wide paper tables are not squeezed into 80 columns."""
    from rich.console import Console

    if console is not None:
        return console
    console = Console()
    return console if console.is_terminal else Console(width=220)


def print_within_width(
    console: Any,
    table_of: Callable[[Sequence[str] | None], Any],
    rest_in: str,
    levels: Sequence[str] = ("full", "easy", "hard"),
) -> None:
    """Print the rich table ``table_of(None)`` (the columns of every difficulty in ``levels``) where its columns fit
    ``console``'s width unwrapped; else the same rows with one difficulty's columns alone (Full where the table has
    it), captioned with where the others are (``rest_in``, e.g. a file; "" for no place), so that no cell is
    folded. A table of one difficulty has nothing to leave out and prints whole."""
    from rich.measure import Measurement

    wide = table_of(None)
    # measured against any width: at the console's own, rich clamps the maximum to it
    unbounded = console.options.update_width(1 << 20)
    if len(levels) <= 1 or Measurement.get(console, unbounded, wide).maximum <= console.width:
        console.print(wide)
        return
    kept = "full" if "full" in levels else levels[0]
    table = table_of((kept,))
    others = " / ".join(level.capitalize() for level in levels if level != kept)
    table.caption = f"{kept.capitalize()} only; {others}" + (f" in {rest_in}" if rest_in else "")
    console.print(table)


def progress_bar(label: str, enabled: bool = True) -> Any:
    """A transient rich progress bar (``label`` before each task's description, then the bar, done / total and
    the time taken), shown only on a terminal: redirected to a file it would leave blank lines behind."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn(f"[bold]{label}[/] {{task.description}}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        disable=not (enabled and Console().is_terminal),
        transient=True,
    )
