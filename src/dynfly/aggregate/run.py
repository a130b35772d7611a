"""One aggregation of a sweep folder: tables written, missing jobs listed, the summary printed."""

from __future__ import annotations

import json
import math
import os
import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from rich.markup import escape

from dynfly.aggregate.jobs import Job, SweepStatus, find_jobs, sweep_status, yaml_problem
from dynfly.aggregate.open_loop_tables import open_loop_only, without_closed_loop
from dynfly.aggregate.overrides import expected_jobs
from dynfly.aggregate.rerun import rerun_commands
from dynfly.aggregate.tables import build_table, figure_spec, group_jobs, render_figure, table_specs
from dynfly.atomic import atomic_write_text
from dynfly.console import print_within_width, wide_console
from dynfly.errors import ConfigError, MissingFileError
from dynfly.metrics.tables import ResultTable, to_rich, write_table


@dataclass
class Aggregate:
    sweep_dir: Path
    status: SweepStatus
    tables: list[ResultTable]
    written: list[Path]
    rerun: list[list[str]]
    #: what the tables and the figure show in place of what the sweep file named
    notes: list[str] = field(default_factory=list)


#: the keys of multirun.yaml the aggregation reads (Hydra always writes them)
MULTIRUN_KEYS = ("hydra.overrides.task", "hydra.job.config_name")


def load_multirun(sweep_dir: Path) -> DictConfig:
    """``sweep_dir/multirun.yaml``; a ``ConfigError`` naming the file when it is absent, unreadable, not YAML,
    or not a mapping with a ``hydra`` mapping in it (what Hydra writes)."""
    path = sweep_dir / "multirun.yaml"
    if not path.exists():
        raise MissingFileError(f"{path} not found: SWEEP_DIR must be the folder of a Hydra multirun")
    try:
        multirun = OmegaConf.load(path)
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: unreadable: {error}") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {yaml_problem(error)}") from None
    except OmegaConfBaseException as error:
        raise ConfigError(f"{path}: not a config: {' '.join(str(error).split())}") from None
    if not isinstance(multirun, DictConfig):
        raise ConfigError(f"{path} holds a YAML list, not the mapping Hydra writes")
    hydra = multirun.get("hydra")
    if not isinstance(hydra, DictConfig):
        what = "no 'hydra' key" if hydra is None else f"'hydra' is {hydra!r}, not a mapping"
        raise ConfigError(f"{path}: {what} (not a multirun.yaml written by Hydra)")
    for key in MULTIRUN_KEYS:
        if OmegaConf.select(multirun, key) is None:
            raise ConfigError(f"{path}: no '{key}' key (not a multirun.yaml written by Hydra)")
    return multirun


