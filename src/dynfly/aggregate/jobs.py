"""The jobs of a sweep folder: each job's overrides and metrics, and which expected jobs are missing or failed."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf

from dynfly.aggregate.overrides import Overrides, canonical

METRICS_FILE = "metrics.json"
#: how Hydra's job log spells an error record (``[time][logger][ERROR] - message``)
_ERROR_MARK = "][ERROR] - "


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


def load_job(path: Path) -> Job:
    """Read ``path/.hydra/overrides.yaml`` and ``path/metrics.json``."""
    overrides = canonical(OmegaConf.to_container(OmegaConf.load(path / ".hydra" / "overrides.yaml")) or [])
    metrics_path = path / METRICS_FILE
    if not metrics_path.exists():
        error = logged_error(path)
        return Job(path, overrides, None, f"no {METRICS_FILE}" + (f"; {error}" if error else ""))
    try:
        result = json.loads(metrics_path.read_text())
    except json.JSONDecodeError as error:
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
