"""dynfly.aggregate on sweeps whose jobs ran an open-loop test alone (data=openuav / features: no world): their
``open_loop_test`` is validated at load and tabulated, also under a sweep file that names closed-loop metrics."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from rich.console import Console

from dynfly.aggregate import aggregate
from dynfly.aggregate.open_loop_tables import open_loop_only
from dynfly.aggregate.run import print_aggregate
from dynfly.aggregate.tables import measured_cell
from test_aggregate import cell, write_sweep

A0 = ("+experiment=a", "seed=0", "debug=fast")
COLUMNS = ("ADE", "FDE", "SmoothMean", "TurnMean")


def printed(result) -> str:
    buffer = io.StringIO()
    print_aggregate(result, Console(file=buffer, width=400))
    return buffer.getvalue()


def as_open_loop_jobs(sweep: Path) -> None:
    """Rewrite each finished job as one on a source without a world: an empty closed loop and an open-loop test
    with ADE = seed + 1 (variant a, the first value) or seed + 5 (the second), FDE = 2 ADE, on two splits."""
    for metrics in sweep.glob("*/metrics.json"):
        result = json.loads(metrics.read_text())
        if result.get("status") != "ok":
            continue
        overrides = OmegaConf.load(metrics.parent / ".hydra" / "overrides.yaml")
        ade = float(result["seed"]) + (1.0 if overrides[0].endswith(("=a", "=2")) else 5.0)
        result["closed_loop"] = {}
        result["open_loop_test"] = {
            "test_seen": {"n": 8, "ADE": ade, "FDE": 2 * ade, "SmoothMean": 0.1, "TurnMean": 0.2},
            "test_unseen": {"n": 8, "ADE": ade + 1, "FDE": 2 * ade + 2, "SmoothMean": 0.3, "TurnMean": 0.4},
        }
        metrics.write_text(json.dumps(result))


def test_finished_jobs_without_a_closed_loop_are_named(tmp_path: Path) -> None:
    """A sweep on data=openuav / features (or closed_loop=false) finished every job and printed empty tables,
    saying nothing; now the jobs without closed-loop results are counted, and pointed to their open-loop test."""
    sweep = write_sweep(tmp_path)
    as_open_loop_jobs(sweep)
    text = printed(aggregate(sweep, figure=False))
    assert "no closed-loop results in 3 of the finished jobs" in text and "open_loop_test" in text
    summary = json.loads((sweep / "tables" / "summary.json").read_text())
    assert len(summary["without_closed_loop"]) == summary["finished"] == 3
    (tmp_path / "ok").mkdir()
    assert "no closed-loop results" not in printed(aggregate(write_sweep(tmp_path / "ok"), figure=False))


def test_a_sweep_of_open_loop_tests_alone_tabulates_them(tmp_path: Path) -> None:
    """A sweep without a dynfly_table block gets the jobs' splits, the Full level and ADE / FDE / SmoothMean /
    TurnMean, seeds pooled; lower wins."""
    sweep = write_sweep(tmp_path, with_table=False)
    as_open_loop_jobs(sweep)
    result = aggregate(sweep, figure=False)
    (table,) = result.tables
    assert table.columns == [(s, "full", m) for s in ("test_seen", "test_unseen") for m in COLUMNS]
    a = cell(result, table.key, "+experiment=a", ("test_seen", "full", "ADE"))
    assert (a.mean, a.n) == (1.5, 2)  # seeds 0 and 1: ADE 1 and 2
    b = cell(result, table.key, "+experiment=b", ("test_unseen", "full", "FDE"))
    assert (b.mean, b.n) == (12.0, 1)  # seed 0: 2 * 5 + 2
    assert a.best and not cell(result, table.key, "+experiment=b", ("test_seen", "full", "ADE")).best
    assert result.notes == []  # the sweep file named nothing that was replaced


def test_a_table_naming_closed_loop_metrics_shows_the_open_loop_test_and_says_so(tmp_path: Path) -> None:
    """The shipped sweep files name the paper's closed-loop metrics and published table: on a source without a
    world every cell of their tables was empty. Now such a table shows the open-loop test's metrics at Full, on
    its own splits and rows, without the (closed-loop) published block, and the note names what it replaced."""
    sweep = write_sweep(tmp_path)  # table "fake": test_unseen, Full + Hard, SR / NE, paper component_ablation
    as_open_loop_jobs(sweep)
    result = aggregate(sweep, figure=False)
    (table,) = result.tables
    assert table.columns == [("test_unseen", "full", m) for m in COLUMNS]
    assert [b.title for b in table.blocks] == ["measured, embedded"]
    a = cell(result, "fake", "Variant A", ("test_unseen", "full", "ADE"))
    assert (a.mean, a.n) == (2.5, 2)  # seeds 0 and 1: 1 + 1 and 2 + 1
    assert cell(result, "fake", "Variant C", ("test_unseen", "full", "ADE")).n == 0  # a named row stays
    note = (
        "table fake: its jobs ran an open-loop test alone, so it shows ADE, FDE, SmoothMean, TurnMean in place of "
        "the closed-loop SR, NE; the Full level only (no hard); no published rows (the paper's component_ablation "
        "table is closed-loop)"
    )
    assert result.notes == [note]
    assert f"note {note}" in printed(result)
    assert json.loads((sweep / "tables" / "summary.json").read_text())["notes"] == [note]
    assert (sweep / "tables" / "fake.md").read_text().endswith(f"\n\n*{note}*\n")  # the file says so too
    assert f"% {note}\n" in (sweep / "tables" / "fake.tex").read_text()


def test_open_loop_metrics_a_table_names_are_kept(tmp_path: Path) -> None:
    """A table naming FDE and SR keeps FDE alone (the one an open-loop test has), in its order."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.tables[0].metrics = ["FDE", "SR", "SmoothVar"]
    multirun.dynfly_table.tables[0].difficulties = ["full"]
    del multirun.dynfly_table.tables[0]["paper"]
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    as_open_loop_jobs(sweep)
    result = aggregate(sweep, figure=False)
    assert result.tables[0].columns == [("test_unseen", "full", "FDE"), ("test_unseen", "full", "SmoothVar")]
    assert result.notes == [
        "table fake: its jobs ran an open-loop test alone, so it shows FDE, SmoothVar in place of the "
        "closed-loop SR"
    ]


