"""Which cached library :func:`build.load` takes: a build per source-and-headers text and per flag set, and the
cache directory's order of precedence."""

from __future__ import annotations

import shutil
import types
from pathlib import Path

import pytest

from dynfly.native import build

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")
TINY_C = b'#include "tiny.h"\nint dynfly_tiny_value(void) { return TINY_VALUE; }\n'
HEADER = b"#ifndef TINY_VALUE\n#define TINY_VALUE %d\n#endif\n"


@pytest.fixture
def package(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """A stand-in for the ``dynfly.native`` package holding one tiny source and its header, built into an empty
    cache directory; no remembered libraries or reasons (restored afterwards)."""
    sources, cache = tmp_path / "package", tmp_path / "cache"
    sources.mkdir()
    (sources / "tiny.c").write_bytes(TINY_C)
    (sources / "tiny.h").write_bytes(HEADER % 1)
    monkeypatch.setenv("DYNFLY_CACHE_DIR", str(cache))
    monkeypatch.delenv("DYNFLY_NATIVE", raising=False)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(build, "resources", types.SimpleNamespace(files=lambda name: sources))
    build.load.cache_clear()
    yield sources
    build.load.cache_clear()
    build._reasons.clear()


@needs_cc
def test_editing_a_header_builds_a_new_library(package: Path) -> None:
    """The cache key covers the headers the source includes: after a header changes, load compiles afresh
    instead of loading the stale library (which would return the old value)."""
    assert build.load("tiny.c", (), ("-O0",)).dynfly_tiny_value() == 1
    (package / "tiny.h").write_bytes(HEADER % 2)
    build.load.cache_clear()
    assert build.load("tiny.c", (), ("-O0",)).dynfly_tiny_value() == 2
    assert len(list(build.cache_dir().glob("tiny-*.so"))) == 2


@needs_cc
def test_each_flag_set_has_its_own_library(package: Path) -> None:
    """Builds of one source with other flags (small_rows' AMX and float32-only builds) are cached apart: a flag
    that changes the code gives another library, not the one built first."""
    assert build.load("tiny.c", (), ("-O0",)).dynfly_tiny_value() == 1
    assert build.load("tiny.c", (), ("-O0", "-DTINY_VALUE=3")).dynfly_tiny_value() == 3
    assert len(list(build.cache_dir().glob("tiny-*.so"))) == 2
    build.load.cache_clear()
    assert build.load("tiny.c", (), ("-O0",)).dynfly_tiny_value() == 1


def test_the_cache_directory_prefers_dynfly_then_xdg_then_home(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """``$DYNFLY_CACHE_DIR``, else ``$XDG_CACHE_HOME/dynfly``, else ``~/.cache/dynfly``; empty values count as
    unset."""
    monkeypatch.setenv("DYNFLY_CACHE_DIR", str(tmp_path / "own"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.cache_dir() == tmp_path / "own"
    monkeypatch.setenv("DYNFLY_CACHE_DIR", "")
    assert build.cache_dir() == tmp_path / "xdg" / "dynfly"
    monkeypatch.delenv("DYNFLY_CACHE_DIR")
    assert build.cache_dir() == tmp_path / "xdg" / "dynfly"
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "dynfly"
