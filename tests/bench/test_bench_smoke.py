"""The benchmark in ``--smoke`` mode: every row present with finite positive numbers, the JSON written.

No timing is asserted (the machine is shared); only that each figure was measured and is a sane number.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from dynfly.bench.__main__ import OPT_IN, SECTIONS, run_sections, selected_sections
from dynfly.bench.closed_loop import LOOP_REPEATS_FACTOR
from dynfly.bench.floors import cpu_bf16_native
from dynfly.bench.settings import BenchSettings

SKIP_REASONS = ("no CUDA device", "opt-in: pass --compile", "the CPU has no native bf16")


def _check_rows(rows: list[dict]) -> None:
    errors = [f"{r['name']}: {r['note']}" for r in rows if r["status"] == "error"]
    assert not errors, errors
    for r in rows:
        if r["status"] == "skipped":
            assert r["note"].startswith(SKIP_REASONS), r
            continue
        assert math.isfinite(r["value"]) and r["value"] > 0, r
        if r["peer"]:
            assert math.isfinite(r["peer_value"]) and r["peer_value"] > 0, r
            assert r["ratio"] == pytest.approx(_expected_ratio(r)), r
        if r["target"] is not None:
            assert r["passed"] == (r["ratio"] >= r["target"]), r


def _expected_ratio(r: dict) -> float:
    # latencies (ms) compare floor / measured, throughputs ours / peer
    return r["peer_value"] / r["value"] if r["unit"] == "ms" else r["value"] / r["peer_value"]


def test_section_selection():
    assert selected_sections("", quality=False) == [s for s in SECTIONS if s not in OPT_IN]
    assert selected_sections("", quality=True)[-1] == "quality"
    assert selected_sections("dtw,hardware", quality=False) == ["hardware", "dtw"]
    with pytest.raises(SystemExit, match="unknown section"):
        selected_sections("dtw,gpu", quality=False)


def test_cheap_sections_in_process():
    rows = run_sections(["hardware", "dtw", "fitting"], BenchSettings.smoke_run(), log=lambda _m: None)
    data = [r.to_dict() for r in rows]
    _check_rows(data)
    names = [r["name"] for r in data]
    assert any(n.startswith("copy bandwidth") for n in names)
    assert sum("vs fastdtw" in n for n in names) == 2 and sum("vs dtaidistance" in n for n in names) == 3
    fit = next(r for r in data if r["section"] == "4 pseudo-labels")
    assert fit["details"]["max_abs_diff_vs_scipy_m"] < 1e-4  # the batched labels are scipy's min-norm fit


def test_training_section_keeps_lightnings_start_up_notes_out_of_the_report(caplog, capfd):
    """The Trainer's "GPU available" / "Tip" lines would interleave with the bench's progress lines."""
    import logging

    with caplog.at_level(logging.INFO):
        rows = run_sections(["training"], BenchSettings.smoke_run(), log=lambda _m: None)
    assert [r.section for r in rows] == ["2 training"] and rows[0].value > 0
    lightning = [r.getMessage() for r in caplog.records if r.name.startswith("lightning.pytorch")]
    assert lightning == [] and "GPU available" not in "".join(capfd.readouterr())
    assert logging.getLogger("lightning.pytorch").level == logging.INFO  # restored


@pytest.mark.slow
def test_smoke_cli_writes_every_row(tmp_path: Path, session_tmp: Path):
    out = tmp_path / "bench.json"
    env = dict(os.environ, DYNFLY_DATA_DIR=str(session_tmp / "bench-data"))
    proc = subprocess.run(
        [sys.executable, "-m", "dynfly.bench", "--smoke", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads(out.read_text())
    assert data["meta"]["mode"] == "smoke"
    _check_rows(data["rows"])
    sections = {r["section"] for r in data["rows"] if r["status"] == "ok"}
    assert sections == {
        "0 hardware",
        "1 sampling",
        "2 training",
        "3 DTW",
        "4 pseudo-labels",
        "5 closed loop",
        "6 embedded world",
        "7 peak memory",
    }
    sampling = {r["name"] for r in data["rows"] if r["section"] == "1 sampling"}
    assert {
        "batch-1 latency fp32",
        "batch-16 throughput fp32",
        "batch-1 latency fp32 native blocks",
    } <= sampling
    if "batch-1 latency bf16" in sampling:  # the CPU multiplies bf16 natively
        assert {"batch-1 latency bf16 native blocks", "batch-16 latency bf16 native blocks"} <= sampling
    closed = [r for r in data["rows"] if r["section"] == "5 closed loop"]
    loop = {r["name"]: r for r in closed if r["name"].startswith("lockstep")}
    alone = {r["name"].split(", ", 2)[2]: r for r in closed if r["name"].startswith("the policy call alone")}
    assert set(alone) == {name.split(", ", 1)[1] for name in loop if "model" in name}  # one per model row
    assert all(r["target"] is None and r["details"]["call_ms_batch_1"] > 0 for r in alone.values())
    smoke = BenchSettings.smoke_run().repeats
    repeats = {name.split(", ", 1)[1]: r["details"]["repeats"] for name, r in loop.items()}
    assert repeats["the loop (expert policy)"] == smoke * LOOP_REPEATS_FACTOR  # the loop alone: more samples
    assert repeats["with the base_dyn model"] == smoke
    bf16 = [r for name, r in loop.items() if name.endswith("bf16 weights")]
    assert len(bf16) == cpu_bf16_native() and all(r["target"] is None for r in bf16)  # informative only
    assert "JSON report" in proc.stdout


def test_quality_section_reports_every_solver_and_step_count():
    settings = BenchSettings.smoke_run(quality=True, quality_val_samples=16)  # the validation split has 31
    rows = [r.to_dict() for r in run_sections(["quality"], settings, log=lambda _m: None)]
    _check_rows(rows)
    expected = {
        f"{solver} {steps} steps" for solver in settings.quality_solvers for steps in settings.quality_steps
    }
    assert {r["name"] for r in rows} == expected
    assert all(r["unit"] == "m ADE" for r in rows)
    for r in rows:  # the closed-loop test's splits, their first episodes, SR the mean of the episodes'
        d = r["details"]
        assert (
            d["val_samples"] == settings.quality_val_samples
        )  # ADE over exactly these, not whole batches of 64
        assert d["episodes"] == settings.quality_episodes * len(settings.quality_splits)
        assert (
            set(d["SR_by_split"]) == set(settings.quality_splits)
            and d["max_steps"] == settings.quality_max_steps
        )
        assert d["SR"] == pytest.approx(sum(d["SR_by_split"].values()) / len(settings.quality_splits))
