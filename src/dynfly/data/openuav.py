"""OpenUAV (TravelUAV) episodes on disk -> :class:`~dynfly.data.episode.Episode` records (``data=openuav``).

One folder per episode, ``<root>/<Map>/<uuid>/`` (``merged_data.json``, ``mark.json``, the optional
``object_description.json`` and the views' PNGs), read by :func:`~dynfly.data.openuav_episode.read_episode`, whose
module says what each file holds and how it is checked.

Split files (paths relative to ``root``) are lists of ``{"json": "<Map>/<uuid>/merged_data.json", "frame": N}`` with
``N`` the image-frame number; each entry is one sample. ``unseen_valset.json`` is split into ``unseen_map`` (episodes
of the maps in ``unseen_maps``) and ``unseen_object`` (the rest). Easy / hard follow ``Episode.difficulty``.
Validation (checkpoint selection) never reads a test split: with no ``val`` file, ``val_holdout`` of the training
file's episodes (by a stable hash of their paths) are the ``val`` split and are left out of ``train``.

Every record that cannot be read is reported (logged warning naming the file, the field and the reason) and kept in
:attr:`OpenUAVSource.skipped`; :meth:`OpenUAVSource.summary` counts what was read and skipped per split.
``strict=True`` raises :class:`OpenUAVFormatError` at the first bad record instead.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dynfly.checks import flag
from dynfly.data.episode import Episode, EpisodeDataset
from dynfly.data.openuav_episode import (
    OpenUAVFormatError,
    SkippedRecord,
    json_field,
    read_episode,
    read_json,
)
from dynfly.data.source import check_split, held_out, keep_fraction
from dynfly.errors import ConfigError, MissingFileError

__all__ = [
    "DEFAULT_SPLIT_FILES",
    "DEFAULT_UNSEEN_MAPS",
    "OpenUAVFormatError",
    "OpenUAVSource",
    "SkippedRecord",
]

log = logging.getLogger(__name__)

#: split-file keys: ``unseen`` feeds both ``unseen_map`` and ``unseen_object``; ``val`` None: held out of ``train``.
DEFAULT_SPLIT_FILES: dict[str, str | None] = {
    "train": "trainset.json",
    "val": None,
    "test_seen": "seen_valset.json",
    "unseen": "unseen_valset.json",
}
DEFAULT_UNSEEN_MAPS: tuple[str, ...] = ("Carla_Town03", "ModularPark")


def _view_size(view_size: Any) -> tuple[int, int]:
    """``data.source.view_size`` (an int, or ``[h, w]``) as ``(h, w)``, each an integer >= 1."""
    size = (view_size, view_size) if not isinstance(view_size, list | tuple) else tuple(view_size)
    if len(size) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in size):
        raise ConfigError(f"data.source.view_size={view_size!r}: expected an integer >= 1 or [h, w] of them")
    return size  # type: ignore[return-value]


class OpenUAVSource:
    """The OpenUAV / TravelUAV dataset as a :class:`~dynfly.data.source.DataSource`.

    root: the dataset folder holding ``<Map>/<uuid>/`` and the split files. split_files: split key -> file
    (``train``, ``val``, ``test_seen``, ``unseen``; ``null`` leaves a split empty, but for ``val``). val_holdout: with
    ``split_files.val`` null, the fraction of the training file's episodes held out as ``val``. view_size:
    ``(h, w)`` (or an int) the depth views are resized to. Episodes are read lazily, once, when a split first needs them.
    ``world()`` is None: closed-loop evaluation needs the AirSim simulator.
    """

    name = "openuav"

    def __init__(
        self,
        root: str | Path,
        split_files: dict[str, str | None] | None = None,
        strict: bool = False,
        load_depth: bool = True,
        load_rgb: bool = False,
        unseen_maps: list[str] | tuple[str, ...] = DEFAULT_UNSEEN_MAPS,
        view_size: int | list[int] | tuple[int, int] = 16,
        val_holdout: float = 0.05,
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise MissingFileError(f"data.source.root={str(root)!r}: no such directory")
        files = dict(DEFAULT_SPLIT_FILES)
        if split_files is not None and not isinstance(split_files, Mapping):
            raise ConfigError(
                f"data.source.split_files={split_files!r}: expected a mapping of split to file, e.g. "
                "{train: trainset.json}"
            )
        for key, value in dict(split_files or {}).items():
            if key not in DEFAULT_SPLIT_FILES:
                raise ConfigError(
                    f"data.source.split_files: unknown key {key!r}; known: {', '.join(DEFAULT_SPLIT_FILES)}"
                )
            files[key] = value
        self.split_files = files
        if isinstance(val_holdout, bool) or not isinstance(val_holdout, int | float):
            raise ConfigError(f"data.source.val_holdout={val_holdout!r}: expected a number in [0, 1)")
        held_out([], val_holdout)  # validates it early
        self.val_holdout = float(val_holdout)
        self.strict = flag("data.source.strict", strict)
        self.load_depth = flag("data.source.load_depth", load_depth)
        self.load_rgb = flag("data.source.load_rgb", load_rgb)
        if isinstance(unseen_maps, str) or not all(isinstance(m, str) for m in unseen_maps):
            raise ConfigError(
                f"data.source.unseen_maps={unseen_maps!r}: expected a list of map names, e.g. [Carla_Town03]"
            )
        self.unseen_maps = tuple(unseen_maps)
        self.view_size = _view_size(view_size)
        self.skipped: list[SkippedRecord] = []
        self._entries: dict[str, list[tuple[str, int]]] = {}
        self._episodes: dict[str, Episode | None] = {}
        self._splits: dict[str, tuple[list[Episode], list[tuple[int, int]]]] = {}
        self._counts: dict[str, dict[str, int]] = {}
        # per split key: the entries of its split file that could not be read
        self._malformed: dict[str, int] = {}

    # ------------------------------------------------------------------------------------------ reporting
    def _skip(self, exc: OpenUAVFormatError) -> None:
        if self.strict:
            raise exc
        self.skipped.append(SkippedRecord(exc.file, exc.field, exc.reason))
        log.warning("openuav: skipped %s (field %r): %s", exc.file, exc.field, exc.reason)

    def summary(self) -> dict[str, dict[str, int]]:
        """Per split read so far: ``episodes`` and ``samples`` read, ``skipped_entries`` (split-file entries left
        out: malformed ones, those of skipped episodes and out-of-range frames; a malformed entry of the unseen file,
        which names no map, counts in both unseen splits) and ``skipped_episodes``."""
        return {k: dict(v) for k, v in self._counts.items()}

    # ------------------------------------------------------------------------------------------ split files
    def _split_file(self, key: str) -> str | None:
        """The file the split key's entries come from (the training file for a held-out ``val``)."""
        return self.split_files["train"] if self._holding_out() and key == "val" else self.split_files[key]

    def _holding_out(self) -> bool:
        return self.split_files["val"] is None and self.val_holdout > 0

    def _split_entries(self, key: str) -> list[tuple[str, int]]:
        """``(episode path, image frame)`` entries of a split key, the held-out ``val`` taken from ``train``."""
        if key not in ("train", "val") or not self._holding_out():
            return self._file_entries(key)
        entries = self._file_entries("train")
        held = held_out(list(dict.fromkeys(rel for rel, _ in entries)), self.val_holdout)
        return [(rel, frame) for rel, frame in entries if (rel in held) == (key == "val")]

    def _file_entries(self, key: str) -> list[tuple[str, int]]:
        if key in self._entries:
            return self._entries[key]
        name = self.split_files.get(key)
        entries: list[tuple[str, int]] = []
        if name is not None:
            path = Path(name) if Path(name).is_absolute() else self.root / name
            data = read_json(path, f"split_files.{key}")
            if not isinstance(data, list):
                raise OpenUAVFormatError(
                    path, f"split_files.{key}", f"expected a list, got {type(data).__name__}"
                )
            for i, item in enumerate(data):
                try:
                    rel = json_field(item, "json", path, f"[{i}]")
                    frame = json_field(item, "frame", path, f"[{i}]")
                    if not isinstance(rel, str):
                        raise OpenUAVFormatError(path, f"[{i}].json", f"expected a path string, got {rel!r}")
                    if isinstance(frame, bool) or not isinstance(frame, int) or frame < 0:
                        raise OpenUAVFormatError(path, f"[{i}].frame", f"expected an int >= 0, got {frame!r}")
                    entries.append((rel, frame))
                except OpenUAVFormatError as exc:
                    self._skip(exc)
                    self._malformed[key] = self._malformed.get(key, 0) + 1
        self._entries[key] = entries
        return entries

    # ------------------------------------------------------------------------------------------ episodes
    def _episode(self, rel: str) -> Episode | None:
        if rel not in self._episodes:
            try:
                self._episodes[rel] = read_episode(
                    self.root / rel, self.load_depth, self.load_rgb, self.view_size
                )
            except OpenUAVFormatError as exc:
                self._skip(exc)
                self._episodes[rel] = None
        return self._episodes[rel]

    # ------------------------------------------------------------------------------------------ the protocol
    def _split(self, split: str) -> tuple[list[Episode], list[tuple[int, int]]]:
        check_split(split)
        if split in self._splits:
            return self._splits[split]
        key = "unseen" if split in ("unseen_map", "unseen_object") else split
        episodes: list[Episode] = []
        position: dict[str, int] = {}
        frames: list[tuple[int, int]] = []
        entries = self._split_entries(key)
        skipped_entries = self._malformed.get(key, 0)
        if key == "val" and self._holding_out() and not entries:
            n = len({rel for rel, _ in self._file_entries("train")})
            unreadable = self._malformed.get("train", 0)
            if n == 0 and unreadable:
                raise ConfigError(
                    f"data.source.val_holdout={self.val_holdout}: nothing to hold out, none of the {unreadable} "
                    "training entries could be read (each is named in the warnings above)"
                )
            raise ConfigError(
                f"data.source.val_holdout={self.val_holdout} holds out none of the {n} training episodes "
                f"(round({self.val_holdout} x {n}) = 0, and one is always kept for training): raise it, or name "
                "a validation file in data.source.split_files.val"
            )
        if key == "unseen":  # by the map folder the entry names, so an unreadable episode counts in its split
            entries = [
                (r, f) for r, f in entries if (_map_of(r) in self.unseen_maps) == (split == "unseen_map")
            ]
        for rel, frame in entries:
            ep = self._episode(rel)
            if ep is None:
                skipped_entries += 1
                continue
            if frame >= ep.n_frames:
                self._skip(
                    OpenUAVFormatError(
                        self.root / str(self._split_file(key)),
                        f"frame of {rel}",
                        f"frame {frame} out of range: the episode has {ep.n_frames} image frames",
                    )
                )
                skipped_entries += 1
                continue
            if rel not in position:
                position[rel] = len(episodes)
                episodes.append(ep)
            frames.append((position[rel], frame))
        skipped_eps = len({rel for rel, _ in entries if self._episodes.get(rel, 0) is None})
        self._counts[split] = {
            "episodes": len(episodes),
            "samples": len(frames),
            "skipped_entries": skipped_entries,
            "skipped_episodes": skipped_eps,
        }
        log.info(
            "openuav: split %s: read %d episodes (%d samples); skipped %d episodes, %d entries",
            split,
            len(episodes),
            len(frames),
            skipped_eps,
            skipped_entries,
        )
        self._splits[split] = (episodes, frames)
        return episodes, frames

    def episodes(self, split: str) -> list[Episode]:
        return list(self._split(split)[0])

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> EpisodeDataset:
        episodes, frames = self._split(split)
        if not math.isclose(fraction, 1.0):
            kept = keep_fraction([e.episode_id for e in episodes], fraction)
            keep_idx = [i for i, e in enumerate(episodes) if e.episode_id in kept]
            remap = {old: new for new, old in enumerate(keep_idx)}
            episodes = [episodes[i] for i in keep_idx]
            frames = [(remap[e], f) for e, f in frames if e in remap]
        return EpisodeDataset(episodes, horizon=horizon, history=history, frames=frames)

    def world(self) -> None:
        return None


def _map_of(rel: str) -> str:
    """``"<Map>/<uuid>/merged_data.json"`` -> ``"<Map>"`` (the episode's ``map_name``)."""
    return Path(rel).parent.parent.name
