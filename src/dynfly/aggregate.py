"""Aggregate a Hydra multirun into the paper's tables: ``python -m dynfly.aggregate SWEEP_DIR``.

A sweep directory holds ``multirun.yaml`` (the sweep's config) and one folder per job (found at any depth, so
reruns written into ``SWEEP_DIR/rerun-*`` count) with ``.hydra/overrides.yaml`` and, when the job finished,
``metrics.json``: ``{"closed_loop": {split: {difficulty: {metric: v}}}, "open_loop": {...}, "seed": int,
"status": "ok"}``.

- Expected jobs are the cartesian product of ``hydra.sweeper.params`` and the command-line sweep overrides
  (``hydra.overrides.task``), expanded exactly as Hydra's BasicSweeper does.
- Jobs are grouped by their overrides without ``seed``; each group is one table row, named by the sweep file's
  ``dynfly_table.rows`` (``{label: {override_key: value}}``); a cell is mean +- sample std over the seeds with n.
- Missing jobs (never run) and failed jobs (no ``metrics.json`` or ``status != ok``) are listed by their
  overrides; ``--rerun-missing`` prints the commands that complete the sweep (``--run`` runs them).

The ``dynfly_table`` block of a sweep file (every key optional)::

    dynfly_table:
      name: components                     # output stem
      dataset: null                        # "measured, <dataset>" label; default: the `data` config choice
      rows: {MLP Head: {+experiment: mlp_head}, ...}
      tables:                              # default: one table of the navigation metrics
        - {key: components, title: ..., paper: component_ablation, splits: [test_unseen],
           difficulties: [full, easy, hard], metrics: [NDTW, SDTW, NE, SR, OSR, SPL],
           improvement: {label: Improvement, of: ROW, over: ROW}}
      figure: {x: head.n_ctrl, split: test_unseen, difficulty: full, metrics: [SR, NDTW, ...]}

Outputs go to ``SWEEP_DIR/tables/``: ``<key>.md|.tex|.csv|.long.csv`` per table, ``<name>.png|.pdf`` for a
figure, and ``summary.json`` (expected / finished / missing / failed jobs and every cell).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import shlex
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from dynfly.console import wide_console
from dynfly.metrics.names import DIFFICULTIES, NAVIGATION_METRICS, REPORT_SPLITS
from dynfly.metrics.tables import Block, Cell, ResultTable, Row, to_rich, write_table
from dynfly.paper_tables import PUBLISHED_SOURCE, paper_table

log = logging.getLogger(__name__)

SEED_KEY = "seed"
METRICS_FILE = "metrics.json"
Overrides = tuple[str, ...]


# ---------------------------------------------------------------------------------------------- overrides
def _parser() -> Any:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create()


def canonical(overrides: Iterable[str]) -> Overrides:
    """Concrete overrides re-spelt the way Hydra's sweeper spells them (``key=value``), in the given order."""
    parsed = _parser().parse_overrides([str(o) for o in overrides])
    return tuple(f"{o.get_key_element()}={o.get_value_element_as_str()}" for o in parsed)


def split_override(override: str) -> tuple[str, str]:
    """``'+experiment=mlp_head'`` -> ``('experiment', 'mlp_head')``: the key without ``+``/``++``/``~``."""
    key, _, value = override.partition("=")
    return key.lstrip("+~"), value


def without_seed(overrides: Overrides) -> Overrides:
    return tuple(o for o in overrides if split_override(o)[0] != SEED_KEY)


def _value_string(value: Any) -> str:
    """A yaml value as it reads in an override (``true``, ``null``, ``0.25``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    return str(value)


def _same_value(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        return float(a) == float(b)
    except ValueError:
        return False


def expected_jobs(multirun: DictConfig) -> list[Overrides] | None:
    """The jobs a BasicSweeper multirun launches (each a tuple of overrides), or None for another sweeper."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    sweeper = multirun.hydra.get("sweeper") or {}
    target = str(sweeper.get("_target_", "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"))
    if not target.endswith("BasicSweeper"):
        return None
    params = sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + [str(o) for o in multirun.hydra.overrides.task]
    batches = BasicSweeper.split_arguments(_parser().parse_overrides(arguments), None)
    return [canonical(job) for batch in batches for job in batch]


