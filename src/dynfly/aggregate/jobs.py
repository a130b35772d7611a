"""The jobs of a sweep folder: each job's overrides and metrics, and which expected jobs are missing or failed."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml

from dynfly.aggregate.overrides import Overrides, canonical
from dynfly.yaml_errors import yaml_error_mark

METRICS_FILE = "metrics.json"
OVERRIDES_FILE = ".hydra/overrides.yaml"
#: how Hydra's job log spells an error record (``[time][logger][ERROR] - message``)
_ERROR_MARK = "][ERROR] - "


@dataclass
class Job:
    """One job folder: its overrides, its metrics.json (None when absent or unreadable) and a status line.

    ``overrides_known`` is False when ``.hydra/overrides.yaml`` could not be read: the job is failed, and which
    of the sweep's jobs it was is unknown (its ``overrides`` are then empty)."""

    path: Path
    overrides: Overrides
    result: dict | None
    status: str  # "ok" or the reason it failed
    overrides_known: bool = True

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class _BadJobFile(Exception):
    """A job file that cannot be used; the message names the file, the field and the value."""


def yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML parse error in one line: ``what went wrong at line L, column C`` (1-based)."""
    mark = yaml_error_mark(error)
    return mark.problem if mark.line is None else f"{mark.problem} at line {mark.line}, column {mark.column}"


def read_overrides(path: Path) -> Overrides:
    """``path/.hydra/overrides.yaml`` as canonical overrides (an empty file is no overrides); ``_BadJobFile``
    when it is unreadable, bad YAML, not a list of strings, or holds a string that is not an override."""
    file = path / OVERRIDES_FILE
    try:
        loaded = yaml.safe_load(file.read_text())
    except (OSError, UnicodeDecodeError) as error:
        raise _BadJobFile(f"unreadable {file}: {error}") from None
    except yaml.YAMLError as error:
        raise _BadJobFile(f"{file}: not valid YAML: {yaml_problem(error)}") from None
    if loaded is None:
        return ()
    if not isinstance(loaded, list) or not all(isinstance(o, str) for o in loaded):
        raise _BadJobFile(f"{file} holds {loaded!r}, not a list of override strings")
    try:
        return canonical(loaded)
    except Exception as error:  # hydra's OverrideParseException and its kin
        raise _BadJobFile(f"{file}: not an override list: {' '.join(str(error).split())}") from None


def is_number(value: object) -> bool:
    """A JSON number or null (``True`` is an ``int`` to Python, not a metric value)."""
    return value is None or (isinstance(value, int | float) and not isinstance(value, bool))


#: how a job's results nest down to their numbers: closed_loop.<split>.<difficulty>.<metric> and
#: open_loop_test.<split>.<metric>
CLOSED_LOOP_LAYERS = ("splits", "difficulties", "metrics")
OPEN_LOOP_LAYERS = ("splits", "metrics")


def bad_value(where: str, block: object, layers: Sequence[str]) -> str | None:
    """The first place in ``block`` (named ``where``) that is not laid out as mappings of ``layers``, outermost
    first, down to numbers (or null / NaN), as ``field = value is not ...``; None when all of it is."""
    if not layers:
        return None if is_number(block) else f"{where} = {block!r} is not a number"
    if not isinstance(block, dict):
        return f"{where} = {block!r} is not a mapping of {layers[0]}"
    for key, inner in block.items():
        problem = bad_value(f"{where}.{key}", inner, layers[1:])
        if problem:
            return problem
    return None


def load_job(path: Path) -> Job:
    """Read ``path/.hydra/overrides.yaml`` and ``path/metrics.json``; a file that cannot be used makes the job
    failed, with the reason (file, field, value) as its status, rather than stopping the aggregation."""
    try:
        overrides = read_overrides(path)
    except _BadJobFile as error:
        return Job(path, (), None, str(error), overrides_known=False)
    metrics_path = path / METRICS_FILE
    if not metrics_path.exists():
        error = logged_error(path)
        return Job(path, overrides, None, f"no {METRICS_FILE}" + (f"; {error}" if error else ""))
    try:
        result = json.loads(metrics_path.read_text())
    except (OSError, ValueError) as error:  # ValueError: bad JSON or bad UTF-8
        return Job(path, overrides, None, f"unreadable {METRICS_FILE}: {error}")
    if not isinstance(result, dict):
        return Job(
            path, overrides, None, f"{METRICS_FILE} holds a JSON {type(result).__name__}, not an object"
        )
    status = result.get("status", "ok")
    if status != "ok":
        return Job(path, overrides, result, f"status {status!r}")
    if not isinstance(result.get("closed_loop"), dict):
        return Job(path, overrides, result, f"{METRICS_FILE} has no 'closed_loop' block")
    problem = bad_value("closed_loop", result["closed_loop"], CLOSED_LOOP_LAYERS)
    if problem is None and "open_loop_test" in result:
        problem = bad_value("open_loop_test", result["open_loop_test"], OPEN_LOOP_LAYERS)
    if problem:
        return Job(path, overrides, result, f"{metrics_path}: {problem}")
    return Job(path, overrides, result, "ok")


def logged_error(path: Path) -> str | None:
    """The last error a job folder's Hydra log (``train.log``, ``evaluate.log``) recorded, as ``LOG: message``
    (the entry points log the one-line reason a job stopped there), or None."""
    for log_file in sorted(path.glob("*.log")):
        try:
            lines = log_file.read_text(errors="replace").splitlines()
        except OSError:
            continue
        errors = [line.split(_ERROR_MARK, 1)[1] for line in lines if _ERROR_MARK in line]
        if errors:
            return f"{log_file.name}: {errors[-1]}"
    return None


def find_jobs(sweep_dir: Path) -> list[Job]:
    """Every job folder under ``sweep_dir`` (any depth), sorted by path."""
    folders = sorted({p.parent.parent for p in sweep_dir.rglob(OVERRIDES_FILE)})
    return [load_job(folder) for folder in folders if folder != sweep_dir]


@dataclass
class SweepStatus:
    """Finished jobs per override tuple, the expected jobs that are missing or failed, and the job folders that
    are none of the expected jobs (``foreign``: left out of the tables and the counts)."""

    expected: list[Overrides] | None
    done: dict[Overrides, Job]
    failed: list[Job]
    missing: list[Overrides]
    duplicates: list[Job] = field(default_factory=list)
    foreign: list[Job] = field(default_factory=list)

    @property
    def incomplete(self) -> list[Overrides]:
        """Expected jobs without a finished run (never run, or failed), in sweep order (every failed job with
        readable overrides is an expected one: :func:`sweep_status` leaves the foreign folders out)."""
        return self.missing + [j.overrides for j in self.failed if j.overrides_known]

    @property
    def jobs(self) -> list[Job]:
        """The sweep's own job folders: finished, failed and superseded (not the foreign ones)."""
        return [*self.done.values(), *self.failed, *self.duplicates]


