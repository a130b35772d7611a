"""The compiled kernels' disk cache is keyed by what a kernel calls: editing a compiled helper in another module
(or a constant read from it) recompiles its callers in the next process, where numba's own key kept a stale copy."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from dynfly.compiled import dependency_digest, njit_cached

HELPER = """
from dynfly.compiled import njit_cached

SCALE = {scale}


@njit_cached()
def helper(x):
    return x * SCALE{plus}
"""
CALLER = """
from dynfly.compiled import njit_cached
from helper_module import helper


@njit_cached()
def twice(x):
    return 2.0 * helper(x)
"""


def _run(folder: Path) -> tuple[float, int]:
    """``twice(1.0)`` and its disk-cache hits in a new process."""
    code = "import caller; print(caller.twice(1.0), sum(caller.twice.stats.cache_hits.values()))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])}
    env["NUMBA_CACHE_DIR"] = str(folder / "numba_cache")
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=folder, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    value, hits = done.stdout.split()
    return float(value), int(hits)


def test_a_callers_cache_follows_an_edited_helper_in_another_module(tmp_path: Path) -> None:
    (tmp_path / "caller.py").write_text(CALLER)
    helper = tmp_path / "helper_module.py"
    helper.write_text(HELPER.format(scale=1.0, plus=""))
    assert _run(tmp_path) == (2.0, 0)  # compiled and cached
    assert _run(tmp_path) == (2.0, 1)  # loaded from the cache
    helper.write_text(HELPER.format(scale=5.0, plus=""))  # a constant of the helper's module
    assert _run(tmp_path) == (10.0, 0)
    helper.write_text(HELPER.format(scale=5.0, plus=" + 1.0"))  # the helper's code
    assert _run(tmp_path) == (12.0, 0)


LIMIT = 3.0
TABLE = np.arange(4.0)


@njit_cached()
def _clipped(x):  # pragma: no cover - compiled
    return min(x, LIMIT) + TABLE[0]


def test_the_digest_reads_the_constants_and_arrays_a_kernel_names() -> None:
    global LIMIT
    before = dependency_digest(_clipped.py_func)
    assert dependency_digest(_clipped.py_func) == before
    LIMIT = 4.0
    try:
        assert dependency_digest(_clipped.py_func) != before
    finally:
        LIMIT = 3.0
    TABLE[0] = 1.0
    try:
        assert dependency_digest(_clipped.py_func) != before
    finally:
        TABLE[0] = 0.0
    assert dependency_digest(_clipped.py_func) == before


def test_the_renderers_kernels_are_keyed_by_the_ray_casters_source(monkeypatch) -> None:
    """The renderer's tile caster compiles the ray caster's slab test into itself (``raycast.slab_update``)."""
    import dynfly.compiled
    from dynfly.sim import raycast, render

    kernels = (render._cast_tiles, render._render_kernel)  # the second calls the first
    before = [dependency_digest(k.py_func) for k in kernels]
    digest_of = dynfly.compiled._file_digest
    edited = Path(raycast.__file__).name
    monkeypatch.setattr(
        dynfly.compiled,
        "_file_digest",
        lambda path: b"edited" if Path(path).name == edited else digest_of(path),
    )
    after = [dependency_digest(k.py_func) for k in kernels]
    assert after[0] != before[0] and after[1] != before[1]
