"""dynfly.aggregate on damaged sweep folders: a bad multirun.yaml or ``--out`` is one line naming the file or
folder; a bad job file fails that job only (listed with its reason), and a job folder from another sweep is left
out of the tables and the counts."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from rich.console import Console

from dynfly.aggregate import aggregate, main
from dynfly.aggregate.run import print_aggregate
from dynfly.errors import ConfigError
from test_aggregate import cell, expand, write_sweep

A0 = ("+experiment=a", "seed=0", "debug=fast")


def printed(result) -> str:
    """What ``print_aggregate`` shows, on one line per job however wide."""
    buffer = io.StringIO()
    print_aggregate(result, Console(file=buffer, width=400))
    return buffer.getvalue()


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (
            "hydra: [unclosed\n",
            "not valid YAML: expected ',' or ']', but got '<stream end>' at line 2, column 1",
        ),
        ("- a\n- b\n", "holds a YAML list, not the mapping Hydra writes"),
        ("", "no 'hydra' key (not a multirun.yaml written by Hydra)"),
        ("seed: 0\n", "no 'hydra' key (not a multirun.yaml written by Hydra)"),
        ("hydra: 3\n", "'hydra' is 3, not a mapping"),
        ("hydra: {job: {config_name: x}}\n", "no 'hydra.overrides.task' key"),
    ],
)
def test_a_corrupt_multirun_yaml_is_one_line_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str, reason: str
) -> None:
    sweep = write_sweep(tmp_path)
    path = sweep / "multirun.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        aggregate(sweep, figure=False)
    assert str(error.value).startswith(f"{path}: " if "holds" not in reason else f"{path} ")
    assert reason in str(error.value) and "\n" not in str(error.value)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as stop:
        main([str(sweep), "--no-figure"])
    assert stop.value.code == f"python -m dynfly.aggregate: error: {error.value}"


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        (
            "[unclosed\n",
            "overrides.yaml: not valid YAML: expected ',' or ']', but got '<stream end>' at line 2, column 1",
        ),
        ("{seed: 0}\n", "overrides.yaml holds {'seed': 0}, not a list of override strings"),
        ("- seed=0\n- 3\n", "overrides.yaml holds ['seed=0', 3], not a list of override strings"),
        ("- 'seed=[0'\n", "overrides.yaml: not an override list:"),
    ],
)
def test_a_corrupt_overrides_yaml_fails_that_job_only(tmp_path: Path, text: str, reason: str) -> None:
    sweep = write_sweep(tmp_path)
    path = sweep / "0" / ".hydra" / "overrides.yaml"
    path.write_text(text)
    result = aggregate(sweep, figure=False)
    unknown = [j for j in result.status.failed if not j.overrides_known]
    assert [j.path for j in unknown] == [sweep / "0"]
    assert unknown[0].status.startswith(str(path)) or unknown[0].status.startswith(f"unreadable {path}")
    assert reason in unknown[0].status
    # the others are aggregated: Variant A is seed 1 alone; which job folder 0 was is unknown, so A0 is missing
    a = cell(result, "fake", "Variant A", ("test_unseen", "full", "SR"))
    assert (a.mean, a.n) == (20.0, 1)
    assert len(result.status.done) == 2 and A0 in result.status.missing
    assert frozenset(A0) in set().union(*(expand(c) for c in result.rerun))  # the rerun completes the sweep
    assert f"failed  (overrides unknown)  ({unknown[0].status}; {sweep / '0'})" in printed(result)


def test_two_corrupt_overrides_files_are_both_listed(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path)
    for num in ("0", "1"):
        (sweep / num / ".hydra" / "overrides.yaml").write_text("[unclosed\n")
    failed = aggregate(sweep, figure=False).status.failed
    assert sorted(j.path.name for j in failed if not j.overrides_known) == ["0", "1"]


@pytest.mark.parametrize("where", ["proc", "under a file"])
def test_an_out_folder_that_cannot_be_made_is_one_line_before_any_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    sweep = write_sweep(tmp_path)
    if where == "proc":
        out, reason = Path("/proc/x"), "No such file or directory"
    else:
        (tmp_path / "file").write_text("")
        out, reason = tmp_path / "file" / "x", "Not a directory"

    def no_table(*args, **kwargs):
        raise AssertionError("a table was computed before --out was checked")

    monkeypatch.setattr("dynfly.aggregate.run.build_table", no_table)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as stop:
        main([str(sweep), "--out", str(out), "--no-figure"])
    assert stop.value.code == f"python -m dynfly.aggregate: error: --out {out}: cannot create it: {reason}"


def test_a_non_numeric_metric_is_listed_failed_by_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    sweep = write_sweep(tmp_path)
    path = sweep / "0" / "metrics.json"
    metrics = json.loads(path.read_text())
    metrics["closed_loop"]["test_unseen"]["full"]["NE"] = "95"
    path.write_text(json.dumps(metrics))
    assert main([str(sweep), "--no-figure"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"{path}: closed_loop.test_unseen.full.NE = '95' is not a number" in out
    assert "2 of 6 jobs finished" in out
    summary = json.loads((sweep / "tables" / "summary.json").read_text())
    assert summary["finished"] == 2 and len(summary["failed"]) == 3


def _copy_in_a_job(sweep: Path, name: str, overrides: list[str]) -> Path:
    """Job folder ``0`` (finished, SR 10) copied to ``name`` with other ``overrides``."""
    job = sweep / name
    shutil.copytree(sweep / "0", job)
    OmegaConf.save(OmegaConf.create(overrides), job / ".hydra" / "overrides.yaml")
    return job


def test_a_job_folder_from_another_sweep_is_left_out(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path)
    stray = _copy_in_a_job(sweep, "from-elsewhere", ["+experiment=z", "seed=0", "debug=fast"])
    result = aggregate(sweep, figure=False)
    status = result.status
    assert [j.path for j in status.foreign] == [stray]
    assert len(status.expected) == 6 and len(status.done) == 3 and len(status.failed) == 2
    assert [r.label for r in result.tables[0].blocks[0].rows] == ["Variant A", "Variant B", "Variant C"]
    text = printed(result)
    assert "3 of 6 jobs finished" in text
    assert f"not part of this sweep +experiment=z seed=0 debug=fast  (left out; {stray})" in text
    summary = json.loads((sweep / "tables" / "summary.json").read_text())
    assert summary["not_in_sweep"] == [
        {"overrides": ["+experiment=z", "seed=0", "debug=fast"], "path": str(stray)}
    ]
    assert summary["finished"] == 3
    assert not any("+experiment=z" in r["method"] for r in summary["tables"]["fake"])


def test_a_rerun_with_its_overrides_in_another_order_still_completes_the_sweep(tmp_path: Path) -> None:
    sweep = write_sweep(tmp_path)
    _copy_in_a_job(sweep, "rerun-x/0", ["seed=2", "debug=fast", "+experiment=b"])
    result = aggregate(sweep, figure=False)
    assert result.status.missing == [] and not result.status.foreign
    assert ("+experiment=b", "seed=2", "debug=fast") in result.status.done


def test_another_sweeper_keeps_every_job_folder(tmp_path: Path) -> None:
    """Optuna & co. do not say which jobs they launch: no folder can be told foreign, all are counted."""
    sweep = write_sweep(tmp_path, with_table=False)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.hydra.sweeper._target_ = "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper"
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    _copy_in_a_job(sweep, "extra", ["+experiment=z", "seed=0", "debug=fast"])
    status = aggregate(sweep, figure=False).status
    assert status.expected is None and not status.foreign
    assert ("+experiment=z", "seed=0", "debug=fast") in status.done


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        (
            "splits",
            ["test_unsen"],
            r"dynfly_table\.tables\[0\]\.splits: unknown splits \['test_unsen'\]; known: \[",
        ),
        (
            "metrics",
            ["SR", "SPLL"],
            r"dynfly_table\.tables\[0\]\.metrics: unknown metrics \['SPLL'\]; known: \['NDTW'",
        ),
        ("metrics", "SR", r"dynfly_table\.tables\[0\]\.metrics='SR': expected a list of metrics"),
        (
            "paper",
            "component_ablaton",
            r"dynfly_table\.tables\[0\]\.paper='component_ablaton': no published table",
        ),
    ],
)
def test_a_misspelt_table_name_is_one_line(tmp_path: Path, field: str, value, message: str) -> None:
    """A misspelt split or metric gave a column of empty cells beside 'every job finished'; a misspelt paper
    table was a KeyError traceback."""
    sweep = write_sweep(tmp_path)
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table.tables[0][field] = value
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    with pytest.raises(ConfigError, match=message):
        aggregate(sweep, figure=False)


def test_a_hand_typed_list_override_counts_as_the_sweeps_job(tmp_path: Path) -> None:
    """A rerun typed as ``eval.splits=[c, d]`` (Hydra keeps the spelling in overrides.yaml) is the sweeper's
    ``eval.splits=[c,d]``: the overrides are compared re-spelt, or the job was foreign and still missing."""
    sweep = write_sweep(tmp_path, with_table=False, key="eval.splits", values=("[a,b]", "[c,d]"))
    _copy_in_a_job(sweep, "rerun-x/0", ["eval.splits=[c, d]", "seed=2", "debug=fast"])
    status = aggregate(sweep, figure=False).status
    assert status.missing == [] and not status.foreign
    assert ("eval.splits=[c,d]", "seed=2", "debug=fast") in status.done
    assert len(status.done) == 4


def test_a_superseded_run_is_printed_with_its_folder(tmp_path: Path) -> None:
    """Of two finished runs of one job the later one counts; the older one's folder must be named, or its numbers
    vanish from the tables without a word."""
    import os

    sweep = write_sweep(tmp_path)
    older = sweep / "0"
    newer = _copy_in_a_job(sweep, "rerun-x/0", list(A0))
    os.utime(older / "metrics.json", (1_000_000, 1_000_000))
    os.utime(newer / "metrics.json", (2_000_000, 2_000_000))
    result = aggregate(sweep, figure=False)
    assert [j.path for j in result.status.duplicates] == [older]
    assert result.status.done[A0].path == newer
    lines = [line.strip() for line in printed(result).splitlines() if line.strip().startswith("superseded")]
    assert lines == [f"superseded by a later run {older}"]


def test_an_out_folder_without_write_permission_is_one_line_before_any_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A read-only ``--out`` (tests run as root, so the denial is simulated) must stop before the tables are
    computed, not half way through writing them; read permission alone is not enough."""
    import os

    sweep = write_sweep(tmp_path)
    out = tmp_path / "read-only"
    real_access = os.access

    def read_only(path, mode, *args, **kwargs) -> bool:
        """Readable and searchable, not writable: what ``chmod a-w`` gives a user other than root."""
        return not (Path(path) == out and mode & os.W_OK) and real_access(path, mode, *args, **kwargs)

    def no_table(*args, **kwargs):
        raise AssertionError("a table was computed before --out was checked")

    monkeypatch.setattr(os, "access", read_only)
    monkeypatch.setattr("dynfly.aggregate.run.build_table", no_table)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as stop:
        main([str(sweep), "--out", str(out), "--no-figure"])
    assert (
        stop.value.code
        == f"python -m dynfly.aggregate: error: --out {out}: cannot write to it: permission denied"
    )
