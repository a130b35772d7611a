"""dynfly.aggregate on hand-written sweep folders: means, stds, n, missing / failed jobs, reruns, outputs."""

from __future__ import annotations

import csv
import json
import math
import shlex
from pathlib import Path

import pytest
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from dynfly.aggregate import AggregateCallback, aggregate, main

# (experiment, seed) -> (SR, NE) of a finished job; "failed" = folder without metrics.json,
# "status" = metrics.json with status != ok; (b, 2) never ran at all.
JOBS = {
    ("a", 0): (10.0, 50.0),
    ("a", 1): (20.0, 40.0),
    ("a", 2): "failed",
    ("b", 0): (30.0, 30.0),
    ("b", 1): "status",
}


def write_sweep(
    root: Path, *, figure: bool = False, with_table: bool = True, key: str = "+experiment", values=("a", "b")
) -> Path:
    """A sweep over ``key`` in ``values`` x seed 0,1,2 whose jobs end as listed in JOBS (a/b = values)."""
    sweep = root / "sweep"
    rename = dict(zip(("a", "b"), values))
    sweep.mkdir()
    multirun = {
        "seed": 0,
        "hydra": {
            "sweep": {"dir": str(sweep), "subdir": "${hydra.job.num}"},
            "sweeper": {
                "_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
                "max_batch_size": None,
                "params": {key: ",".join(values), "seed": "0,1,2"},
            },
            "callbacks": {"aggregate": {"_target_": "dynfly.aggregate.AggregateCallback", "sweep_dir": None}},
            "overrides": {
                "hydra": ["hydra/launcher=joblib", "hydra.sweeper.params.seed=0,1,2"],
                "task": ["debug=fast"],
            },
            "job": {"name": "train", "config_name": "components"},
            "runtime": {
                "choices": {"data": "embedded"},
                "config_sources": [
                    {"path": "hydra.conf", "schema": "pkg", "provider": "hydra"},
                    {"path": str(root / "src" / "conf"), "schema": "file", "provider": "main"},
                    {"path": str(root / "sweeps"), "schema": "file", "provider": "command-line"},
                ],
            },
        },
    }
    if with_table:
        multirun["dynfly_table"] = {
            "name": "fake",
            "rows": {"Variant A": {key: values[0]}, "Variant B": {key: values[1]}, "Variant C": {key: "c"}},
            "tables": [
                {
                    "key": "fake",
                    "title": "Fake table",
                    "paper": "component_ablation",
                    "splits": ["test_unseen"],
                    "difficulties": ["full", "hard"],
                    "metrics": ["SR", "NE"],
                }
            ],
        }
        if figure:
            multirun["dynfly_table"]["figure"] = {
                "x": key,
                "split": "test_unseen",
                "difficulty": "full",
                "metrics": ["SR"],
            }
    OmegaConf.save(OmegaConf.create(multirun), sweep / "multirun.yaml")
    for num, ((experiment, seed), outcome) in enumerate(JOBS.items()):
        job = sweep / str(num)
        (job / ".hydra").mkdir(parents=True)
        overrides = [f"{key}={rename[experiment]}", f"seed={seed}", "debug=fast"]
        OmegaConf.save(OmegaConf.create(overrides), job / ".hydra" / "overrides.yaml")
        if outcome == "failed":
            continue
        if outcome == "status":
            (job / "metrics.json").write_text(json.dumps({"status": "failed", "seed": seed}))
            continue
        sr, ne = outcome
        cell = {"SR": sr, "NE": ne, "n": 4}
        closed = {
            "test_unseen": {"full": cell, "easy": cell, "hard": {"SR": float("nan"), "NE": None, "n": 0}}
        }
        result = {
            "closed_loop": closed,
            "open_loop": {"ADE": 1.0, "FDE": 2.0},
            "options": {},
            "seed": seed,
            "status": "ok",
        }
        (job / "metrics.json").write_text(json.dumps(result))
    return sweep


def cell(result, table: str, method: str, column: tuple[str, str, str]):
    t = next(t for t in result.tables if t.key == table)
    row = next(r for b in t.blocks for r in b.rows if r.label == method)
    return row.cells[column]


