"""The command line: ``--only`` runs an opt-in section by name, ``--repeats`` and the flags reach the settings,
and the exit status is 1 when any section failed."""

from __future__ import annotations

import json

import pytest

from dynfly.bench import __main__ as cli
from dynfly.bench.report import Row


def test_only_selects_the_opt_in_quality_section() -> None:
    assert cli.selected_sections("quality", quality=False) == ["quality"]
    assert cli.selected_sections(" quality , dtw", quality=False) == ["dtw", "quality"]
    assert "quality" not in cli.selected_sections("", quality=False)


@pytest.mark.parametrize("smoke", [False, True])
def test_flags_reach_the_settings(smoke: bool) -> None:
    argv = ["--repeats", "3", "--compile", "--quality", "--ckpt", "model.ckpt"] + (
        ["--smoke"] if smoke else []
    )
    s = cli.settings_from_args(cli.parse_args(argv))
    assert (s.repeats, s.compile, s.quality, s.ckpt, s.smoke) == (3, True, True, "model.ckpt", smoke)
    assert cli.settings_from_args(cli.parse_args(["--smoke"] if smoke else [])).repeats == (2 if smoke else 5)
    with pytest.raises(SystemExit, match="repeats"):
        cli.settings_from_args(cli.parse_args(["--repeats", "0"]))


def test_exit_status_is_one_when_any_section_failed(monkeypatch, tmp_path, capsys) -> None:
    """One failed section among measured ones: exit status 1; none failed: 0; the JSON names the sections."""
    ok = Row("3 DTW", "fine", 1.0, "pairs/s")
    error = Row("dtw", "dtw section", None, "", status="error", note="RuntimeError: boom")
    for rows, status in (([ok, error], 1), ([ok], 0)):
        monkeypatch.setattr(cli, "run_sections", lambda names, settings, log, rows=rows: list(rows))
        path = tmp_path / f"bench-{status}.json"
        assert cli.main(["--only", "dtw", "--json", str(path)]) == status
        data = json.loads(path.read_text())
        assert data["meta"]["sections"] == ["dtw"] and data["meta"]["mode"] == "full"
        assert [r["status"] for r in data["rows"]] == [r.status for r in rows]
    capsys.readouterr()
