"""A real Hydra multirun of a stand-in task ends with its table (through AggregateCallback), failures included."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

APP = Path(__file__).resolve().parent / "fake_sweep" / "app.py"
SRC = Path(__file__).resolve().parents[2] / "src"


def run_sweep(out: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, str(APP), f"out={out}", *overrides]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=120, check=False)


def summary(out: Path) -> dict:
    (sweep,) = out.iterdir()
    return json.loads((sweep / "tables" / "summary.json").read_text())


def test_finished_sweep_prints_its_table(tmp_path: Path) -> None:
    done = run_sweep(tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Stand-in" in done.stdout and "4 of 4 jobs finished" in done.stdout
    cells = {
        (c["method"], c["metric"]): c
        for c in summary(tmp_path)["tables"]["fake"]
        if c["source"] == "measured, stand-in"
    }
    assert (
        cells[("K two", "SR")]["mean"] == 20.5
        and cells[("K two", "SR")]["n"] == 2
        and cells[("K two", "SR")]["best"]
    )
    assert cells[("K three", "SR")]["n"] == 0  # a named row without jobs is kept


def test_failed_job_still_ends_with_the_table(tmp_path: Path) -> None:
    done = run_sweep(tmp_path, "k=1,3")  # every k=3 job raises; Hydra then skips on_multirun_end
    assert done.returncode == 1
    assert "2 of 4 jobs finished" in done.stdout and "failed  k=3 seed=0" in done.stdout
    report = summary(tmp_path)
    assert report["expected"] == 4 and report["finished"] == 2
    assert sorted(f["overrides"][:2] for f in report["failed"]) == [["k=3", "seed=0"], ["k=3", "seed=1"]]
    assert len(report["rerun"]) == 1 and " k=3 seed=0,1 " in report["rerun"][0]
