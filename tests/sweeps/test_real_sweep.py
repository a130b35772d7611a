"""A real sweep file, run end to end with debug=fast, ends with the paper-shaped table and nothing missing."""

from __future__ import annotations

import json

import pytest

from helpers import run_module


@pytest.mark.slow
def test_compatibility_sweep_runs_and_aggregates(tmp_path) -> None:
    result = run_module(
        "dynfly.train",
        "-cd",
        "sweeps",
        "-cn",
        "compatibility",
        "debug=fast",
        "hydra.sweeper.params.seed=0",
        f"paths.log_dir={tmp_path}",
        "eval.splits=[unseen_map,unseen_object]",
    )
    assert result.returncode == 0, result.stderr[-4000:]
    (sweep_dir,) = (tmp_path / "sweeps" / "compatibility").iterdir()
    summary = json.loads((sweep_dir / "tables" / "summary.json").read_text())
    assert summary["finished"] == 2 and summary["missing"] == []
    table = (sweep_dir / "tables" / "compatibility.md").read_text()
    for row in ("SpatialFly", "SpatialFly +Dyn", "Improvement", "published"):
        assert row in table
    for metric in ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL"):
        assert metric in table
    assert (sweep_dir / "tables" / "compatibility.tex").read_text().count(r"\toprule") >= 1
