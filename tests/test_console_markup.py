"""Text from the user or the code (overrides, paths, messages listing choices) is printed as written: rich reads
``[word ...]`` as markup, so ``known: [mlp, bspline]`` printed as ``known: `` before it was escaped."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from rich.console import Console

from dynfly.bench.report import Report, Row, speedup_row

BRACKETED = "known: [mlp, bspline] over [test_seen,unseen_map]"


def test_plugin_check_problems_keep_their_brackets(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import dynfly.plugins.__main__ as plugins_cli

    monkeypatch.setenv("COLUMNS", "400")
    monkeypatch.setattr(plugins_cli, "problems", lambda discovery, listing, check: [BRACKETED])
    assert plugins_cli.main(["--check"]) == 1
    assert f"problem: {BRACKETED}" in capsys.readouterr().out


def test_bench_names_peers_and_notes_keep_their_brackets() -> None:
    ok = speedup_row("1 sampling", "batch [a]", 2.0, "peer [b]", 1.0, "it/s", 1.0)
    ok.note = BRACKETED
    failed = Row("2 training", "loop [c]", None, "", status="error", note=f"ValueError: {BRACKETED}")
    out = io.StringIO()
    Report([ok, failed], {"mode": "smoke"}).print_table(Console(file=out, width=400, color_system=None))
    text = out.getvalue()
    for written in (
        "batch [a]",
        "peer [b]",
        "loop [c]",
        f"- batch [a]: {BRACKETED}",
        f"error: ValueError: {BRACKETED}",
    ):
        assert written in text, written


def test_the_aggregate_printout_keeps_a_bracketed_sweep_folder(tmp_path: Path) -> None:
    from dynfly.aggregate import aggregate
    from dynfly.aggregate.run import print_aggregate
    from test_aggregate import write_sweep

    root = tmp_path / "[lr=1e-3]"
    root.mkdir()
    result = aggregate(write_sweep(root), figure=False)
    out = io.StringIO()
    print_aggregate(result, Console(file=out, width=400))
    text = out.getvalue()
    assert f"jobs finished in {root / 'sweep'}" in text
    assert f"tables written to {root / 'sweep' / 'tables'}" in text
