"""A directory cache of generated numpy arrays keyed by a hash of the generator config.

Layout: ``<root>/<prefix>-<hash16>/data.npz`` and ``manifest.json`` (config, its hash, counts, byte size and
sha256 of the data file). Both are written atomically (temporary file + rename), the manifest last, so a crash
leaves no manifest; a missing, stale (other hash or format) or mismatching (truncated, edited) cache is rebuilt,
never reused. Builds of the same key in parallel processes are serialised by a lock file where the OS has ``fcntl``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np

from dynfly.atomic import atomic_write, atomic_write_text

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
DATA_FILE = "data.npz"
MANIFEST_FILE = "manifest.json"


def config_hash(config: Mapping) -> str:
    """sha256 hex digest of the canonical JSON of ``config`` (sorted keys; tuples as lists)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


@contextlib.contextmanager
def _lock(path: Path) -> Iterator[None]:
    try:
        import fcntl
    except ImportError:  # no advisory locks on this OS: builds may repeat, never corrupt (atomic renames)
        yield
        return
    with open(path, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


class ArrayCache:
    """Arrays generated from ``config`` under ``root``; ``built`` tells whether the last access generated them."""

    def __init__(self, root: str | os.PathLike, config: Mapping, prefix: str = "world") -> None:
        self.config = json.loads(json.dumps(config, default=str))  # plain, canonical copy
        self.hash = config_hash(self.config)
        self.dir = Path(root) / f"{prefix}-{self.hash[:16]}"
        self.data_path, self.manifest_path = self.dir / DATA_FILE, self.dir / MANIFEST_FILE
        self.built = False

    def problem(self) -> str | None:
        """Why the cache cannot be used as it is on disk (None: it is complete and matches the config)."""
        if not self.manifest_path.exists():
            return "no manifest (never built, or the build did not finish)"
        try:
            manifest = json.loads(self.manifest_path.read_text())
        except (OSError, ValueError) as err:
            return f"unreadable manifest ({err})"
        if manifest.get("format") != FORMAT_VERSION or manifest.get("config_hash") != self.hash:
            return "stale manifest (another config or cache format)"
        if not self.data_path.exists():
            return f"{DATA_FILE} is missing"
        entry = manifest.get("files", {}).get(DATA_FILE, {})
        size = self.data_path.stat().st_size
        if size != entry.get("bytes"):
            return f"{DATA_FILE} has {size} bytes, the manifest says {entry.get('bytes')} (truncated or replaced)"
        if file_sha256(self.data_path) != entry.get("sha256"):
            return f"{DATA_FILE} checksum differs from the manifest"
        return None

    def load(self) -> dict[str, np.ndarray] | None:
        """The cached arrays, or None when :meth:`problem` finds one (logged) or the file does not parse."""
        why = self.problem()
        if why is None:
            try:
                with np.load(self.data_path, allow_pickle=False) as data:
                    return {k: data[k] for k in data.files}
            except (OSError, ValueError, EOFError) as err:
                why = f"{DATA_FILE} does not load ({err})"
        if self.dir.exists():
            log.warning("cache %s is not usable: %s; rebuilding", self.dir, why)
        return None

    def save(self, arrays: Mapping[str, np.ndarray], counts: Mapping | None = None) -> None:
        """Writes the arrays and then the manifest, each atomically."""
        self.dir.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileNotFoundError):
            self.manifest_path.unlink()  # invalid until the new manifest lands

        def write_npz(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)

        atomic_write(self.data_path, write_npz)
        manifest = {
            "format": FORMAT_VERSION,
            "config_hash": self.hash,
            "config": self.config,
            "counts": dict(counts or {}),
            "files": {
                DATA_FILE: {"bytes": self.data_path.stat().st_size, "sha256": file_sha256(self.data_path)}
            },
        }
        atomic_write_text(self.manifest_path, json.dumps(manifest, indent=2))

    def load_or_build(
        self, build: Callable[[], tuple[Mapping[str, np.ndarray], Mapping]]
    ) -> dict[str, np.ndarray]:
        """Cached arrays, or ``build()`` -> ``(arrays, counts)`` saved and returned."""
        self.built = False
        arrays = self.load()
        if arrays is not None:
            return arrays
        self.dir.parent.mkdir(parents=True, exist_ok=True)
        with _lock(self.dir.parent / f".{self.dir.name}.lock"):
            arrays = self.load()  # another process may have built it meanwhile
            if arrays is not None:
                return arrays
            built, counts = build()
            self.save(built, counts)
            self.built = True
            return dict(built)
