"""Inside a sweep each job's closed-loop test is one log line (the sweep prints the tables at its end); a single run
prints the paper-shaped tables."""

from __future__ import annotations

import logging

import pytest
from omegaconf import OmegaConf

from dynfly import cli_errors
from dynfly.closed_loop import run_closed_loop, success_summary

EVAL = {
    "splits": ["test_seen", "unseen_map"],
    "max_episodes": 2,
    "batch_size": 256,
    "max_steps": 40,
    "execute": 5,
    "stop_distance": 18.0,
    "success_radius": 20.0,
    "ndtw_eta": 3.0,
    "steps": None,
    "plot_episodes": 0,
}


def test_success_summary_names_each_split_and_its_full_sr():
    report = {"test_seen": {"full": {"SR": 45.0}, "easy": {"SR": 50.0}}, "unseen_map": {"full": {"SR": 62.5}}}
    assert success_summary(report) == "SR test_seen 45.0, unseen_map 62.5"


@pytest.mark.parametrize("multirun", [False, True])
def test_a_sweep_job_logs_one_line_instead_of_the_tables(
    tiny_source, tmp_path, caplog, capsys, monkeypatch, multirun
):
    monkeypatch.setattr(cli_errors, "in_multirun", lambda: multirun)
    with caplog.at_level(logging.INFO, logger="dynfly.closed_loop"):
        report = run_closed_loop(
            tiny_source, None, OmegaConf.create(EVAL), 7, 4, tmp_path
        )  # the expert flies
    printed = capsys.readouterr().out
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("closed loop: SR")]
    if multirun:
        assert lines == [
            f"closed loop: {success_summary(report)} (every metric in {tmp_path / 'metrics.json'})"
        ]
        assert "Closed-loop navigation" not in printed
    else:
        assert not lines and "Closed-loop navigation" in printed and "Trajectory quality" in printed