# ---------------------------------------------------------------------------------------------- jobs
@dataclass
class Job:
    """One job folder: its overrides, its metrics.json (None when absent or unreadable) and a status line."""

    path: Path
    overrides: Overrides
    result: dict | None
    status: str  # "ok" or the reason it failed

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def seed(self) -> str | None:
        for o in self.overrides:
            key, value = split_override(o)
            if key == SEED_KEY:
                return value
        return None


def load_job(path: Path) -> Job:
    """Read ``path/.hydra/overrides.yaml`` and ``path/metrics.json``."""
    overrides = canonical(OmegaConf.to_container(OmegaConf.load(path / ".hydra" / "overrides.yaml")) or [])
    metrics_path = path / METRICS_FILE
    if not metrics_path.exists():
        return Job(path, overrides, None, f"no {METRICS_FILE}")
    try:
        result = json.loads(metrics_path.read_text())
    except json.JSONDecodeError as error:
        return Job(path, overrides, None, f"unreadable {METRICS_FILE}: {error}")
    status = result.get("status", "ok")
    if status != "ok":
        return Job(path, overrides, result, f"status {status!r}")
    if not isinstance(result.get("closed_loop"), dict):
        return Job(path, overrides, result, f"{METRICS_FILE} has no 'closed_loop' block")
    return Job(path, overrides, result, "ok")


def find_jobs(sweep_dir: Path) -> list[Job]:
    """Every job folder under ``sweep_dir`` (any depth), sorted by path."""
    folders = sorted({p.parent.parent for p in sweep_dir.rglob(".hydra/overrides.yaml")})
    return [load_job(folder) for folder in folders if folder != sweep_dir]


@dataclass
class SweepStatus:
    """Finished jobs per override tuple, and the expected jobs that are missing or failed."""

    expected: list[Overrides] | None
    done: dict[Overrides, Job]
    failed: list[Job]
    missing: list[Overrides]
    duplicates: list[Job] = field(default_factory=list)

    @property
    def incomplete(self) -> list[Overrides]:
        """Expected jobs without a finished run (never run, or failed), in sweep order."""
        return self.missing + [
            j.overrides for j in self.failed if self.expected is None or j.overrides in self.expected
        ]


def sweep_status(jobs: Sequence[Job], expected: list[Overrides] | None) -> SweepStatus:
    done: dict[Overrides, Job] = {}
    duplicates: list[Job] = []
    for job in sorted((j for j in jobs if j.ok), key=lambda j: (j.path / METRICS_FILE).stat().st_mtime):
        if job.overrides in done:
            duplicates.append(done[job.overrides])  # the most recent run of the same overrides wins
        done[job.overrides] = job
    failed_by_key: dict[Overrides, Job] = {}
    for job in jobs:
        if not job.ok and job.overrides not in done:
            failed_by_key[job.overrides] = job
    seen = set(done) | set(failed_by_key)
    missing = [o for o in (expected or []) if o not in seen]
    if expected is not None:  # keep sweep order
        order = {o: i for i, o in enumerate(expected)}
        failed = sorted(failed_by_key.values(), key=lambda j: order.get(j.overrides, len(order)))
    else:
        failed = list(failed_by_key.values())
    return SweepStatus(expected, done, failed, missing, duplicates)


# ---------------------------------------------------------------------------------------------- rows and cells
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
            raise ValueError(f"dynfly_table.rows.{label} must map override keys to values, got {selector!r}")
        rows.append((str(label), [(str(k).lstrip("+~"), _value_string(v)) for k, v in selector.items()]))
    return rows


def _matches(overrides: Overrides, selector: list[tuple[str, str]]) -> bool:
    pairs = [split_override(o) for o in overrides]
    return all(any(k == key and _same_value(v, value) for k, v in pairs) for key, value in selector)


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
    for key in unlabelled:
        groups.append(Group(", ".join(key) or "(no overrides)", key, by_key[key]))
    return groups


def _value(job: Job, split: str, level: str, metric: str) -> float | None:
    try:
        value = job.result["closed_loop"][split][level][metric]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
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