def test_a_figure_naming_closed_loop_metrics_draws_the_open_loop_test(tmp_path: Path, monkeypatch) -> None:
    """The control-point figure names SR: on open-loop jobs it draws their Full ADE / FDE / ... per seed."""
    import dynfly.metrics.figures

    drawn = {}

    def recording(points, **kwargs):
        drawn.update(points=points, **kwargs)
        return []

    monkeypatch.setattr(dynfly.metrics.figures, "sensitivity_figure", recording)
    sweep = write_sweep(tmp_path, figure=True, key="head.n_ctrl", values=("2", "4"))
    as_open_loop_jobs(sweep)
    result = aggregate(sweep)
    assert drawn["points"]["ADE"] == {2.0: [2.0, 3.0], 4.0: [6.0]}  # test_unseen: seed + 1 + 1, seed + 5 + 1
    assert list(drawn["points"]) == list(COLUMNS) and drawn["difficulty"] == "full"
    assert result.notes[-1:] == [
        "figure: its jobs ran an open-loop test alone, so it draws ADE, FDE, SmoothMean, TurnMean in place of "
        "the closed-loop SR"
    ]


@pytest.mark.parametrize(
    ("block", "reason"),
    [
        ({"test_seen": {"n": 8, "ADE": "1.0"}}, "open_loop_test.test_seen.ADE = '1.0' is not a number"),
        ({"test_seen": {"n": 8, "FDE": True}}, "open_loop_test.test_seen.FDE = True is not a number"),
        ({"test_seen": [1.0, 2.0]}, "open_loop_test.test_seen = [1.0, 2.0] is not a mapping of metrics"),
        ([1.0], "open_loop_test = [1.0] is not a mapping of splits"),
    ],
)
def test_a_bad_open_loop_value_fails_its_job_and_names_the_file_and_field(
    tmp_path: Path, block, reason: str
) -> None:
    """As a closed-loop value does: that job is failed at load with the reason, the others are tabulated (a
    non-mapping split was an AttributeError stopping the aggregation; a string value was skipped silently)."""
    sweep = write_sweep(tmp_path, with_table=False)
    as_open_loop_jobs(sweep)
    path = sweep / "0" / "metrics.json"
    result = json.loads(path.read_text())
    result["open_loop_test"] = block
    path.write_text(json.dumps(result))
    aggregated = aggregate(sweep, figure=False)
    assert {j.overrides: j.status for j in aggregated.status.failed}[A0] == f"{path}: {reason}"
    a = cell(aggregated, aggregated.tables[0].key, "+experiment=a", ("test_seen", "full", "ADE"))
    assert (a.mean, a.n) == (2.0, 1)  # seed 1 alone


