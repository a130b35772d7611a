"""Plugin discovery: the roots, folder and package plugins, installed entry points, and the import path."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from plugin_fixtures import GOOD_HEAD, head_yaml, unique, write_installed_plugin, write_plugin

from dynfly.plugins import (
    SOURCE_ENV,
    SOURCE_FOLDER,
    SOURCE_PACKAGE,
    activate,
    discover,
    plugin_roots,
)
from dynfly.plugins.catalog import catalog, discovery_problems
from dynfly.plugins.discovery import locate_module


def test_roots_are_cwd_plugins_then_every_env_entry(tmp_path: Path) -> None:
    cwd = tmp_path / "repo"
    (cwd / "plugins").mkdir(parents=True)
    env = {"DYNFLY_PLUGIN_PATH": os.pathsep.join([str(tmp_path / "a"), "", "rel/b"])}
    assert plugin_roots(cwd, env) == [
        (cwd / "plugins", SOURCE_FOLDER),
        (tmp_path / "a", SOURCE_ENV),
        (cwd / "rel" / "b", SOURCE_ENV),
    ]
    assert plugin_roots(tmp_path / "elsewhere", {}) == []


def test_module_and_package_plugins_get_the_right_import_root(tmp_path: Path) -> None:
    root = tmp_path / "root"
    write_plugin(root, "flat", "flat_mod", GOOD_HEAD, {"head/flat.yaml": head_yaml("flat_mod.ToyHead")})
    write_plugin(root, "pkgplug", "", GOOD_HEAD, {"head/p.yaml": head_yaml("pkgplug.ToyHead")}, package=True)
    (root / "noconf").mkdir()
    (root / "noconf" / "x.py").write_text("")
    (root / ".hidden").mkdir()
    (root / "README.md").write_text("not a plugin")
    found = discover(tmp_path, {"DYNFLY_PLUGIN_PATH": str(root)})
    by_name = {p.name: p for p in found.plugins}
    assert sorted(by_name) == ["flat", "noconf", "pkgplug"]
    assert by_name["flat"].import_root == root / "flat" and by_name["flat"].modules == ("flat_mod",)
    assert by_name["pkgplug"].import_root == root and by_name["pkgplug"].modules == ("pkgplug",)
    assert by_name["flat"].source == SOURCE_ENV and by_name["flat"].conf_dir == root / "flat" / "conf"
    assert "no conf/ folder" in by_name["noconf"].problem and not by_name["noconf"].usable
    assert [p.name for p in found.usable] == ["flat", "pkgplug"]


def test_a_folder_reached_twice_counts_once_and_missing_roots_are_reported(tmp_path: Path) -> None:
    cwd = tmp_path / "repo"
    write_plugin(
        cwd / "plugins", "one", "one_mod", GOOD_HEAD, {"head/one.yaml": head_yaml("one_mod.ToyHead")}
    )
    missing = tmp_path / "missing"
    env = {"DYNFLY_PLUGIN_PATH": os.pathsep.join([str(cwd / "plugins"), str(missing)])}
    found = discover(cwd, env)
    assert [(p.name, p.source) for p in found.plugins] == [("one", SOURCE_FOLDER)]
    assert found.problems == [f"DYNFLY_PLUGIN_PATH entry {str(missing)!r} is not a folder"]


def test_installed_entry_point_plugin_is_found_without_importing_it(tmp_path: Path) -> None:
    site = tmp_path / "site"
    package = unique("ep_pkg")
    pkg = write_installed_plugin(site, "dynfly-ep-toy", "ep_toy", package, "ep_head")
    broken_info = site / "dynfly_ep_broken-0.1.dist-info"
    broken_info.mkdir()
    (broken_info / "METADATA").write_text("Metadata-Version: 2.1\nName: dynfly-ep-broken\nVersion: 0.1\n")
    (broken_info / "entry_points.txt").write_text("[dynfly.plugins]\nep_broken = no_such_package_xyz\n")
    sys.path.insert(0, str(site))
    found = discover(tmp_path, {})
    by_name = {p.name: p for p in found.plugins}
    assert by_name["ep_toy"].source == SOURCE_PACKAGE
    assert by_name["ep_toy"].folder == pkg and by_name["ep_toy"].conf_dir == pkg / "conf"
    assert by_name["ep_toy"].import_root is None and by_name["ep_toy"].usable
    assert package not in sys.modules
    assert "module 'no_such_package_xyz' not found" in by_name["ep_broken"].problem
    assert "distribution 'dynfly-ep-broken'" in by_name["ep_broken"].problem


def test_locate_module_finds_files_without_importing(tmp_path: Path) -> None:
    top = unique("loc")
    (tmp_path / top / "sub").mkdir(parents=True)
    (tmp_path / top / "__init__.py").write_text("raise RuntimeError('must not be imported')")
    (tmp_path / top / "leaf.py").write_text("")
    (tmp_path / top / "sub" / "__init__.py").write_text("")
    (tmp_path / top / "ns").mkdir()
    sys.path.insert(0, str(tmp_path))
    assert locate_module(top) == tmp_path / top / "__init__.py"
    assert locate_module(f"{top}.leaf") == tmp_path / top / "leaf.py"
    assert locate_module(f"{top}.sub") == tmp_path / top / "sub" / "__init__.py"
    assert locate_module(f"{top}.ns") == tmp_path / top / "ns"
    assert locate_module(f"{top}.missing") is None
    assert locate_module("no_such_module_xyz") is None
    assert top not in sys.modules


def test_activate_appends_each_import_root_once(tmp_path: Path) -> None:
    root = tmp_path / "root"
    module = unique("act")
    write_plugin(root, "act", module, GOOD_HEAD, {"head/act.yaml": head_yaml(f"{module}.ToyHead")})
    plugins = discover(tmp_path, {"DYNFLY_PLUGIN_PATH": str(root)}).usable
    before = list(sys.path)
    assert activate(plugins) == [os.path.realpath(root / "act")]
    assert activate(plugins) == []
    assert sys.path == [*before, os.path.realpath(root / "act")]
    assert __import__(module).ToyHead.__name__ == "ToyHead"


@pytest.mark.parametrize("name", [".git", "_private", "__pycache__"])
def test_hidden_and_private_folders_are_not_plugins(tmp_path: Path, name: str) -> None:
    (tmp_path / "root" / name / "conf").mkdir(parents=True)
    assert discover(tmp_path, {"DYNFLY_PLUGIN_PATH": str(tmp_path / "root")}).plugins == []


@pytest.mark.parametrize("spelling", ["dotdot", "symlink"])
def test_a_root_reached_through_dotdot_or_a_symlink_counts_once(tmp_path: Path, spelling: str) -> None:
    """The seen-set key was ``plugin.folder``, not its resolved path: ``plugins`` and ``x/../plugins`` (or a
    link to it) on DYNFLY_PLUGIN_PATH gave the same plugin twice, and a clash of its module and options with
    itself."""
    cwd = tmp_path / "repo"
    module = unique("twice")
    write_plugin(cwd / "plugins", "one", module, GOOD_HEAD, {"head/one.yaml": head_yaml(f"{module}.ToyHead")})
    if spelling == "dotdot":
        (cwd / "x").mkdir()
        again = cwd / "x" / ".." / "plugins"
    else:
        again = tmp_path / "link"
        again.symlink_to(cwd / "plugins", target_is_directory=True)
    found = discover(cwd, {"DYNFLY_PLUGIN_PATH": str(again)})
    assert [(p.name, p.source, p.folder) for p in found.plugins] == [
        ("one", SOURCE_FOLDER, cwd / "plugins" / "one")
    ]
    assert discovery_problems(found, catalog(found)) == []