def test_means_stds_and_n(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path), figure=False)
    a = cell(result, "fake", "Variant A", ("test_unseen", "full", "SR"))
    assert (a.mean, a.n) == (15.0, 2)
    assert a.std == pytest.approx(math.sqrt(50.0))  # sample std of (10, 20)
    b = cell(result, "fake", "Variant B", ("test_unseen", "full", "NE"))
    assert (b.mean, b.n) == (30.0, 1) and math.isnan(b.std)
    assert (
        b.best and not cell(result, "fake", "Variant A", ("test_unseen", "full", "NE")).best
    )  # lower NE wins
    assert cell(result, "fake", "Variant B", ("test_unseen", "full", "SR")).best  # higher SR wins
    empty = cell(
        result, "fake", "Variant A", ("test_unseen", "hard", "SR")
    )  # NaN / null values are not counted
    assert empty.n == 0 and math.isnan(empty.mean)
    assert (
        cell(result, "fake", "Variant C", ("test_unseen", "full", "SR")).n == 0
    )  # a named row with no job stays
    published = cell(result, "fake", "MLP Head", ("test_unseen", "full", "SR"))
    assert published.mean == 23.69 and published.n is None
    assert [b.title for b in next(iter(result.tables)).blocks] == ["measured, embedded", "published, OpenUAV"]


def test_missing_and_failed_jobs_are_listed(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path), figure=False)
    status = result.status
    assert len(status.expected) == 6 and len(status.done) == 3
    assert status.missing == [("+experiment=b", "seed=2", "debug=fast")]
    assert [j.overrides for j in status.failed] == [
        ("+experiment=a", "seed=2", "debug=fast"),
        ("+experiment=b", "seed=1", "debug=fast"),
    ]
    assert [j.status for j in status.failed] == ["no metrics.json", "status 'failed'"]
    summary = json.loads((result.sweep_dir / "tables" / "summary.json").read_text())
    assert summary["expected"] == 6 and summary["finished"] == 3
    assert summary["missing"] == [["+experiment=b", "seed=2", "debug=fast"]]
    assert len(summary["failed"]) == 2


def expand(command: list[str]) -> set[frozenset[str]]:
    """The jobs a rerun command launches, expanded like Hydra's BasicSweeper (task overrides only)."""
    task = [o for o in command[command.index("--multirun") + 1 :] if not o.startswith(("hydra", "+hydra"))]
    batches = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(task), None)
    return {frozenset(job) for batch in batches for job in batch}


def test_rerun_names_exactly_the_incomplete_jobs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sweep = write_sweep(tmp_path)
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    commands = [shlex.split(line) for line in capsys.readouterr().out.strip().splitlines()]
    launched = set().union(*(expand(c) for c in commands))
    assert launched == {
        frozenset({"+experiment=b", "seed=2", "debug=fast"}),
        frozenset({"+experiment=a", "seed=2", "debug=fast"}),
        frozenset({"+experiment=b", "seed=1", "debug=fast"}),
    }
    for command in commands:
        assert command[:7] == [
            "python",
            "-m",
            "dynfly.train",
            "-cd",
            str(tmp_path / "sweeps"),
            "-cn",
            "components",
        ]
        assert "hydra/launcher=joblib" in command
        assert not any(o.startswith("hydra.sweeper.params") for o in command)  # the listed jobs are exact
        assert f"hydra.callbacks.aggregate.sweep_dir={sweep}" in command
        assert any(o.startswith(f"hydra.sweep.dir={sweep}/rerun-") for o in command)