def test_an_open_loop_value_fills_the_full_level_alone(tmp_path: Path) -> None:
    """In a sweep mixing jobs with and without a closed loop, a job's open-loop test is over all of a split's
    samples: it fills a Full cell, never an Easy or Hard one."""
    sweep = write_sweep(tmp_path)
    as_open_loop_jobs(sweep)
    job = next(j for j in aggregate(sweep, figure=False).status.done.values())
    full, _ = measured_cell([job], ("test_unseen", "full", "ADE"))
    hard, _ = measured_cell([job], ("test_unseen", "hard", "ADE"))
    assert full.n == 1 and hard.n == 0


def test_a_closed_loop_value_that_is_nan_stays_empty(tmp_path: Path) -> None:
    """A job with a closed-loop report whose SmoothMean is NaN (written as null) shows an empty cell there, not its
    open-loop test's SmoothMean of the plans (another quantity under the same name)."""
    sweep = write_sweep(tmp_path)
    as_open_loop_jobs(sweep)
    job = next(j for j in aggregate(sweep, figure=False).status.done.values())
    column = ("test_seen", "full", "SmoothMean")
    assert measured_cell([job], column)[0].n == 1  # no closed loop: the open-loop test's value
    job.result["closed_loop"] = {"test_seen": {"full": {"SR": 50.0, "SmoothMean": None}}}
    assert measured_cell([job], column)[0].n == 0
    assert measured_cell([job], ("test_seen", "full", "SR"))[1] == [50.0]


def test_a_failed_jobs_closed_loop_block_does_not_make_the_sweep_closed_loop(tmp_path: Path) -> None:
    """Only finished jobs decide whether a sweep ran an open-loop test alone: a failed job that still wrote a
    closed-loop block (a bad value in it) must not switch the tables back to empty closed-loop columns."""
    sweep = write_sweep(tmp_path)
    as_open_loop_jobs(sweep)
    path = sweep / "0" / "metrics.json"
    result = json.loads(path.read_text())
    result["closed_loop"] = {"test_unseen": {"full": {"SR": "n/a"}}}
    path.write_text(json.dumps(result))
    aggregated = aggregate(sweep, figure=False)
    assert A0 in {j.overrides for j in aggregated.status.failed}
    assert open_loop_only(aggregated.status.jobs)
    assert aggregated.tables[0].columns == [("test_unseen", "full", m) for m in COLUMNS]


def test_a_figure_at_another_level_draws_the_full_one(tmp_path: Path, monkeypatch) -> None:
    """A figure asking for the Hard level draws the open-loop test's Full values (the only level it has), and
    its note says so."""
    import dynfly.metrics.figures

    drawn = {}
    monkeypatch.setattr(
        dynfly.metrics.figures,
        "sensitivity_figure",
        lambda points, **kw: drawn.update(points=points, **kw) or [],
    )
    sweep = write_sweep(tmp_path, figure=True, key="head.n_ctrl", values=("2", "4"))
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.figure.difficulty = "hard"
    multirun.dynfly_table.figure.metrics = ["ADE"]
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    as_open_loop_jobs(sweep)
    result = aggregate(sweep)
    assert drawn["difficulty"] == "full" and drawn["points"] == {"ADE": {2.0: [2.0, 3.0], 4.0: [6.0]}}
    assert (
        result.notes[-1]
        == "figure: its jobs ran an open-loop test alone, so it draws the Full level in place of hard"
    )


def test_jobs_without_any_loop_test_are_not_said_to_be_tabulated_open_loop(tmp_path: Path) -> None:
    """closed_loop=false on a source with a world leaves neither block: the note must not claim the tables show
    an open-loop test they do not have (it did whenever every finished job lacked a closed loop)."""
    sweep = write_sweep(tmp_path)
    for metrics in sweep.glob("*/metrics.json"):
        result = json.loads(metrics.read_text())
        if result.get("status") == "ok":
            result["closed_loop"] = {}
            metrics.write_text(json.dumps(result))
    text = printed(aggregate(sweep, figure=False))
    assert "no closed-loop results in 3 of the finished jobs" in text
    assert "the tables show their open-loop test" not in text
