"""Values of aggregated sweep tables: row grouping and order, best marks, escaping and the listed failures."""

from __future__ import annotations

import os
from pathlib import Path

from hydra.types import RunMode
from omegaconf import OmegaConf

from dynfly.aggregate import AggregateCallback, aggregate
from test_aggregate import cell, write_sweep

FULL_SR = ("test_unseen", "full", "SR")
FULL_NE = ("test_unseen", "full", "NE")


def _set_rows(sweep: Path, rows: dict, **table: object) -> Path:
    """``sweep`` with its ``dynfly_table.rows`` replaced by ``rows`` and its first table updated by ``table``."""
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.rows = rows
    for key, value in table.items():
        multirun.dynfly_table.tables[0][key] = value
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    return sweep


def _measured_labels(result) -> list[str]:
    return [r.label for r in result.tables[0].blocks[0].rows]


def test_a_float_row_value_selects_the_integer_override(tmp_path: Path) -> None:
    """A row selector written ``8.0`` takes the jobs run with ``head.n_ctrl=8`` (the same number)."""
    sweep = write_sweep(tmp_path, key="head.n_ctrl", values=("8", "16"))
    result = aggregate(_set_rows(sweep, {"Eight": {"head.n_ctrl": 8.0}}), figure=False)
    eight = cell(result, "fake", "Eight", FULL_SR)
    assert (eight.mean, eight.n) == (15.0, 2)


def test_only_the_seed_key_itself_is_dropped_from_a_rows_overrides(tmp_path: Path) -> None:
    """A swept ``data.seed`` is an axis of its own: its values stay two rows (the run ``seed`` is averaged)."""
    result = aggregate(
        write_sweep(tmp_path, with_table=False, key="data.seed", values=("0", "1")), figure=False
    )
    assert _measured_labels(result) == ["data.seed=0", "data.seed=1"]
    first = result.tables[0].blocks[0].rows[0].cells[FULL_SR]
    assert (first.mean, first.n) == (15.0, 2)


def test_unnamed_rows_follow_the_sweep_order_not_the_finish_order(tmp_path: Path) -> None:
    """Variant b finished before variant a: the rows are still a, then b, as the sweep lists them."""
    sweep = write_sweep(tmp_path, with_table=False)
    for num, stamp in ((0, 2_000_000_000), (1, 2_000_000_001), (3, 1_000_000_000)):
        os.utime(sweep / str(num) / "metrics.json", (stamp, stamp))
    assert _measured_labels(aggregate(sweep, figure=False)) == ["+experiment=a", "+experiment=b"]


def test_among_equally_specific_rows_the_first_of_the_sweep_file_takes_the_jobs(tmp_path: Path) -> None:
    """Variant a matches both one-key selectors: it goes to the row listed first; b matches only the second."""
    rows = {"First": {"+experiment": "a"}, "Second": {"debug": "fast"}}
    result = aggregate(_set_rows(write_sweep(tmp_path), rows), figure=False)
    assert _measured_labels(result) == ["First", "Second"]
    assert cell(result, "fake", "First", FULL_SR).n == 2
    second = cell(result, "fake", "Second", FULL_SR)
    assert (second.mean, second.n) == (30.0, 1)


def test_the_improvement_row_is_never_marked_best(tmp_path: Path) -> None:
    """B over A gives NE -15, below every measured NE: the best NE is still B's 30, the improvement unmarked."""
    rows = {"Variant A": {"+experiment": "a"}, "Variant B": {"+experiment": "b"}}
    sweep = _set_rows(write_sweep(tmp_path), rows, improvement={"of": "Variant B", "over": "Variant A"})
    result = aggregate(sweep, figure=False)
    assert cell(result, "fake", "Improvement", FULL_NE).mean == -15.0
    assert not cell(result, "fake", "Improvement", FULL_NE).best
    assert not cell(result, "fake", "Improvement", FULL_SR).best
    assert cell(result, "fake", "Variant B", FULL_NE).best