@pytest.mark.parametrize("schema", ["file", "dynfly-file"])
def test_rerun_without_a_config_dir_option_uses_the_apps_own_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], schema: str
) -> None:
    """A sweep launched without ``-cd`` records only its app's folder, read through either file scheme."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.hydra.runtime.config_sources = [
        {"path": "hydra.conf", "schema": "pkg", "provider": "hydra"},
        {"path": str(tmp_path / "src" / "conf"), "schema": schema, "provider": "main"},
    ]
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    commands = {tuple(shlex.split(line)[:7]) for line in capsys.readouterr().out.strip().splitlines()}
    assert commands == {
        ("python", "-m", "dynfly.train", "-cd", str(tmp_path / "src" / "conf"), "-cn", "components")
    }


def test_an_evaluation_sweeps_rerun_runs_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Hydra names the job after its entry point; the rerun of an evaluation sweep ran dynfly.train on eval.yaml."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.hydra.job.name, multirun.hydra.job.config_name = "evaluate", "eval"
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    commands = [shlex.split(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert commands and all(c[:3] == ["python", "-m", "dynfly.evaluate"] and "eval" in c for c in commands)
    assert main([str(sweep), "--rerun-missing", "--no-figure", "--entry", "my_pkg.evaluate"]) == 0
    assert all(
        line.startswith("python -m my_pkg.evaluate ") for line in capsys.readouterr().out.split("\n") if line
    )


def test_a_removed_sweep_axis_stays_removed_in_the_rerun(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep run with ``~hydra.sweeper.params.seed`` has no seed axis; its rerun dropped that override, so the
    sweep file's seeds were swept again and none of the rerun's jobs was the sweep's."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.hydra.overrides.hydra = [*multirun.hydra.overrides.hydra, "~hydra.sweeper.params.seed"]
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    commands = [shlex.split(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert commands and all("~hydra.sweeper.params.seed" in c for c in commands)
    assert not any(o.startswith("hydra.sweeper.params") for c in commands for o in c)  # the swept values go


def test_rerun_into_the_sweep_completes_it(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path)
    # what the rerun writes: the missing job, finished, in a nested sweep folder
    job = sweep / "rerun-x" / "0"
    (job / ".hydra").mkdir(parents=True)
    OmegaConf.save(
        OmegaConf.create(["+experiment=b", "seed=2", "debug=fast"]), job / ".hydra" / "overrides.yaml"
    )
    closed = {"test_unseen": {"full": {"SR": 50.0, "NE": 10.0}}}
    (job / "metrics.json").write_text(json.dumps({"closed_loop": closed, "status": "ok", "seed": 2}))
    result = aggregate(sweep, figure=False)
    assert result.status.missing == []
    b = cell(result, "fake", "Variant B", ("test_unseen", "full", "SR"))
    assert (b.mean, b.n) == (40.0, 2)


def test_outputs_mark_the_best(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path), figure=False)
    tables = result.sweep_dir / "tables"
    markdown = (tables / "fake.md").read_text()
    assert "| Variant A | 15.00 ± 7.07 (n=2) | 45.00 ± 7.07 (n=2) | - (n=0) | - (n=0) |" in markdown
    assert (
        "**30.00** (n=1)" in markdown
        and "*published, OpenUAV*" in markdown
        and "*measured, embedded*" in markdown
    )
    assert "Full SR↑" in markdown and "Hard NE↓" in markdown
    latex = (tables / "fake.tex").read_text()
    assert r"\toprule" in latex and r"\bottomrule" in latex and r"\cmidrule(lr){2-3}" in latex
    assert r"\textbf{30.00}\,{\tiny(1)}" in latex and r"15.00\,{\scriptsize$\pm$7.07}\,{\tiny(2)}" in latex
    assert r"SR$\uparrow$" in latex and r"NE$\downarrow$" in latex
    source = (
        "Published rows: the paper's table tab:component_ablation, Ablation of the trajectory modelling "
        "components (Test Unseen)."
    )
    assert markdown.endswith(f"\n\n*{source}*\n")  # where the published numbers come from
    assert latex.splitlines()[:2] == ["% Fake table", f"% {source}"]
    with open(tables / "fake.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["source", "method", "Test Unseen · Full SR↑"]
    assert [
        "measured, embedded",
        "Variant B",
        "**30.00** (n=1)",
        "**30.00** (n=1)",
        "- (n=0)",
        "- (n=0)",
    ] in rows
    with open(tables / "fake.long.csv") as f:
        long_rows = list(csv.DictReader(f))
    best = [r for r in long_rows if r["best"] == "1" and r["source"].startswith("measured")]
    assert {(r["method"], r["metric"]) for r in best} == {("Variant B", "SR"), ("Variant B", "NE")}
    a_sr = next(
        r
        for r in long_rows
        if r["method"] == "Variant A" and r["metric"] == "SR" and r["difficulty"] == "full"
    )
    assert (
        float(a_sr["mean"]) == 15.0
        and float(a_sr["std"]) == pytest.approx(math.sqrt(50.0))
        and a_sr["n"] == "2"
    )


def test_without_a_table_block_rows_are_named_by_overrides(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path, with_table=False), figure=False)
    labels = [r.label for r in result.tables[0].blocks[0].rows]
    assert labels == ["+experiment=a", "+experiment=b"]  # by what tells them apart (both have debug=fast)
    assert len(result.tables[0].blocks) == 1


def test_callback_and_figure(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path, figure=True, key="head.n_ctrl", values=("2", "4"))
    AggregateCallback().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}}))
    tables = sweep / "tables"
    assert (tables / "fake.md").exists()
    assert (tables / "fake_sensitivity.png").stat().st_size > 1000
    assert (tables / "fake_sensitivity.pdf").read_bytes().startswith(b"%PDF")


def test_the_figure_plots_every_seed_of_each_row_at_its_x(tmp_path: Path, monkeypatch) -> None:
    """The points handed to the figure: head.n_ctrl=2's two finished seeds (SR 10, 20) and =4's one (SR 30)."""
    import dynfly.metrics.figures

    drawn = {}

    def recording(points, **kwargs):
        drawn.update(points=points, **kwargs)
        return []

    monkeypatch.setattr(dynfly.metrics.figures, "sensitivity_figure", recording)
    aggregate(write_sweep(tmp_path, figure=True, key="head.n_ctrl", values=("2", "4")))
    assert drawn["points"] == {"SR": {2.0: [10.0, 20.0], 4.0: [30.0]}}
    assert (drawn["x_label"], drawn["split"], drawn["difficulty"]) == ("head.n_ctrl", "test_unseen", "full")


def test_the_improvement_row_is_the_difference_of_two_rows_means(tmp_path: Path) -> None:
    """Of Variant B over Variant A: SR 30 - 15, NE 30 - 45; n is the smaller row's; a side without values, none."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.tables[0].improvement = {"of": "Variant B", "over": "Variant A"}
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    result = aggregate(sweep, figure=False)
    sr = cell(result, "fake", "Improvement", ("test_unseen", "full", "SR"))
    ne = cell(result, "fake", "Improvement", ("test_unseen", "full", "NE"))
    assert (sr.mean, sr.n) == (15.0, 1) and (ne.mean, ne.n) == (-15.0, 1)
    hard = cell(result, "fake", "Improvement", ("test_unseen", "hard", "SR"))
    assert hard.n == 0 and math.isnan(hard.mean)