def _as_expected(jobs: Sequence[Job], expected: list[Overrides] | None) -> tuple[list[Job], list[Job]]:
    """The jobs that are among ``expected`` (re-keyed to the expected spelling when only their order differs, as
    in a rerun typed by hand) and the foreign ones; every job is the sweep's when ``expected`` is None (a sweeper
    other than BasicSweeper: its job list is unknown). A job whose overrides are unreadable is kept."""
    if expected is None:
        return list(jobs), []
    by_set = {frozenset(o): o for o in expected}
    own: list[Job] = []
    foreign: list[Job] = []
    for job in jobs:
        key = by_set.get(frozenset(job.overrides))
        if not job.overrides_known:
            own.append(job)
        elif key is None:
            foreign.append(job)
        else:
            own.append(job if key == job.overrides else replace(job, overrides=key))
    return own, foreign


def sweep_status(jobs: Sequence[Job], expected: list[Overrides] | None) -> SweepStatus:
    """Sort ``jobs`` into finished (the latest run of each overrides), failed, missing, superseded and foreign."""
    jobs, foreign = _as_expected(jobs, expected)
    done: dict[Overrides, Job] = {}
    duplicates: list[Job] = []
    for job in sorted((j for j in jobs if j.ok), key=lambda j: (j.path / METRICS_FILE).stat().st_mtime):
        if job.overrides in done:
            duplicates.append(done[job.overrides])  # the most recent run of the same overrides wins
        done[job.overrides] = job
    failed_by_key: dict[Overrides, Job] = {}
    unknown = [j for j in jobs if not j.overrides_known]  # which job each was is unknown: all listed
    for job in jobs:
        if not job.ok and job.overrides_known and job.overrides not in done:
            failed_by_key[job.overrides] = job
    seen = set(done) | set(failed_by_key)
    missing = [o for o in (expected or []) if o not in seen]
    if expected is not None:  # keep sweep order
        order = {o: i for i, o in enumerate(expected)}
        failed = sorted(failed_by_key.values(), key=lambda j: order.get(j.overrides, len(order)))
    else:
        failed = list(failed_by_key.values())
    return SweepStatus(expected, done, failed + unknown, missing, duplicates, foreign)