def test_row_labels_are_escaped_in_latex_and_markdown(tmp_path: Path) -> None:
    """A row named ``A & B | 50%_x #1`` reads ``A \\& B | 50\\%\\_x \\#1`` in LaTeX and ``A & B \\| 50%_x #1`` in
    Markdown."""
    rows = {"A & B | 50%_x #1": {"+experiment": "a"}}
    aggregate(_set_rows(write_sweep(tmp_path), rows), figure=False)
    tables = tmp_path / "sweep" / "tables"
    latex_rows = [line for line in (tables / "fake.tex").read_text().splitlines() if line.startswith("A ")]
    assert latex_rows == [
        r"A \& B | 50\%\_x \#1 & 15.00\,{\scriptsize$\pm$7.07}\,{\tiny(2)} & "
        r"45.00\,{\scriptsize$\pm$7.07}\,{\tiny(2)} & --\,{\tiny(0)} & --\,{\tiny(0)} \\"
    ]
    assert "| A & B \\| 50%_x #1 | 15.00 ± 7.07 (n=2) |" in (tables / "fake.md").read_text()


def test_failed_jobs_are_listed_in_sweep_order_wherever_their_folder_is(tmp_path: Path) -> None:
    """Job a/seed 2 failed in a rerun folder that sorts after job b/seed 1's: a's is still listed first."""
    sweep = write_sweep(tmp_path)
    (sweep / "rerun-x").mkdir()
    (sweep / "2").rename(sweep / "rerun-x" / "0")
    failed = aggregate(sweep, figure=False).status.failed
    assert [j.overrides for j in failed] == [
        ("+experiment=a", "seed=2", "debug=fast"),
        ("+experiment=b", "seed=1", "debug=fast"),
    ]


def test_a_failed_jobs_reason_is_the_last_error_its_log_recorded(tmp_path: Path) -> None:
    """Of two logged errors, the last one (the reason the job stopped) is the failed job's status."""
    sweep = write_sweep(tmp_path)
    (sweep / "2" / "train.log").write_text(
        "[2024-01-01 00:00:00,000][dynfly][ERROR] - a recovered warning\n"
        "[2024-01-01 00:00:01,000][dynfly][INFO] - going on\n"
        "[2024-01-01 00:00:02,000][dynfly][ERROR] - data.batch_size=0: expected an integer >= 1\n"
    )
    failed = aggregate(sweep, figure=False).status.failed[0]
    assert failed.status == "no metrics.json; train.log: data.batch_size=0: expected an integer >= 1"


def test_the_last_job_of_a_sweep_with_a_failed_job_aggregates_it(tmp_path: Path) -> None:
    """Hydra skips the multirun-end hook after a failure: the end of job 5 (the last of 6) writes the tables."""
    sweep = write_sweep(tmp_path)
    config = OmegaConf.create(
        {"hydra": {"mode": RunMode.MULTIRUN, "sweep": {"dir": str(sweep)}, "job": {"num": 5}}}
    )
    AggregateCallback(figure=False).on_job_end(config, None)
    assert (sweep / "tables" / "fake.md").is_file()


def test_latex_escapes_backslash_tilde_caret_and_a_leading_bracket(tmp_path: Path) -> None:
    """``[~x^2\\y]`` as a row label: no TeX command, no non-breaking space, no superscript, and no ``\\\\[``
    read as the previous row's optional argument."""
    aggregate(_set_rows(write_sweep(tmp_path), {"[~x^2\\y]": {"+experiment": "a"}}), figure=False)
    latex = (tmp_path / "sweep" / "tables" / "fake.tex").read_text().splitlines()
    (row,) = [line for line in latex if line.startswith("{[}")]
    assert row.startswith(r"{[}\textasciitilde{}x\textasciicircum{}2\textbackslash{}y{]} & 15.00")


def test_the_printout_keeps_bracketed_labels_and_overrides(tmp_path: Path) -> None:
    """Rich reads ``[...]`` as markup: a variant row ``MLP [head.n_ctrl=8]`` and a missing job's list override
    printed as ``MLP`` and ``data.eval_splits= seed=1`` before."""
    import io

    from rich.console import Console

    from dynfly.aggregate.run import print_aggregate

    result = aggregate(
        _set_rows(write_sweep(tmp_path), {"MLP [head.n_ctrl=8]": {"+experiment": "a"}}), figure=False
    )
    result.status.missing.append(("data.eval_splits=[test_seen,unseen_map]", "seed=1"))
    buffer = io.StringIO()
    print_aggregate(result, Console(file=buffer, width=400))
    text = buffer.getvalue()
    assert "MLP [head.n_ctrl=8]" in text
    assert "missing data.eval_splits=[test_seen,unseen_map] seed=1" in text
