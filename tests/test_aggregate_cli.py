"""``python -m dynfly.aggregate``'s messages: a complete sweep says so, the rerun hint names the real folder, a
failed job's reason comes from its log, and a folder that is not a sweep is one line with exit status 1."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from dynfly.aggregate import aggregate, main
from dynfly.aggregate.run import print_aggregate


def write_sweep(root: Path, outcomes: dict[int, str]) -> Path:
    """A BasicSweeper sweep over seed 0,1,2; each seed's job ends as ``outcomes`` says: ``ok``, ``failed`` (a
    train.log with an error record and no metrics.json) or absent from ``outcomes`` (never ran)."""
    sweep = root / "my sweep"  # a space: the printed command must quote it
    sweep.mkdir(parents=True)
    multirun = {
        "hydra": {
            "sweep": {"dir": str(sweep), "subdir": "${hydra.job.num}"},
            "sweeper": {
                "_target_": "hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
                "params": {"seed": "0,1,2"},
            },
            "overrides": {"hydra": [], "task": ["debug=fast"]},
            "job": {"name": "train", "config_name": "train"},
            "runtime": {"choices": {"data": "embedded"}, "config_sources": []},
        }
    }
    OmegaConf.save(OmegaConf.create(multirun), sweep / "multirun.yaml")
    for seed, outcome in outcomes.items():
        job = sweep / str(seed)
        (job / ".hydra").mkdir(parents=True)
        OmegaConf.save(OmegaConf.create([f"seed={seed}", "debug=fast"]), job / ".hydra" / "overrides.yaml")
        if outcome == "ok":
            cell = {"SR": 10.0 * seed, "NE": 5.0}
            closed = {"test_unseen": {"full": cell, "easy": cell, "hard": cell}}
            (job / "metrics.json").write_text(
                json.dumps({"status": "ok", "seed": seed, "closed_loop": closed})
            )
        else:
            (job / "train.log").write_text(
                "[2026-01-01 00:00:00,000][lightning.fabric.utilities.seed][INFO] - Seed set to 0\n"
                "[2026-01-01 00:00:01,000][dynfly.train][ERROR] - loss: cannot build 'X': loss.vel=-1.0: weights "
                "must be >= 0\n"
            )
    return sweep


def test_a_complete_sweep_says_no_job_is_missing(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    sweep = write_sweep(tmp_path, {0: "ok", 1: "ok", 2: "ok"})
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    captured = capsys.readouterr()
    assert captured.out == ""  # stdout holds only rerun commands
    assert (
        captured.err.strip()
        == f"no job is missing: all 3 expected jobs of {sweep} finished; nothing to rerun"
    )


def test_the_rerun_hint_names_the_sweep_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    sweep = write_sweep(tmp_path, {0: "ok", 1: "failed"})  # seed 2 never ran
    assert main([str(sweep), "--no-figure"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # the console may wrap
    assert "SWEEP_DIR" not in out
    assert (
        f"complete the sweep with `python -m dynfly.aggregate {shlex.quote(str(sweep))} --rerun-missing --run`"
        in (out)
    )
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    captured = capsys.readouterr()
    assert "no job is missing" not in captured.err and captured.out.startswith("python -m dynfly.train")


def test_a_failed_jobs_reason_is_read_from_its_log(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path, {0: "ok", 1: "failed"}), figure=False)
    (failed,) = result.status.failed
    assert failed.status == (
        "no metrics.json; train.log: loss: cannot build 'X': loss.vel=-1.0: weights must be >= 0"
    )
    assert result.status.missing == [("seed=2", "debug=fast")]


def test_a_sweep_where_every_job_failed_still_gets_its_table(tmp_path: Path) -> None:
    result = aggregate(write_sweep(tmp_path, {0: "failed", 1: "failed", 2: "failed"}), figure=False)
    assert len(result.status.failed) == 3 and not result.status.done
    assert any(p.suffix == ".md" for p in result.written)
    print_aggregate(result)


@pytest.mark.parametrize("kind", ["absent", "not a sweep"])
def test_a_folder_that_is_not_a_sweep_is_one_line_and_status_1(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    """In process the line is the ``SystemExit`` message, which Python prints to stderr with status 1."""
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    target = tmp_path / "nowhere" if kind == "absent" else tmp_path
    with pytest.raises(SystemExit) as stop:
        main([str(target)])
    line = str(stop.value.code)
    assert "\n" not in line and str(target) in line and line.startswith("python -m dynfly.aggregate: error:")
    assert ("no such directory" if kind == "absent" else "no multirun.yaml") in line
    assert not capsys.readouterr().out


def test_the_module_exits_1_on_a_missing_folder(tmp_path: Path) -> None:
    from helpers import run_module

    done = run_module("dynfly.aggregate", str(tmp_path / "absent"), "--rerun-missing")
    assert done.returncode == 1
    assert (
        done.stderr.strip() == f"python -m dynfly.aggregate: error: {tmp_path / 'absent'}: no such directory"
    )


def test_a_misspelt_table_block_is_one_line_and_status_1(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    sweep = write_sweep(tmp_path, {0: "ok", 1: "ok", 2: "ok"})
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    multirun.dynfly_table = {"name": "seeds", "tabels": [{"splits": ["test_unseen"]}]}
    OmegaConf.save(multirun, sweep / "multirun.yaml")
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as stop:
        main([str(sweep), "--no-figure"])
    assert stop.value.code == (
        "python -m dynfly.aggregate: error: dynfly_table: unknown keys ['tabels']; "
        "known: ['dataset', 'figure', 'name', 'rows', 'tables']"
    )
    assert not capsys.readouterr().err
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ValueError, match="tabels"):
        main([str(sweep), "--no-figure"])


def test_the_printed_rerun_command_quotes_a_sweep_folder_with_a_space(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Joined with plain spaces, ``hydra.sweep.dir=.../my sweep/rerun-...`` fell apart into two arguments in the
    shell the printed commands are piped into."""
    import re

    sweep = write_sweep(tmp_path, {0: "ok", 1: "failed"})  # seed 1 failed, seed 2 never ran
    assert main([str(sweep), "--rerun-missing", "--no-figure"]) == 0
    (line,) = capsys.readouterr().out.strip().splitlines()
    command = shlex.split(line)
    folders = [o for o in command if o.startswith("hydra.sweep.dir=")]
    assert len(folders) == 1
    assert re.fullmatch(
        rf"hydra\.sweep\.dir={re.escape(str(sweep))}/rerun-\d{{4}}-\d\d-\d\d_\d\d-\d\d-\d\d-\d{{6}}-0",
        folders[0],
    )
    assert command[-2:] == ["seed=2,1", "debug=fast"] and not any(o.startswith("sweep/") for o in command)