def test_rerun_missing_run_runs_each_command_and_returns_the_worst_status(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    import sys

    import dynfly.aggregate.cli

    ran = []

    def fake_run(command, check):
        ran.append(command)
        return type("Done", (), {"returncode": 3 if len(ran) == 1 else 0})()

    monkeypatch.setattr(dynfly.aggregate.cli.subprocess, "run", fake_run)
    sweep = write_sweep(tmp_path)
    expected = aggregate(sweep, figure=False).rerun
    assert main([str(sweep), "--rerun-missing", "--run", "--no-figure"]) == 3

    def without_dir(command: list[str]) -> list[str]:  # the rerun folders' time stamps differ between runs
        return [o for o in command if not o.startswith("hydra.sweep.dir=")]

    # each run without the aggregate callback: --run aggregates once, at its end
    callback = [o for o in expected[0] if "hydra.callbacks.aggregate" in o]
    assert callback, expected[0]
    assert [without_dir(c) for c in ran] == [
        [sys.executable, *[o for o in without_dir(e)[1:] if o not in callback], "~hydra.callbacks.aggregate"]
        for e in expected
    ]
    out = capsys.readouterr().out
    assert out.count("+ python -m dynfly.train ") == len(expected) > 0


def test_not_a_sweep_dir(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"multirun\.yaml"):
        aggregate(tmp_path)


@pytest.mark.parametrize("width", [60, 400])
def test_printed_tables_fit_the_console_or_keep_the_full_columns(tmp_path: Path, width: int) -> None:
    """A console too narrow for every column gets the Full ones, unfolded, and the Markdown file with the rest."""
    import io

    from rich.console import Console

    from dynfly.aggregate.run import print_aggregate

    result = aggregate(write_sweep(tmp_path), figure=False)
    buffer = io.StringIO()
    print_aggregate(result, Console(file=buffer, width=width))
    text = buffer.getvalue()
    markdown = result.written[0].parent / f"{next(iter(result.tables)).key}.md"
    squeezed = "".join(text.split())  # the caption may wrap
    narrow = width == 60
    assert ("Hard" in text.replace("Full only; Hard", "")) == (not narrow)
    assert ("".join(f"Full only; Hard in {markdown}".split()) in squeezed) == narrow  # the table's own levels
    assert "15.00" in text and "Variant A" in text  # the cells and the row names are whole


@pytest.mark.parametrize(
    ("levels", "caption"), [(("easy", "hard"), "Easy only; Hard in x.md"), (("full",), None)]
)
def test_a_narrow_console_keeps_a_difficulty_the_table_has(levels, caption) -> None:
    """A table without Full columns crashed the narrow fallback (it asked for Full); one of a single difficulty
    has nothing to leave out and prints whole, uncaptioned."""
    import io

    from rich.console import Console
    from rich.table import Table

    from dynfly.console import print_within_width

    asked = []

    def table_of(kept):
        asked.append(kept)
        table = Table()
        for level in kept or levels:
            for i in range(4):
                table.add_column(f"{level} column {i} with a long header")
        return table

    buffer = io.StringIO()
    print_within_width(Console(file=buffer, width=60), table_of, "x.md", levels)
    squeezed = "".join(buffer.getvalue().split())
    if caption is None:
        assert asked == [None] and "only;" not in squeezed
    else:
        assert asked == [None, ("easy",)] and "".join(caption.split()) in squeezed


def test_an_evaluate_sweep_names_the_data_its_checkpoints_report(tmp_path: Path) -> None:
    """``python -m dynfly.evaluate -m ckpt_path=... eval.steps=1,2`` has no ``data`` choice of its own: the table's
    block is named after the data the jobs' checkpoints were trained on, where they agree."""
    from dynfly.aggregate.jobs import Job
    from dynfly.aggregate.run import _dataset_name

    def job(data: str | None) -> Job:
        return Job(tmp_path, (), {"options": {"data": data}} if data else {}, "ok")

    bare = OmegaConf.create({"hydra": {"runtime": {"choices": {}}}})
    assert _dataset_name(bare, None, [job("embedded"), job("embedded"), job(None)]) == "embedded"
    assert _dataset_name(bare, None, [job("embedded"), job("openuav")]) == "unknown data"
    chosen = OmegaConf.create({"hydra": {"runtime": {"choices": {"data": "features"}}}})
    assert _dataset_name(chosen, None, [job("embedded")]) == "features"


def _edit_table(sweep: Path, edit) -> None:
    multirun = OmegaConf.to_container(OmegaConf.load(sweep / "multirun.yaml"))
    edit(multirun["dynfly_table"])
    OmegaConf.save(OmegaConf.create(multirun), sweep / "multirun.yaml")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.update(tabels=t.pop("tables")), r"dynfly_table: unknown keys \['tabels'\]"),
        (
            lambda t: t.update(figure={"x": "+experiment", "splits": ["test_seen"]}),
            r"dynfly_table\.figure: unknown keys \['splits'\]",
        ),
        (lambda t: t.update(figure={"split": "test_seen"}), r"dynfly_table\.figure: key 'x' .* is missing"),
        (
            lambda t: t["tables"][0].update(difficulties=["Full"]),
            r"dynfly_table\.tables\[0\]\.difficulties: unknown difficulties \['Full'\]",
        ),
        (
            lambda t: t["tables"][0].update(improvement={"of": "Variant A", "ovr": "Variant B"}),
            r"dynfly_table\.tables\[0\]\.improvement: unknown keys \['ovr'\]",
        ),
    ],
)
def test_a_misspelt_table_block_is_an_error(tmp_path: Path, edit, message: str) -> None:
    """A typo in the sweep file's table block must not fall back to a default or an empty table unnoticed."""
    sweep = write_sweep(tmp_path)
    _edit_table(sweep, edit)
    with pytest.raises(ValueError, match=message):
        aggregate(sweep, figure=False)