# ---------------------------------------------------------------------------------------------- tables
def _table_specs(config: DictConfig | None, jobs: Sequence[Job]) -> list[dict]:
    table_cfg = OmegaConf.to_container(config, resolve=False) if config is not None else {}
    specs = table_cfg.get("tables") or [{}]
    name = table_cfg.get("name") or "results"
    found = {s for j in jobs if j.ok for s in j.result["closed_loop"]}  # type: ignore[index]
    present = [s for s in REPORT_SPLITS if s in found] + sorted(found - set(REPORT_SPLITS))
    out = []
    for i, spec in enumerate(specs):
        unknown = set(spec) - {"key", "title", "paper", "splits", "difficulties", "metrics", "improvement"}
        if unknown:
            raise ValueError(f"dynfly_table.tables[{i}]: unknown keys {sorted(unknown)}")
        key = spec.get("key") or (name if len(specs) == 1 else f"{name}_{i}")
        out.append(
            {
                "key": key,
                "title": spec.get("title") or key,
                "paper": spec.get("paper"),
                "splits": list(spec.get("splits") or present),
                "difficulties": list(spec.get("difficulties") or DIFFICULTIES),
                "metrics": list(spec.get("metrics") or NAVIGATION_METRICS),
                "improvement": spec.get("improvement"),
            }
        )
    return out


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
    if spec.get("paper"):
        paper = paper_table(spec["paper"])
        published = Block(PUBLISHED_SOURCE)
        for row in paper.rows:
            label = f"{row.label} ({row.group})" if row.group else row.label
            cells = {}
            for split, level, metric in columns:
                value = row.values.get(level, {}).get(metric) if split == paper.split else None
                cells[(split, level, metric)] = Cell(mean=math.nan if value is None else value, n=None)
            published.rows.append(Row(label, cells, summary=row.label == "Improvement"))
        blocks.append(published)
    return ResultTable(spec["key"], spec["title"], columns, blocks).mark_best()


def _improvement_row(block: Block, spec: dict, columns: list) -> Row:
    rows = {r.label: r for r in block.rows}
    of, over = spec.get("of"), spec.get("over")
    if of not in rows or over not in rows:
        raise ValueError(
            f"dynfly_table improvement: rows {of!r} and {over!r} must both exist; rows: {list(rows)}"
        )
    cells = {}
    for c in columns:
        a, b = rows[of].cells[c], rows[over].cells[c]
        n = min(a.n or 0, b.n or 0)
        cells[c] = Cell(n=n) if a.empty or b.empty else Cell(mean=a.mean - b.mean, n=n)
    return Row(spec.get("label", "Improvement"), cells, summary=True)


def _figure(spec: dict, groups: Sequence[Group], out_dir: Path, name: str) -> list[Path]:
    from dynfly.metrics.figures import sensitivity_figure

    x_key = str(spec["x"]).lstrip("+~")
    split, level = spec.get("split", "test_unseen"), spec.get("difficulty", "full")
    points: dict[str, dict[float, list[float]]] = {}
    for metric in spec.get("metrics") or NAVIGATION_METRICS:
        points[metric] = {}
        for group in groups:
            x = next((float(v) for k, v in map(split_override, group.overrides) if k == x_key), None)
            values = measured_cell(group.jobs, (split, level, metric))[1]
            if x is not None and values:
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


# ---------------------------------------------------------------------------------------------- rerun
def rerun_commands(
    sweep_dir: Path, multirun: DictConfig, incomplete: Sequence[Overrides], entry: str = "dynfly.train"
) -> list[list[str]]:
    """Commands that run exactly the ``incomplete`` jobs into ``SWEEP_DIR/rerun-<time>-<i>`` (one command per group
    of non-seed overrides, its seeds joined as one sweep; one command in all when the set is a full product)."""
    if not incomplete:
        return []
    job = multirun.hydra.job
    config_dir = _primary_config_dir(multirun)
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S-%f")
    base = ["python", "-m", entry]
    if config_dir:
        base += ["-cd", config_dir]
    base += ["-cn", str(job.config_name), "--multirun"]
    keep_hydra = [
        str(o)
        for o in multirun.hydra.overrides.get("hydra", [])
        if not str(o)
        .lstrip("+~")
        .startswith(("hydra.sweep.", "hydra.sweeper.params", "hydra.run.", "hydra.mode"))
    ]
    base += keep_hydra
    callback = OmegaConf.select(multirun, "hydra.callbacks.aggregate")
    if callback is not None:
        plus = "" if "sweep_dir" in callback else "+"
        base.append(f"{plus}hydra.callbacks.aggregate.sweep_dir={sweep_dir}")
    return [
        [*base, f"hydra.sweep.dir={sweep_dir / f'rerun-{stamp}-{i}'}", *combo]
        for i, combo in enumerate(_as_products(incomplete))
    ]


