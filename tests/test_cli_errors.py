"""A bad setting stops ``train`` / ``evaluate`` / ``export`` with one line naming it and exit status 1, the reason in
the run's log file; a multirun still records the job as failed for ``dynfly.aggregate``; ``HYDRA_FULL_ERROR=1``
gives the traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from dynfly.cli_errors import reported_errors
from dynfly.errors import ConfigError, NonFiniteError
from helpers import run_module

SOLVER_ERROR = "head: cannot build 'dynfly.heads.SplineDiTHead': head.solver='rk4': unknown; known solvers: euler, midpoint, heun"


def _one_error_line(done, prog: str) -> str:
    """The run's only stderr line, which must be ``prog: error: ...``; no traceback anywhere."""
    assert done.returncode == 1, done.stdout[-2000:] + done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"{prog}: error: ")
    output = done.stdout + done.stderr
    assert "Traceback" not in output and "HYDRA_FULL_ERROR" not in output
    return lines[0].removeprefix(f"{prog}: error: ")


def test_train_bad_setting_is_one_line_exit_1_and_in_train_log(tmp_path: Path) -> None:
    done = run_module("dynfly.train", "debug=fast", "head.solver=rk4", f"hydra.run.dir={tmp_path}")
    assert _one_error_line(done, "dynfly.train") == SOLVER_ERROR
    log = (tmp_path / "train.log").read_text()
    assert f"[dynfly.train][ERROR] - {SOLVER_ERROR}" in log
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize(
    ("settings", "expected"),
    [
        (("eval.splits=[test_unseen]",), "eval.splits: unknown split(s) ['test_unseen']; known: "),
        (
            ("ckpt_path=/nonexistent/last.ckpt",),
            "ckpt_path='/nonexistent/last.ckpt': no such checkpoint file",
        ),
        (
            ("policy=expert", "ckpt_path=/nonexistent/last.ckpt"),
            "ckpt_path='/nonexistent/last.ckpt' resumes training, but this run trains nothing (policy=expert)",
        ),
    ],
)
def test_train_names_a_bad_eval_or_resume_setting_before_it_fits(
    tmp_path: Path, settings: tuple[str, ...], expected: str
) -> None:
    """Found only after the fit (a bad eval setting), inside Lightning's traceback (a resume path), or never (a
    resume path of a run that trains nothing): now before."""
    done = run_module("dynfly.train", "debug=fast", *settings, f"hydra.run.dir={tmp_path}")
    assert _one_error_line(done, "dynfly.train").startswith(expected)
    assert not (tmp_path / "checkpoints").exists()


def test_hydra_full_error_still_gives_the_traceback(tmp_path: Path) -> None:
    done = run_module(
        "dynfly.train",
        "debug=fast",
        "loss.vel=-1",
        f"hydra.run.dir={tmp_path}",
        env={"HYDRA_FULL_ERROR": "1"},
    )
    assert done.returncode == 1
    assert "Traceback" in done.stderr and "dynfly.errors.ConfigError: loss: cannot build" in done.stderr


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((), "ckpt_path is required"),
        (
            ("ckpt_path=/nonexistent/last.ckpt",),
            "ckpt_path='/nonexistent/last.ckpt': no such checkpoint file",
        ),
    ],
)
def test_evaluate_without_a_checkpoint_is_one_line(
    tmp_path: Path, args: tuple[str, ...], expected: str
) -> None:
    done = run_module("dynfly.evaluate", *args, f"hydra.run.dir={tmp_path}")
    assert _one_error_line(done, "dynfly.evaluate").startswith(expected)
    assert f"[ERROR] - {expected}" in (tmp_path / "evaluate.log").read_text()


def test_export_bad_format_is_one_line(tmp_path: Path) -> None:
    done = run_module(
        "dynfly.export", "ckpt_path=/nonexistent.ckpt", "format=tflite", f"out={tmp_path / 'm.x'}"
    )
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert (
        done.stderr.strip() == "dynfly.export: error: format='tflite': unknown; known: pt2, torchscript, onnx"
    )


def test_a_multirun_records_each_failing_job_as_failed(tmp_path: Path) -> None:
    from dynfly.aggregate import aggregate

    sweep = tmp_path / "sweep"
    done = run_module("dynfly.train", "-m", "debug=fast", "head.solver=rk4,bogus", f"hydra.sweep.dir={sweep}")
    output = done.stdout + done.stderr
    assert done.returncode == 1, output[-3000:]
    assert "Traceback" not in output
    assert SOLVER_ERROR in done.stderr  # the sweep's last words: the first failure's message
    for num, solver in ((0, "rk4"), (1, "bogus")):
        job = sweep / str(num)
        assert not (job / "metrics.json").exists()
        assert (
            f"[dynfly.train][ERROR] - head: cannot build 'dynfly.heads.SplineDiTHead': head.solver='{solver}'"
            in ((job / "train.log").read_text())
        )
    status = aggregate(sweep, figure=False).status
    assert not status.done and not status.missing
    assert [j.overrides for j in status.failed] == [
        ("debug=fast", "head.solver=rk4"),
        ("debug=fast", "head.solver=bogus"),
    ]
    assert status.failed[0].status == f"no metrics.json; train.log: {SOLVER_ERROR}"


def test_reported_errors_in_process(capsys: pytest.CaptureFixture) -> None:
    """Outside a Hydra run (a single run): dynfly's errors become one line and status 1; others pass through."""
    from dynfly.data.openuav import OpenUAVFormatError
    from dynfly.errors import MissingFileError

    for error in (
        ConfigError("x.y=3: too big"),
        NonFiniteError("step 4: loss term 'vel' is nan"),
        OpenUAVFormatError(
            "a/b/merged_data.json", "trajectory_raw_detailed[3].orientation", "zero quaternion"
        ),
        MissingFileError("ckpt_path='x.ckpt': no such checkpoint file"),
    ):
        with pytest.raises(SystemExit) as stop, reported_errors("dynfly.train"):
            raise error
        assert stop.value.code == 1
        assert capsys.readouterr().err == f"dynfly.train: error: {error}\n"
    with pytest.raises(RuntimeError, match="a bug"), reported_errors("dynfly.train"):
        raise RuntimeError("a bug")  # not a setting: the traceback is the story


def test_reported_errors_keeps_the_exception_under_hydra_full_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ConfigError, match="x=1"), reported_errors("dynfly.train"):
        raise ConfigError("x=1")


def test_hydra_full_error_0_keeps_the_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """``HYDRA_FULL_ERROR=0`` (Hydra's own off value) gave the traceback, as if it were 1."""
    from dynfly.cli_errors import full_error, plain_errors

    monkeypatch.setenv("HYDRA_FULL_ERROR", "0")
    assert full_error() is False
    with pytest.raises(SystemExit) as stop, plain_errors("dynfly.export"):
        raise ConfigError("format='tflite': unknown")
    assert stop.value.code == "dynfly.export: error: format='tflite': unknown"
    with pytest.raises(SystemExit) as stop, reported_errors("dynfly.train"):
        raise ConfigError("x.y=3: too big")
    assert stop.value.code == 1
    assert capsys.readouterr().err == "dynfly.train: error: x.y=3: too big\n"
