"""Compile a native kernel's C source on first use and load it with ``ctypes``.

The shared library is built once per (source and the package's ``.h`` headers it may include, flags, compiler)
into the cache directory (``$DYNFLY_CACHE_DIR``,
else ``$XDG_CACHE_HOME/dynfly``, else ``~/.cache/dynfly``), written under a temporary name and renamed into place,
so concurrent processes never load a half-written file. Where the CPU lacks the instruction sets a source needs,
no C compiler is found (``$CC``, else ``cc``), compiling fails, or ``DYNFLY_NATIVE=0``, :func:`load` returns
``None`` with the reason in :func:`unavailable_reason` and callers keep PyTorch's kernels.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

log = logging.getLogger(__name__)

#: seconds a compile may take before it counts as failed
COMPILE_TIMEOUT_S = 120
_reasons: dict[str, str] = {}


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (empty where the file does not exist)."""
    path = Path("/proc/cpuinfo")
    if not path.exists():
        return frozenset()
    for line in path.read_text().splitlines():
        if line.startswith(("flags", "Features")):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    if os.environ.get("DYNFLY_CACHE_DIR"):
        return Path(os.environ["DYNFLY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "dynfly"


def unavailable_reason(source: str) -> str | None:
    """Why :func:`load` returned ``None`` for ``source`` (``None`` if it loaded or was not asked for)."""
    return _reasons.get(source)


@functools.cache
def load(source: str, cpu_needs: tuple[str, ...], flags: tuple[str, ...]) -> ctypes.CDLL | None:
    """The library built from ``dynfly/native/<source>`` with ``cc -O3 -shared -fPIC <flags>``, or ``None`` (see the
    module docstring). ``cpu_needs``: ``/proc/cpuinfo`` flags the CPU must have."""
    if os.environ.get("DYNFLY_NATIVE", "1") == "0":
        return _unavailable(source, "disabled by DYNFLY_NATIVE=0")
    missing = [flag for flag in cpu_needs if flag not in cpu_flags()]
    if missing:
        return _unavailable(source, f"the CPU lacks {', '.join(missing)}")
    compiler = shutil.which(os.environ.get("CC", "cc"))
    if compiler is None:
        return _unavailable(source, f"no C compiler ({os.environ.get('CC', 'cc')!r} not on PATH)")
    package = resources.files("dynfly.native")
    code = package.joinpath(source).read_bytes()
    headers = {p.name: p.read_bytes() for p in package.iterdir() if p.name.endswith(".h")}
    command = [compiler, "-O3", "-shared", "-fPIC", *flags]
    target = cache_dir() / f"{Path(source).stem}-{build_key(code, headers, command)}.so"
    if not target.exists():
        try:
            _compile(code, headers, command, target)
        except (OSError, subprocess.SubprocessError) as err:
            return _unavailable(source, f"compiling {source} failed: {err}")
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as err:
        return _unavailable(source, f"loading {target} failed: {err}")
    _reasons.pop(source, None)
    return lib


def build_key(code: bytes, headers: dict[str, bytes], command: list[str]) -> str:
    """16 hex digits naming a build: the source, every header beside it (name and text) and the command."""
    digest = hashlib.sha256(code)
    for name in sorted(headers):
        digest.update(b"\0" + name.encode() + b"\0" + headers[name])
    digest.update("\0".join(command).encode())
    return digest.hexdigest()[:16]


def _compile(code: bytes, headers: dict[str, bytes], command: list[str], target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as scratch:
        src, out = Path(scratch) / "kernel.c", Path(scratch) / target.name
        src.write_bytes(code)
        for name, text in headers.items():  # beside the source, where its #include "name" finds them
            (Path(scratch) / name).write_bytes(text)
        done = subprocess.run(
            [*command, str(src), "-o", str(out)], capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S
        )
        if done.returncode != 0:
            raise subprocess.SubprocessError(f"{' '.join(command)}: {done.stderr.strip()[-2000:]}")
        os.replace(out, target)


def _unavailable(source: str, reason: str) -> None:
    if _reasons.get(source) != reason:  # a fallback build that fails the same way says nothing new
        log.info("native %s not used: %s", source, reason)
    _reasons[source] = reason
    return None