def _as_products(jobs: Sequence[Overrides]) -> list[Overrides]:
    """Sweep override lists whose cartesian products are exactly ``jobs``."""
    keys = [split_override(o)[0] for o in jobs[0]]
    if all([split_override(o)[0] for o in job] == keys for job in jobs):
        values = [list(dict.fromkeys(job[i] for job in jobs)) for i in range(len(keys))]
        size = math.prod(len(v) for v in values)
        if size == len(set(jobs)):
            return [tuple(_join(v) for v in values)]
    by_group: dict[Overrides, list[str]] = {}
    for job in jobs:
        by_group.setdefault(without_seed(job), []).extend(o for o in job if split_override(o)[0] == SEED_KEY)
    out = []
    for group, seeds in by_group.items():
        out.append(group + ((_join(list(dict.fromkeys(seeds))),) if seeds else ()))
    return out


def _join(overrides: list[str]) -> str:
    """``['seed=0', 'seed=2']`` -> ``'seed=0,2'`` (one override, a sweep when several)."""
    key = overrides[0].partition("=")[0]
    return f"{key}=" + ",".join(o.partition("=")[2] for o in overrides)


def _primary_config_dir(multirun: DictConfig) -> str | None:
    """The folder the sweep's primary config came from: ``-cd`` when given, else the app's config path."""
    sources = {str(s.get("provider")): s for s in multirun.hydra.runtime.get("config_sources", [])}
    for provider in ("command-line", "main"):
        source = sources.get(provider)
        if source is not None and str(source.get("schema")) == "file":
            path = Path(str(source.get("path")))
            try:
                return str(path.relative_to(Path.cwd()))
            except ValueError:
                return str(path)
    return None


# ---------------------------------------------------------------------------------------------- entry
@dataclass
class Aggregate:
    sweep_dir: Path
    status: SweepStatus
    tables: list[ResultTable]
    written: list[Path]
    rerun: list[list[str]]


def load_multirun(sweep_dir: Path) -> DictConfig:
    path = sweep_dir / "multirun.yaml"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: SWEEP_DIR must be the folder of a Hydra multirun")
    return OmegaConf.load(path)


def aggregate(
    sweep_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    figure: bool = True,
    entry: str = "dynfly.train",
) -> Aggregate:
    """Read every job of ``sweep_dir``, write the tables (and figure) to ``out_dir`` (default SWEEP_DIR/tables)."""
    sweep_dir = Path(sweep_dir).resolve()
    multirun = load_multirun(sweep_dir)
    out = Path(out_dir) if out_dir is not None else sweep_dir / "tables"
    jobs = find_jobs(sweep_dir)
    status = sweep_status(jobs, expected_jobs(multirun))
    config = multirun.get("dynfly_table")
    groups = group_jobs(status, config.get("rows") if config is not None else None)
    dataset = _dataset_name(multirun, config)
    tables = [build_table(spec, groups, dataset) for spec in _table_specs(config, jobs)]
    written: list[Path] = []
    for table in tables:
        written += write_table(table, out).values()
    figure_spec = config.get("figure") if config is not None else None
    if figure and figure_spec:
        name = f"{config.get('name') or 'results'}_sensitivity"
        written += _figure(OmegaConf.to_container(figure_spec), groups, out, name)
    rerun = rerun_commands(sweep_dir, multirun, status.incomplete, entry)
    summary = _summary(status, tables, rerun)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    written.append(out / "summary.json")
    return Aggregate(sweep_dir, status, tables, written, rerun)


def _dataset_name(multirun: DictConfig, config: DictConfig | None) -> str:
    if config is not None and config.get("dataset"):
        return str(config.get("dataset"))
    choice = OmegaConf.select(multirun, "hydra.runtime.choices.data")
    return str(choice) if choice else "unknown data"


