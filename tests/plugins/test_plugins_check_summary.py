"""``python -m dynfly.plugins --check`` ends with a line saying what it checked when it finds no problem."""

from __future__ import annotations

from pathlib import Path

import pytest
from plugin_fixtures import GOOD_HEAD, head_yaml, unique, write_plugin

from dynfly.plugins.__main__ import main


def test_a_clean_check_says_every_plugin_imported_with_counts(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "400")
    first, second = unique("first"), unique("second")
    write_plugin(
        Path.cwd() / "plugins", "one", first, GOOD_HEAD, {"head/one.yaml": head_yaml(f"{first}.ToyHead")}
    )
    write_plugin(
        Path.cwd() / "plugins",
        "two",
        second,
        GOOD_HEAD,
        {"head/two.yaml": head_yaml(f"{second}.ToyHead"), "head/three.yaml": head_yaml(f"{second}.ToyHead")},
    )
    assert main(["--check"]) == 0
    out = capsys.readouterr().out
    assert "problem:" not in out
    last = out.strip().splitlines()[-1]
    assert last.startswith("check passed: every plugin imported (2 plugins; 3 plugin options")
    assert "no option collides" in last and "options listed)" in last
    assert main([]) == 0  # without --check nothing is claimed
    assert "check passed" not in capsys.readouterr().out


def test_a_failing_check_prints_no_success_line(capsys: pytest.CaptureFixture) -> None:
    name = unique("broken")
    write_plugin(
        Path.cwd() / "plugins", "broken", name, GOOD_HEAD, {"head/b.yaml": head_yaml(f"{name}.Nope")}
    )
    assert main(["--check"]) == 1
    out = capsys.readouterr().out
    assert "problem:" in out and "check passed" not in out
