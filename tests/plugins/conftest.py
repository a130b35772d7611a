"""Isolation for the plugin tests: each test gets its own cwd, sys.path, DYNFLY_PLUGIN_PATH and Hydra state."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hydra.core.global_hydra import GlobalHydra

from dynfly.plugins import search_path


@pytest.fixture(autouse=True)
def isolated_plugins(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delenv("DYNFLY_PLUGIN_PATH", raising=False)
    monkeypatch.setattr(search_path, "_reported", set())
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    GlobalHydra.instance().clear()
    yield
    GlobalHydra.instance().clear()
    for name, module in list(sys.modules.items()):
        file = getattr(module, "__file__", None) or ""
        if file.startswith(str(tmp_path)):
            del sys.modules[name]