def _summary(status: SweepStatus, tables: Sequence[ResultTable], rerun: list[list[str]]) -> dict:
    return {
        "expected": None if status.expected is None else len(status.expected),
        "finished": len(status.done),
        "missing": [list(o) for o in status.missing],
        "failed": [
            {"overrides": list(j.overrides), "path": str(j.path), "reason": j.status} for j in status.failed
        ],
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
        console.print(to_rich(table))
    status = result.status
    expected = "?" if status.expected is None else str(len(status.expected))
    console.print(f"[bold]{len(status.done)}[/bold] of {expected} jobs finished in {result.sweep_dir}")
    for overrides in status.missing:
        console.print(f"  [yellow]missing[/yellow] {' '.join(overrides)}")
    for job in status.failed:
        console.print(f"  [red]failed[/red]  {' '.join(job.overrides)}  ({job.status}; {job.path})")
    for job in status.duplicates:
        console.print(f"  [dim]superseded by a later run[/dim] {job.path}")
    if result.rerun:
        console.print(
            "complete the sweep with `python -m dynfly.aggregate SWEEP_DIR --rerun-missing --run`, or:"
        )
        for command in result.rerun:
            console.print("  " + shlex.join(command), soft_wrap=True, markup=False, highlight=False)
    console.print(f"tables written to {result.written[0].parent}" if result.written else "nothing written")


class AggregateCallback(Callback):
    """Hydra callback: aggregate the sweep when a multirun ends, so every sweep ends with its table printed.

    Enable it in a sweep file with ``hydra.callbacks.aggregate._target_: dynfly.aggregate.AggregateCallback``.
    ``sweep_dir`` aggregates another folder (reruns set it to the sweep they complete). Errors are logged, never
    raised, so a broken table cannot hide the jobs' own results.
    """

    def __init__(self, sweep_dir: str | None = None, figure: bool = True) -> None:
        self.sweep_dir = sweep_dir
        self.figure = figure

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self._run(self.sweep_dir or config.hydra.sweep.dir)

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        """Hydra skips ``on_multirun_end`` when any job failed, so the sweep's last job aggregates then."""
        from hydra.types import RunMode

        hydra_cfg = config.get("hydra")
        if hydra_cfg is None or hydra_cfg.get("mode") != RunMode.MULTIRUN:
            return
        sweep_dir = Path(str(hydra_cfg.sweep.dir))
        if not (sweep_dir / "multirun.yaml").exists():
            return
        expected = expected_jobs(load_multirun(sweep_dir))
        if expected is None or int(hydra_cfg.job.num) != len(expected) - 1:
            return
        done = {j.overrides for j in find_jobs(sweep_dir) if j.ok}
        if any(o not in done for o in expected):
            self._run(self.sweep_dir or sweep_dir)

    def _run(self, target: str | Path) -> None:
        try:
            print_aggregate(aggregate(target, figure=self.figure))
        except Exception:
            log.exception(
                "aggregating the sweep in %s failed; run `python -m dynfly.aggregate %s`", target, target
            )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dynfly.aggregate", description=__doc__.split("\n")[0])
    parser.add_argument("sweep_dir", type=Path, help="folder of a Hydra multirun (holds multirun.yaml)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default SWEEP_DIR/tables)")
    parser.add_argument("--no-figure", action="store_true", help="skip the sensitivity figure")
    parser.add_argument(
        "--rerun-missing", action="store_true", help="print the commands that complete the sweep"
    )
    parser.add_argument(
        "--run", action="store_true", help="with --rerun-missing: run them, then aggregate again"
    )
    parser.add_argument(
        "--entry", default="dynfly.train", help="module the rerun commands run (python -m ENTRY)"
    )
    args = parser.parse_args(argv)
    if args.run and not args.rerun_missing:
        parser.error("--run needs --rerun-missing")
    result = aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry)
    if not args.rerun_missing:
        print_aggregate(result)
        return 0
    if not args.run:
        for command in result.rerun:
            print(shlex.join(command))
        return 0
    worst = 0
    for command in result.rerun:
        print("+ " + shlex.join(command), flush=True)
        worst = max(worst, subprocess.run([sys.executable, *command[1:]], check=False).returncode)
    print_aggregate(aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry))
    return worst


if __name__ == "__main__":
    sys.exit(main())
