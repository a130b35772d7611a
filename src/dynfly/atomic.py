"""Files written so that a crash or an interrupt never leaves one half written: the content goes to a temporary
sibling (``.NAME.XXXX.tmp``, in the same folder, so the rename stays on one file system), which then replaces the
file in one ``os.replace``. Readers see the old file or the new one, never a mix."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` fills a temporary sibling of ``path``, which then replaces ``path``; returns ``path``. The
    temporary file is removed when ``write`` fails (``path`` is then left as it was)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """``path`` holds ``text`` (UTF-8), written as :func:`atomic_write` does."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
