"""Result tables in the paper's layout, rendered as Markdown, LaTeX (booktabs), CSV and rich.

A :class:`ResultTable` has columns ``(split, difficulty, metric)`` and blocks of rows (e.g. ``measured,
embedded`` and ``published, OpenUAV``). A cell is a mean over seeds with its sample standard deviation and the
number of seeds ``n``; published cells have ``n = None``. The best mean of each column is marked per block
(lower is better for NE and the quality metrics, higher otherwise; ties at the printed precision are all
marked); summary rows such as
"Improvement" are never marked. A table's ``notes`` (where its published rows come from, what it shows in place of
what was asked) follow the Markdown table and open the LaTeX one as comments.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from dynfly.atomic import atomic_write, atomic_write_text
from dynfly.metrics.names import DIFFICULTY_LABELS, QUALITY_METRICS, SPLIT_LABELS, arrow, lower_is_better

Column = tuple[str, str, str]  # (split, difficulty, metric)


@dataclass
class Cell:
    """Mean and sample std (``ddof=1``; NaN for n < 2) over ``n`` seeds; ``n=None`` for a published value."""

    mean: float = math.nan
    std: float = math.nan
    n: int | None = 0
    best: bool = False

    @property
    def empty(self) -> bool:
        return self.mean is None or math.isnan(self.mean)


@dataclass
class Row:
    label: str
    cells: dict[Column, Cell]
    summary: bool = False  # a derived row (e.g. an improvement): shown, never marked best


@dataclass
class Block:
    title: str
    rows: list[Row] = field(default_factory=list)


@dataclass
class ResultTable:
    key: str
    title: str
    columns: list[Column]
    blocks: list[Block]
    notes: list[str] = field(default_factory=list)

    def mark_best(self) -> ResultTable:
        """Flag the best mean of every column within each block; ties at the printed precision are all marked."""
        for block in self.blocks:
            for column in self.columns:
                digits = digits_for(column[2])
                cells = [r.cells[column] for r in block.rows if not r.summary and column in r.cells]
                values = [round(c.mean, digits) for c in cells if not c.empty]
                if not values:
                    continue
                best = min(values) if lower_is_better(column[2]) else max(values)
                for c in cells:
                    c.best = not c.empty and round(c.mean, digits) == best
        return self


def digits_for(metric: str) -> int:
    return 3 if metric in QUALITY_METRICS else 2


def _number(cell: Cell, metric: str) -> str:
    return f"{cell.mean:.{digits_for(metric)}f}"


def cell_text(cell: Cell, metric: str, *, bold: tuple[str, str] = ("**", "**")) -> str:
    """``27.60 ± 1.23 (n=3)`` (the mean wrapped in ``bold`` when best); ``-`` for an empty measured cell."""
    if cell.empty:
        return "-" if cell.n is None else f"- (n={cell.n})"
    text = _number(cell, metric)
    if cell.best:
        text = f"{bold[0]}{text}{bold[1]}"
    if cell.n is None:
        return text
    if cell.n >= 2 and not math.isnan(cell.std):
        text += f" ± {cell.std:.{digits_for(metric)}f}"
    return f"{text} (n={cell.n})"


def column_header(column: Column, with_split: bool) -> str:
    split, level, metric = column
    head = f"{DIFFICULTY_LABELS.get(level, level)} {metric}{arrow(metric)}"
    return f"{SPLIT_LABELS.get(split, split)} · {head}" if with_split else head


def _several_splits(table: ResultTable) -> bool:
    return len({c[0] for c in table.columns}) > 1


def _title_split(table: ResultTable) -> str | None:
    """The one split of a single-split table, for its title, unless the title already names it."""
    if _several_splits(table):
        return None
    label = SPLIT_LABELS.get(table.columns[0][0], table.columns[0][0])
    return None if label in table.title else label


def to_markdown(table: ResultTable) -> str:
    """A GitHub Markdown table: one header row, a bold block-title row before each block."""
    with_split = _several_splits(table)
    split = _title_split(table)
    lines = [f"### {table.title}" + (f" ({split})" if split else ""), ""]
    lines.append("| Method | " + " | ".join(column_header(c, with_split) for c in table.columns) + " |")
    lines.append("|:--|" + "--:|" * len(table.columns))
    for block in table.blocks:
        lines.append(f"| *{block.title}* |" + " |" * len(table.columns))
        for row in block.rows:
            cells = [cell_text(row.cells.get(c, Cell()), c[2]) for c in table.columns]
            lines.append(f"| {_md_escape(row.label)} | " + " | ".join(cells) + " |")
    for note in table.notes:
        lines += ["", f"*{note}*"]
    return "\n".join(lines) + "\n"


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


_LATEX_SPECIAL = {
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "\\": r"\textbackslash{}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "[": "{[}",  # a row starting with [ would read as the optional argument of the previous row's \\
    "]": "{]}",
}


def _tex(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text).replace("±", r"$\pm$").replace("·", r"$\cdot$")


def _tex_cell(cell: Cell, metric: str) -> str:
    if cell.empty:
        return "--" if cell.n is None else r"--\,{\tiny(0)}"
    number = _number(cell, metric)
    text = rf"\textbf{{{number}}}" if cell.best else number
    if cell.n is None:
        return text
    if cell.n >= 2 and not math.isnan(cell.std):
        text += rf"\,{{\scriptsize$\pm${cell.std:.{digits_for(metric)}f}}}"
    return text + rf"\,{{\tiny({cell.n})}}"


def to_latex(table: ResultTable) -> str:
    """A booktabs ``tabular`` with multicolumn split / difficulty groups, arrows and bold best values."""
    cols = table.columns
    out = [f"% {table.title}", *(f"% {note}" for note in table.notes)]
    out += [r"\begin{tabular}{l" + "c" * len(cols) + "}", r"\toprule"]
    for depth in ((0,) if _several_splits(table) else ()) + (1,):
        spans = _spans([c[: depth + 1] for c in cols])
        names = [
            SPLIT_LABELS.get(key[0], key[0]) if depth == 0 else DIFFICULTY_LABELS.get(key[1], key[1])
            for key, _, _ in spans
        ]
        cells = [
            rf"\multicolumn{{{width}}}{{c}}{{\textbf{{{_tex(name)}}}}}"
            for (_, _, width), name in zip(spans, names)
        ]
        out.append(" & ".join(["", *cells]) + r" \\")
        out.append(
            " ".join(rf"\cmidrule(lr){{{start + 2}-{start + width + 1}}}" for _, start, width in spans)
        )
    out.append(
        " & ".join(
            [
                "Method",
                *(
                    _tex(f"{c[2]}") + ("$\\downarrow$" if lower_is_better(c[2]) else "$\\uparrow$")
                    for c in cols
                ),
            ]
        )
        + r" \\"
    )
    for block in table.blocks:
        out.append(r"\midrule")
        out.append(rf"\multicolumn{{{len(cols) + 1}}}{{l}}{{\textit{{{_tex(block.title)}}}}} \\")
        for row in block.rows:
            cells = [_tex_cell(row.cells.get(c, Cell()), c[2]) for c in cols]
            out.append(" & ".join([_tex(row.label), *cells]) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def _spans(keys: list[tuple[str, ...]]) -> list[tuple[tuple[str, ...], int, int]]:
    """Runs of equal consecutive keys: (key, start index, width)."""
    spans: list[tuple[tuple[str, ...], int, int]] = []
    for i, key in enumerate(keys):
        if spans and spans[-1][0] == key:
            spans[-1] = (key, spans[-1][1], spans[-1][2] + 1)
        else:
            spans.append((key, i, 1))
    return spans


def write_csv(table: ResultTable, path: Path) -> None:
    """The paper layout as CSV: one row per method, one column per (split, difficulty, metric), cells as in
    Markdown (best marked ``**``), plus a ``source`` column naming the block."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["source", "method", *(column_header(c, True) for c in table.columns)])
        for block in table.blocks:
            for row in block.rows:
                cells = [cell_text(row.cells.get(c, Cell()), c[2]) for c in table.columns]
                writer.writerow([block.title, row.label, *cells])


