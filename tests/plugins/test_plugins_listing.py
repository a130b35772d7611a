"""``python -m dynfly.plugins``: every option with its source, collisions flagged, ``--check`` imports targets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from plugin_fixtures import GOOD_HEAD, head_yaml, unique, write_installed_plugin, write_plugin

from dynfly.plugins import SOURCE_BUILTIN, SOURCE_ENV, SOURCE_FOLDER, SOURCE_PACKAGE, builtin_conf_dir
from dynfly.plugins.__main__ import main
from dynfly.plugins.catalog import collisions, rows

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def three_sources(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """A plugins folder in cwd (head `local`), an env-path plugin (head `envhead` and a head named like the
    built-in `mlp`), and an installed package (head `pkghead`). Returns option -> module."""
    local, env, pkg = unique("local"), unique("envmod"), unique("pkgmod")
    write_plugin(
        Path.cwd() / "plugins",
        "local_plugin",
        local,
        GOOD_HEAD,
        {"head/local.yaml": head_yaml(f"{local}.ToyHead")},
    )
    write_plugin(
        tmp_path / "root",
        "env_plugin",
        env,
        GOOD_HEAD,
        {
            "head/envhead.yaml": head_yaml(f"{env}.ToyHead"),
            "head/mlp.yaml": head_yaml(f"{env}.Missing"),
            "front_end/envfront.yaml": "_target_: x.Y\n",
            "experiment/env_exp.yaml": "# @package _global_\n",
        },
    )
    write_installed_plugin(tmp_path / "site", "dynfly-pkg-toy", "pkg_plugin", pkg, "pkghead")
    sys.path.insert(0, str(tmp_path / "site"))
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    return {"local": local, "envhead": env, "pkghead": pkg}


def test_rows_show_every_source_and_flag_the_collision(three_sources: dict[str, str]) -> None:
    listing = {(r.option.group, r.option.name, r.option.source): r for r in rows()}
    builtin_heads = sorted(p.stem for p in (builtin_conf_dir() / "head").glob("*.yaml"))
    assert "mlp" in builtin_heads
    for name in builtin_heads:
        assert ("head", name, SOURCE_BUILTIN) in listing
    local = listing[("head", "local", SOURCE_FOLDER)]
    assert local.option.plugin.name == "local_plugin" and local.target == f"{three_sources['local']}.ToyHead"
    assert listing[("head", "envhead", SOURCE_ENV)].option.plugin.name == "env_plugin"
    assert listing[("front_end", "envfront", SOURCE_ENV)].target == "x.Y"
    assert listing[("head", "pkghead", SOURCE_PACKAGE)].option.plugin.name == "pkg_plugin"
    assert listing[("head", "mlp", SOURCE_ENV)].note == "COLLIDES with built-in"
    assert listing[("head", "mlp", SOURCE_BUILTIN)].note == "COLLIDES with plugin 'env_plugin'"
    assert listing[("head", "local", SOURCE_FOLDER)].note == ""
    assert not any(group == "experiment" for group, _, _ in listing)
    assert ("experiment", "env_exp", SOURCE_ENV) in {
        (r.option.group, r.option.name, r.option.source) for r in rows(groups=None)
    }
    assert list(collisions([r.option for r in rows()])) == [("head", "mlp")]


def test_cli_prints_the_table_and_check_fails_on_problems(
    three_sources: dict[str, str], capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "400")
    assert main([]) == 0
    out = capsys.readouterr().out
    for text in (
        "local_plugin",
        "env_plugin",
        "pkg_plugin",
        SOURCE_FOLDER,
        SOURCE_ENV,
        SOURCE_PACKAGE,
        SOURCE_BUILTIN,
        "COLLIDES with built-in",
        "head option 'mlp' is provided 2 times",
    ):
        assert text in out, text
    assert "env_exp" not in out
    assert main(["--all"]) == 0
    assert "env_exp" in capsys.readouterr().out
    assert main(["--check"]) == 1
    out = capsys.readouterr().out
    assert f"_target_ '{three_sources['envhead']}.Missing' cannot be resolved" in out
    assert "no module 'x' on the import path" in out
    assert f"{three_sources['local']}.ToyHead" not in out.split("problem:", 1)[1]


def test_module_prints_the_repository_plugins() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "dynfly.plugins", "--check"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={"COLUMNS": "400", "PATH": "/usr/bin:/bin"},
    )
    assert done.returncode == 0, done.stdout + done.stderr
    lines = {tuple(cell.strip() for cell in line.split("│")[1:6]) for line in done.stdout.splitlines()}
    assert ("head", "bezier", SOURCE_FOLDER, "bezier_head", "bezier_head.BezierHead") in lines
    assert ("head", "mlp", SOURCE_BUILTIN, "", "dynfly.heads.MLPHead") in lines
    assert "problem:" not in done.stdout