def test_a_metrics_file_that_is_not_an_object_is_a_failed_job(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path)
    (sweep / "0" / "metrics.json").write_text("[1, 2]")
    result = aggregate(sweep, figure=False)
    failed = {j.overrides: j.status for j in result.status.failed}
    assert (
        failed[("+experiment=a", "seed=0", "debug=fast")] == "metrics.json holds a JSON list, not an object"
    )
    assert cell(result, "fake", "Variant A", ("test_unseen", "full", "SR")).n == 1


@pytest.mark.parametrize("value", ["n/a", True, "95"])
def test_a_value_that_is_not_a_number_fails_its_job_and_names_the_file_and_field(
    tmp_path: Path, value
) -> None:
    """One job's bad value must not stop the aggregation of the others: that job is failed, with the reason."""
    sweep = write_sweep(tmp_path)
    path = sweep / "0" / "metrics.json"
    result = json.loads(path.read_text())
    result["closed_loop"]["test_unseen"]["full"]["SR"] = value
    path.write_text(json.dumps(result))
    aggregated = aggregate(sweep, figure=False)
    failed = {j.overrides: j.status for j in aggregated.status.failed}
    assert failed[("+experiment=a", "seed=0", "debug=fast")] == (
        f"{path}: closed_loop.test_unseen.full.SR = {value!r} is not a number"
    )
    a = cell(aggregated, "fake", "Variant A", ("test_unseen", "full", "SR"))
    assert (a.mean, a.n) == (20.0, 1)  # seed 1 alone
    assert len(aggregated.status.done) == 2


