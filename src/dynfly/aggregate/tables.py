"""Jobs grouped into the paper's rows, cells as mean +- std over seeds, tables and the sensitivity figure."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from dynfly.aggregate.jobs import Job, SweepStatus
from dynfly.aggregate.open_loop_tables import as_open_loop, figure_as_open_loop, open_loop_only
from dynfly.aggregate.overrides import Overrides, same_value, split_override, value_string, without_seed
from dynfly.errors import ConfigError
from dynfly.metrics.names import (
    CLOSED_LOOP_METRICS,
    DIFFICULTIES,
    NAVIGATION_METRICS,
    OPEN_LOOP_METRICS,
    REPORT_SPLITS,
)
from dynfly.metrics.tables import Block, Cell, ResultTable, Row
from dynfly.paper_tables import PUBLISHED_SOURCE, paper_table

log = logging.getLogger(__name__)


@dataclass
class Group:
    label: str
    overrides: Overrides  # without seed
    jobs: list[Job]


def _row_specs(spec: DictConfig | dict | None) -> list[tuple[str, list[tuple[str, str]]]]:
    if not spec:
        return []
    rows = []
    for label, selector in (
        OmegaConf.to_container(spec).items() if isinstance(spec, DictConfig) else spec.items()
    ):
        if not isinstance(selector, dict) or not selector:
            raise ConfigError(f"dynfly_table.rows.{label} must map override keys to values, got {selector!r}")
        rows.append((str(label), [(str(k).lstrip("+~"), value_string(v)) for k, v in selector.items()]))
    return rows


def _matches(overrides: Overrides, selector: list[tuple[str, str]]) -> bool:
    pairs = [split_override(o) for o in overrides]
    return all(any(k == key and same_value(v, value) for k, v in pairs) for key, value in selector)


def group_jobs(status: SweepStatus, row_spec: DictConfig | dict | None) -> list[Group]:
    """Groups of finished and incomplete jobs by non-seed overrides, labelled and ordered by ``row_spec``."""
    keys: list[Overrides] = []
    for overrides in [*(status.expected or []), *status.done]:
        key = without_seed(overrides)
        if key not in keys:
            keys.append(key)
    by_key = {k: [j for o, j in status.done.items() if without_seed(o) == k] for k in keys}
    specs = _row_specs(row_spec)
    labelled: dict[str, list[Overrides]] = {label: [] for label, _ in specs}
    unlabelled: list[Overrides] = []
    for key in keys:
        candidates = [(len(sel), label) for label, sel in specs if _matches(key, sel)]
        if candidates:  # the most specific selector wins; among equals, the first row of the sweep file
            most = max(size for size, _ in candidates)
            labelled[next(label for size, label in candidates if size == most)].append(key)
        else:
            unlabelled.append(key)
    groups: list[Group] = []
    for label, members in labelled.items():
        if not members:
            groups.append(Group(label, (), []))  # a named row with no job at all: shown empty, never dropped
        for key in members:
            shared = set.intersection(*(set(m) for m in members)) if len(members) > 1 else set(key)
            extra = [o for o in key if o not in shared]
            name = f"{label} [{', '.join(extra)}]" if extra else label
            groups.append(Group(name, key, by_key[key]))
    # rows without a name are named by the overrides that tell them apart (all of them where only one is left)
    common = set.intersection(*(set(k) for k in unlabelled)) if len(unlabelled) > 1 else set()
    for key in unlabelled:
        own = [o for o in key if o not in common]
        groups.append(Group(", ".join(own) or "(no overrides)", key, by_key[key]))
    return groups


def _value(job: Job, split: str, level: str, metric: str) -> float | None:
    """The job's metric, None where absent or NaN (a finished job's values are numbers: ``jobs.bad_value`` fails
    the job at load otherwise). A job without a closed-loop report gives its open-loop test's for the Full level
    (a source without a world: ``open_loop_test.<split>.<metric>``, over every sample of the split); a closed-loop
    value that is absent or NaN stays empty, never an open-loop one (SmoothMean of flown paths vs of plans)."""
    result = job.result or {}
    closed_loop = result.get("closed_loop")
    if closed_loop:
        value = closed_loop.get(split, {}).get(level, {}).get(metric)
    elif level == "full":
        value = result.get("open_loop_test", {}).get(split, {}).get(metric)
    else:
        value = None
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def measured_cell(jobs: Sequence[Job], column: tuple[str, str, str]) -> tuple[Cell, list[float]]:
    values = [v for v in (_value(j, *column) for j in jobs) if v is not None]
    n = len(values)
    if n == 0:
        return Cell(n=0), values
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else math.nan
    return Cell(mean=mean, std=std, n=n), values


#: the keys a sweep file's ``dynfly_table`` block, its figure and a table's improvement row may hold
TABLE_KEYS = frozenset({"name", "dataset", "rows", "tables", "figure"})
TABLE_SPEC_KEYS = frozenset({"key", "title", "paper", "splits", "difficulties", "metrics", "improvement"})
FIGURE_KEYS = frozenset({"x", "title", "split", "difficulty", "metrics"})
IMPROVEMENT_KEYS = frozenset({"label", "of", "over"})
#: the metrics a table's columns may hold: every metric of a job's closed-loop report and of its open-loop test
TABLE_METRICS: tuple[str, ...] = CLOSED_LOOP_METRICS + OPEN_LOOP_METRICS


def _check_keys(where: str, block: object, known: frozenset[str]) -> None:
    if not isinstance(block, dict):
        raise ConfigError(f"{where} must be a mapping, got {block!r}")
    unknown = set(block) - known
    if unknown:
        raise ConfigError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(known)}")


def _check_difficulties(where: str, levels: Sequence[str]) -> None:
    _check_names(where, "difficulties", levels, DIFFICULTIES)


def _check_names(where: str, what: str, names: object, known: Sequence[str]) -> None:
    """``names`` must be a list of ``known`` names; one that is not (a misspelt split or metric) would give a
    column of empty cells beside jobs that all finished."""
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{where}={names!r}: expected a list of {what}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"{where}: unknown {what} {unknown}; known: {list(known)}")


def _check_table_spec(where: str, spec: dict, splits: Sequence[str]) -> None:
    """The names of one ``dynfly_table.tables[i]`` entry (``splits``: those a report can hold and the jobs')."""
    from dynfly.paper_tables import PAPER_TABLES

    _check_keys(where, spec, TABLE_SPEC_KEYS)
    if spec.get("difficulties"):
        _check_difficulties(f"{where}.difficulties", spec["difficulties"])
    if spec.get("splits"):
        _check_names(f"{where}.splits", "splits", spec["splits"], splits)
    if spec.get("metrics"):
        _check_names(f"{where}.metrics", "metrics", spec["metrics"], TABLE_METRICS)
    if spec.get("paper") is not None and spec["paper"] not in PAPER_TABLES:
        raise ConfigError(
            f"{where}.paper={spec['paper']!r}: no published table of that name; known: {list(PAPER_TABLES)}"
        )
    if spec.get("improvement"):
        _check_keys(f"{where}.improvement", spec["improvement"], IMPROVEMENT_KEYS)


def table_specs(config: DictConfig | None, jobs: Sequence[Job]) -> list[dict]:
    """The tables of a ``dynfly_table`` block with their defaults filled in; a misspelt key or difficulty anywhere
    in the block (its figure included) is an error rather than a silently default or empty table."""
    table_cfg = OmegaConf.to_container(config, resolve=False) if config is not None else {}
    _check_keys("dynfly_table", table_cfg, TABLE_KEYS)
    figure = table_cfg.get("figure")
    if figure:
        _check_keys("dynfly_table.figure", figure, FIGURE_KEYS)
        if "x" not in figure:
            raise ConfigError("dynfly_table.figure: key 'x' (the swept override on the x axis) is missing")
        _check_difficulties("dynfly_table.figure.difficulty", [figure.get("difficulty", "full")])
    specs = table_cfg.get("tables") or [{}]
    if not isinstance(specs, list):
        raise ConfigError(f"dynfly_table.tables must be a list of tables, got {specs!r}")
    name = table_cfg.get("name") or "results"
    open_loop = open_loop_only(jobs)  # a source without a world: its tables default to the open-loop test's
    block = "open_loop_test" if open_loop else "closed_loop"
    found = {s for j in jobs if j.ok for s in (j.result or {}).get(block) or {}}
    others = sorted(found - set(REPORT_SPLITS))  # splits of the jobs' own beyond the report's
    present = [s for s in REPORT_SPLITS if s in found] + others
    if not present:  # no finished job (all failed): the report's splits as empty cells, the rows still listed
        present = list(REPORT_SPLITS)
    out = []
    for i, spec in enumerate(specs):
        _check_table_spec(f"dynfly_table.tables[{i}]", spec, [*REPORT_SPLITS, *others])
        key = spec.get("key") or (name if len(specs) == 1 else f"{name}_{i}")
        filled = {
            "key": key,
            "title": spec.get("title") or key,
            "paper": spec.get("paper"),
            "splits": list(spec.get("splits") or present),
            "difficulties": list(spec.get("difficulties") or DIFFICULTIES),
            "metrics": list(spec.get("metrics") or NAVIGATION_METRICS),
            "improvement": spec.get("improvement"),
            "note": None,
        }
        out.append({**filled, **as_open_loop(key, spec)} if open_loop else filled)
    return out


def figure_spec(config: DictConfig | None, jobs: Sequence[Job]) -> tuple[dict | None, str | None]:
    """The ``dynfly_table.figure`` block (None when absent) for ``jobs``, and a note when jobs that ran an
    open-loop test alone made it draw other metrics than it names (see :func:`figure_as_open_loop`)."""
    figure = config.get("figure") if config is not None else None
    if not figure:
        return None, None
    figure = OmegaConf.to_container(figure, resolve=False)
    return figure_as_open_loop(figure) if open_loop_only(jobs) else (figure, None)


def build_table(spec: dict, groups: Sequence[Group], dataset: str) -> ResultTable:
    """The measured block (one row per group) and, when ``spec['paper']`` names one, the published block."""
    columns = [(s, d, m) for s in spec["splits"] for d in spec["difficulties"] for m in spec["metrics"]]
    measured = Block(f"measured, {dataset}")
    for group in groups:
        measured.rows.append(Row(group.label, {c: measured_cell(group.jobs, c)[0] for c in columns}))
    improvement = spec.get("improvement")
    if improvement:
        measured.rows.append(_improvement_row(measured, improvement, columns))
    blocks = [measured]
    notes = [spec["note"]] if spec.get("note") else []
    if spec.get("paper"):
        paper = paper_table(spec["paper"])
        notes.append(f"Published rows: the paper's table {paper.tex_label}, {paper.caption}.")
        published = Block(PUBLISHED_SOURCE)
        for row in paper.rows:
            label = f"{row.label} ({row.group})" if row.group else row.label
            cells = {}
            for split, level, metric in columns:
                value = row.values.get(level, {}).get(metric) if split == paper.split else None
                cells[(split, level, metric)] = Cell(mean=math.nan if value is None else value, n=None)
            published.rows.append(Row(label, cells, summary=row.label == "Improvement"))
        blocks.append(published)
    return ResultTable(spec["key"], spec["title"], columns, blocks, notes).mark_best()


def _improvement_row(block: Block, spec: dict, columns: list) -> Row:
    rows = {r.label: r for r in block.rows}
    of, over = spec.get("of"), spec.get("over")
    if of not in rows or over not in rows:
        raise ConfigError(
            f"dynfly_table improvement: rows {of!r} and {over!r} must both exist; rows: {list(rows)}"
        )
    cells = {}
    for c in columns:
        a, b = rows[of].cells[c], rows[over].cells[c]
        n = min(a.n or 0, b.n or 0)
        cells[c] = Cell(n=n) if a.empty or b.empty else Cell(mean=a.mean - b.mean, n=n)
    return Row(spec.get("label", "Improvement"), cells, summary=True)


def render_figure(spec: dict, groups: Sequence[Group], out_dir: Path, name: str) -> list[Path]:
    from dynfly.metrics.figures import sensitivity_figure

    x_key = str(spec["x"]).lstrip("+~")
    split, level = spec.get("split", "test_unseen"), spec.get("difficulty", "full")
    at: dict[float, Group] = {}  # one row per x: two rows at one x (another axis swept) cannot be one point
    for group in groups:
        value = next((v for k, v in map(split_override, group.overrides) if k == x_key), None)
        if value is None:
            continue
        try:
            x = float(value)
        except ValueError:
            raise ConfigError(
                f"dynfly_table.figure.x={x_key}: row {group.label!r} has {x_key}={value!r}, not a number"
            ) from None
        if x in at:
            raise ConfigError(
                f"dynfly_table.figure.x={x_key}: rows {at[x].label!r} and {group.label!r} both have "
                f"{x_key}={value}; the figure needs one row per value (aggregate with --no-figure)"
            )
        at[x] = group
    points: dict[str, dict[float, list[float]]] = {}
    for metric in spec.get("metrics") or NAVIGATION_METRICS:
        points[metric] = {}
        for x, group in at.items():
            values = measured_cell(group.jobs, (split, level, metric))[1]
            if values:
                points[metric][x] = values
    if not any(points.values()):
        log.warning("figure %s: no finished job has %s/%s values for %s", name, split, level, x_key)
        return []
    return sensitivity_figure(
        points,
        x_label=x_key,
        split=split,
        difficulty=level,
        path_stem=out_dir / name,
        title=spec.get("title", ""),
    )