def prepare_out(out: Path, name: str = "--out") -> None:
    """Create the output folder ``out``; a ``ConfigError`` naming it (as ``name``) and the OS reason when that
    fails or it cannot be written to, before any table is computed."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ConfigError(f"{name} {out}: cannot create it: {error.strerror or error}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(f"{name} {out}: cannot write to it: permission denied")


def aggregate(
    sweep_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    figure: bool = True,
    entry: str | None = None,
) -> Aggregate:
    """Read every job of ``sweep_dir``, write the tables (and figure) to ``out_dir`` (default SWEEP_DIR/tables)."""
    sweep_dir = Path(sweep_dir).resolve()
    multirun = load_multirun(sweep_dir)
    out = Path(out_dir) if out_dir is not None else sweep_dir / "tables"
    prepare_out(out, "--out" if out_dir is not None else "output folder")
    status = sweep_status(find_jobs(sweep_dir), expected_jobs(multirun))
    jobs = status.jobs  # foreign job folders (copied in from another sweep) are in no table
    config = multirun.get("dynfly_table")
    groups = group_jobs(status, config.get("rows") if config is not None else None)
    dataset = _dataset_name(multirun, config, jobs)
    specs = table_specs(config, jobs)
    tables = [build_table(spec, groups, dataset) for spec in specs]
    notes = [spec["note"] for spec in specs if spec["note"]]
    written: list[Path] = []
    for table in tables:
        written += write_table(table, out).values()
    figure_block, figure_note = figure_spec(config, jobs)
    if figure and figure_block:
        notes += [figure_note] if figure_note else []
        name = f"{config.get('name') or 'results'}_sensitivity"
        written += render_figure(figure_block, groups, out, name)
    rerun = rerun_commands(sweep_dir, multirun, status.incomplete, entry)
    summary = {**_summary(status, tables, rerun), "notes": notes}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False))
    written.append(out / "summary.json")
    return Aggregate(sweep_dir, status, tables, written, rerun, notes)


def _dataset_name(multirun: DictConfig, config: DictConfig | None, jobs: Sequence[Job]) -> str:
    """The sweep table's ``dataset``, else the sweep's ``data`` choice, else the one its jobs report (an
    ``evaluate`` sweep's checkpoints), else "unknown data"."""
    if config is not None and config.get("dataset"):
        return str(config.get("dataset"))
    choice = OmegaConf.select(multirun, "hydra.runtime.choices.data")
    if choice:
        return str(choice)
    reported = {
        str(j.result["options"]["data"]) for j in jobs if (j.result or {}).get("options", {}).get("data")
    }
    return reported.pop() if len(reported) == 1 else "unknown data"


def _summary(status: SweepStatus, tables: Sequence[ResultTable], rerun: list[list[str]]) -> dict:
    return {
        "expected": None if status.expected is None else len(status.expected),
        "finished": len(status.done),
        "without_closed_loop": [str(j.path) for j in without_closed_loop(list(status.done.values()))],
        "missing": [list(o) for o in status.missing],
        "failed": [
            {"overrides": list(j.overrides), "path": str(j.path), "reason": j.status} for j in status.failed
        ],
        "not_in_sweep": [{"overrides": list(j.overrides), "path": str(j.path)} for j in status.foreign],
        "rerun": [shlex.join(c) for c in rerun],
        "tables": {
            t.key: [
                {
                    "source": b.title,
                    "method": r.label,
                    "split": c[0],
                    "difficulty": c[1],
                    "metric": c[2],
                    "mean": _finite(r.cells[c].mean),
                    "std": _finite(r.cells[c].std),
                    "n": r.cells[c].n,
                    "best": r.cells[c].best,
                }
                for b in t.blocks
                for r in b.rows
                for c in t.columns
            ]
            for t in tables
        },
    }


def _finite(value: float) -> float | None:
    """JSON has no NaN: an empty value is written as null."""
    return None if value is None or math.isnan(value) else value


def print_aggregate(result: Aggregate, console: Any = None) -> None:
    """The tables, then the sweep's completeness: missing and failed jobs by overrides, and the rerun command."""
    console = wide_console(console)
    for table in result.tables:
        markdown = str(result.written[0].parent / f"{table.key}.md") if result.written else ""
        levels = list(dict.fromkeys(column[1] for column in table.columns))
        print_within_width(console, lambda kept, table=table: to_rich(table, kept), markdown, levels)
    status = result.status
    expected = "?" if status.expected is None else str(len(status.expected))
    console.print(
        f"[bold]{len(status.done)}[/bold] of {expected} jobs finished in {escape(str(result.sweep_dir))}"
    )
    for overrides in status.missing:
        console.print(f"  [yellow]missing[/yellow] {escape(' '.join(overrides))}")
    for job in status.failed:
        overrides = " ".join(job.overrides) if job.overrides_known else "(overrides unknown)"
        console.print(f"  [red]failed[/red]  {escape(f'{overrides}  ({job.status}; {job.path})')}")
    for job in status.foreign:
        console.print(
            f"  [yellow]not part of this sweep[/yellow] {escape(' '.join(job.overrides))}  "
            f"{escape(f'(left out; {job.path})')}"
        )
    for job in status.duplicates:
        console.print(f"  [dim]superseded by a later run[/dim] {escape(str(job.path))}")
    finished = list(status.done.values())
    open_loop = without_closed_loop(finished)
    if open_loop:
        what = (
            "the tables show their open-loop test (`open_loop_test` in metrics.json) at the Full level"
            if open_loop_only(finished)
            else "their closed-loop cells are empty; their open-loop test (`open_loop_test` in metrics.json) "
            "fills the Full ADE / FDE / quality cells"
        )
        console.print(
            f"  [yellow]no closed-loop results[/yellow] in {len(open_loop)} of the finished jobs (a source "
            f"without a world, e.g. data=openuav or data=features, or closed_loop=false): {what}",
            highlight=False,
        )
    for note in result.notes:
        console.print(f"  [yellow]note[/yellow] {escape(note)}", highlight=False)
    if result.rerun:
        complete = f"python -m dynfly.aggregate {shlex.quote(str(result.sweep_dir))} --rerun-missing --run"
        console.print(
            f"complete the sweep with `{complete}`, or:", soft_wrap=True, markup=False, highlight=False
        )
        for command in result.rerun:
            console.print("  " + shlex.join(command), soft_wrap=True, markup=False, highlight=False)
    console.print(
        f"tables written to {escape(str(result.written[0].parent))}" if result.written else "nothing written"
    )