def test_the_figure_refuses_two_rows_at_one_x(tmp_path: Path) -> None:
    """Another axis swept beside the figure's x gives two rows per x: drawing one of them silently is wrong."""
    from dynfly.aggregate.jobs import Job
    from dynfly.aggregate.tables import Group, render_figure

    def group(label: str, *overrides: str, sr: float = 50.0) -> Group:
        result = {"closed_loop": {"test_unseen": {"full": {"SR": sr}}}}
        return Group(label, overrides, [Job(tmp_path, overrides, result, "ok")])

    spec = {"x": "head.n_ctrl", "metrics": ["SR"]}
    two = [group("a", "head.n_ctrl=2", "head.steps=5"), group("b", "head.n_ctrl=2", "head.steps=10", sr=10.0)]
    with pytest.raises(ValueError, match=r"rows 'a' and 'b' both have head\.n_ctrl=2; .* --no-figure"):
        render_figure(spec, two, tmp_path, "two")
    with pytest.raises(ValueError, match=r"row 'c' has head\.n_ctrl='many', not a number"):
        render_figure(spec, [group("c", "head.n_ctrl=many")], tmp_path, "bad")
    assert [p.suffix for p in render_figure(spec, [two[0], group("d", "head.n_ctrl=4")], tmp_path, "ok")] == [
        ".png",
        ".pdf",
    ]


def test_a_list_valued_row_selector_matches_the_override_hydra_writes() -> None:
    """``value_string`` spells a list as an override does, so ``{eval.splits: [a, b]}`` selects ``eval.splits=[a,b]``."""
    from dynfly.aggregate.overrides import value_string
    from dynfly.aggregate.tables import _matches, _row_specs

    assert value_string(["test_seen", "unseen_map"]) == "[test_seen,unseen_map]"
    assert value_string([True, None, 0.25]) == "[true,null,0.25]"
    ((_, selector),) = _row_specs({"two splits": {"eval.splits": ["test_seen", "unseen_map"]}})
    assert _matches(("eval.splits=[test_seen,unseen_map]", "head=mlp"), selector)


def _with_rows(tmp_path: Path, rows: dict) -> Path:
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.rows = rows
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    return sweep


def test_the_most_specific_row_takes_the_jobs(tmp_path: Path) -> None:
    """Overlapping row selectors: the one naming more overrides wins; the other row stays, empty."""
    rows = {"A": {"+experiment": "a"}, "A fast": {"+experiment": "a", "debug": "fast"}}
    result = aggregate(_with_rows(tmp_path, rows), figure=False)
    assert cell(result, "fake", "A fast", ("test_unseen", "full", "SR")).n == 2  # seeds 0 and 1 of a
    assert cell(result, "fake", "A", ("test_unseen", "full", "SR")).n == 0