def write_long_csv(table: ResultTable, path: Path) -> None:
    """Tidy CSV: one line per (source, method, split, difficulty, metric) with mean, std, n and best (0/1)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["source", "method", "split", "difficulty", "metric", "mean", "std", "n", "best"])
        for block in table.blocks:
            for row in block.rows:
                for column in table.columns:
                    cell = row.cells.get(column, Cell())
                    n = "" if cell.n is None else cell.n
                    writer.writerow(
                        [
                            block.title,
                            row.label,
                            *column,
                            _csv_float(cell.mean),
                            _csv_float(cell.std),
                            n,
                            int(cell.best),
                        ]
                    )


def _csv_float(value: Any) -> str:
    return "" if value is None or math.isnan(value) else repr(float(value))


def to_rich(table: ResultTable, difficulties: Sequence[str] | None = None) -> Any:
    """A ``rich.table.Table`` of ``table`` (best values bold): every column, or those of ``difficulties`` alone
    (e.g. ``("full",)``)."""
    from rich.markup import escape
    from rich.table import Table

    if difficulties is not None:
        table = replace(table, columns=[c for c in table.columns if c[1] in difficulties])
    with_split = _several_splits(table)
    split = _title_split(table)
    out = Table(title=escape(f"{table.title} — {split}" if split else table.title))
    labels = [row.label for block in table.blocks for row in block.rows]
    # the row names stay readable however many columns share the rest of the width
    out.add_column("Method", style="bold", min_width=min(max(map(len, labels), default=6), 32))
    for column in table.columns:
        out.add_column(escape(column_header(column, with_split).replace(" ", "\n", 1)), justify="right")
    for b, block in enumerate(table.blocks):
        out.add_row(
            f"[italic]{escape(block.title)}[/italic]", *([""] * len(table.columns)), end_section=False
        )
        for r, row in enumerate(block.rows):
            cells = [
                cell_text(row.cells.get(c, Cell()), c[2], bold=("[bold]", "[/bold]")) for c in table.columns
            ]
            last = r == len(block.rows) - 1 and b < len(table.blocks) - 1
            out.add_row(escape(row.label), *cells, end_section=last)  # labels hold [key=value] overrides
    return out


def write_table(table: ResultTable, directory: Path) -> dict[str, Path]:
    """Write ``<key>.md``, ``<key>.tex``, ``<key>.csv`` and ``<key>.long.csv`` into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": directory / f"{table.key}.md",
        "latex": directory / f"{table.key}.tex",
        "csv": directory / f"{table.key}.csv",
        "long_csv": directory / f"{table.key}.long.csv",
    }
    # each through a temporary sibling: tables rebuilt while a sweep's reruns land are never read half written
    atomic_write_text(paths["markdown"], to_markdown(table))
    atomic_write_text(paths["latex"], to_latex(table))
    atomic_write(paths["csv"], lambda tmp: write_csv(table, tmp))
    atomic_write(paths["long_csv"], lambda tmp: write_long_csv(table, tmp))
    return paths