def test_a_row_matching_several_variants_names_each_by_what_tells_them_apart(tmp_path: Path) -> None:
    result = aggregate(_with_rows(tmp_path, {"X": {"debug": "fast"}}), figure=False)
    labels = [r.label for b in result.tables[0].blocks for r in b.rows if not b.title.startswith("Published")]
    assert "X [+experiment=a]" in labels and "X [+experiment=b]" in labels
    assert cell(result, "fake", "X [+experiment=a]", ("test_unseen", "full", "SR")).mean == 15.0


def test_published_numbers_stand_only_under_the_split_the_paper_reports(tmp_path: Path) -> None:
    """The component ablation is published for Test Unseen: its MLP Head SR there (23.69), nothing under Test Seen."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.tables[0].splits = ["test_seen", "test_unseen"]
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    result = aggregate(sweep, figure=False)
    assert cell(result, "fake", "MLP Head", ("test_unseen", "full", "SR")).mean == pytest.approx(23.69)
    assert math.isnan(cell(result, "fake", "MLP Head", ("test_seen", "full", "SR")).mean)


def _rerun_lines(sweep: Path, capsys: pytest.CaptureFixture[str]) -> list[list[str]]:
    """The commands ``--rerun-missing`` prints for ``sweep``, each split as a shell would."""
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    return [shlex.split(line) for line in capsys.readouterr().out.strip().splitlines()]


def test_a_callback_without_sweep_dir_is_added_to_with_a_plus(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep file whose aggregate callback names only ``_target_`` got ``hydra.callbacks.aggregate.sweep_dir=``
    without ``+``, which Hydra refuses (no such key to override): the rerun failed before any job ran."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.hydra.callbacks.aggregate = {"_target_": "dynfly.aggregate.AggregateCallback"}
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    commands = _rerun_lines(sweep, capsys)
    assert len(commands) == 2
    for command in commands:
        callback = [o for o in command if "hydra.callbacks.aggregate" in o]
        assert callback == [f"+hydra.callbacks.aggregate.sweep_dir={sweep}"]


def test_each_rerun_command_has_a_folder_of_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two rerun commands (a, seed 2 and b, seeds 1 and 2) wrote into one ``rerun-<time>`` folder, the second's
    job 0 over the first's."""
    sweep = write_sweep(tmp_path)
    commands = _rerun_lines(sweep, capsys)
    folders = [o.partition("=")[2] for c in commands for o in c if o.startswith("hydra.sweep.dir=")]
    assert len(commands) == 2 and len(folders) == 2
    assert len(set(folders)) == 2
    assert all(Path(f).parent == sweep and Path(f).name.startswith("rerun-") for f in folders)


def test_the_callbacks_sweep_dir_is_the_folder_aggregated(tmp_path: Path) -> None:
    """``AggregateCallback(sweep_dir=...)`` (a rerun completing a sweep) aggregated the rerun's own folder, so the
    completed sweep's tables were never rewritten."""
    sweep = write_sweep(tmp_path)
    rerun = tmp_path / "rerun-elsewhere"
    AggregateCallback(sweep_dir=str(sweep), figure=False).on_multirun_end(
        OmegaConf.create({"hydra": {"sweep": {"dir": str(rerun)}}})
    )
    summary = json.loads((sweep / "tables" / "summary.json").read_text())
    assert (summary["expected"], summary["finished"]) == (6, 3)
    assert (sweep / "tables" / "fake.md").exists() and not rerun.exists()


def test_summary_json_lists_every_job_that_never_ran(tmp_path: Path) -> None:
    """summary.json's ``missing`` kept only the first job that never ran."""
    import shutil

    sweep = write_sweep(tmp_path)
    shutil.rmtree(sweep / "0")  # (a, seed 0) never ran either, besides (b, seed 2)
    result = aggregate(sweep, figure=False)
    summary = json.loads((sweep / "tables" / "summary.json").read_text())
    assert summary["missing"] == [
        ["+experiment=a", "seed=0", "debug=fast"],
        ["+experiment=b", "seed=2", "debug=fast"],
    ]
    assert [list(o) for o in result.status.missing] == summary["missing"]
