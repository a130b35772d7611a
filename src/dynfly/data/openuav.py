"""OpenUAV (TravelUAV) episodes on disk -> :class:`~dynfly.data.episode.Episode` records (``data=openuav``).

Layout read (one folder per episode, ``<root>/<Map>/<uuid>/``):

- ``merged_data.json``: ``trajectory_raw_detailed`` (every log frame: ``position [x, y, z]`` world NED metres,
  ``orientation [qx, qy, qz, qw]``) is the reference path; ``index`` lists the log frames that have images (one
  image frame every ~5 log frames); ``length`` (optional) must equal ``len(index)``; ``conversations[0].value`` is
  the instruction (a leading ``<image>`` tag is dropped). The samples' ``ODOMETRY`` (the pose relative to the first
  image frame, in its body frame, as in the file's ``trajectory`` rows) is computed from ``trajectory_raw_detailed``
  at the ``index`` frames, and ``INSTRUCTION_NUMBERS`` are parsed from the instruction (e.g. the yaw angle to the
  trajectory end), both by :func:`~dynfly.data.episode.make_sample`.
- ``mark.json``: ``target.position [x, y, z]`` (the target object, world) and ``object_name``.
- ``object_description.json`` (optional): a list of caption strings (kept in ``Episode.extras["descriptions"]``).
- ``<view>camera_depth/NNNNNN.png`` (``view`` in front, rear, left, right, down): uint8 depth, metres = value / 2.55,
  named by the log-frame index (or, failing that, by the image-frame number); resized to ``view_size`` by area
  averaging. RGB (``<view>camera/NNNNNN.png``) only with ``load_rgb`` (kept in ``Episode.extras["rgb"]``
  ``[F, V, h, w, 3]`` uint8; the sample schema has no RGB key).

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

import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from dynfly.checks import flag
from dynfly.data import schema
from dynfly.data.episode import Episode, EpisodeDataset
from dynfly.data.source import check_split, held_out, keep_fraction
from dynfly.errors import ConfigError, DataError, MissingFileError

log = logging.getLogger(__name__)

#: split-file keys: ``unseen`` feeds both ``unseen_map`` and ``unseen_object``; ``val`` None: held out of ``train``.
DEFAULT_SPLIT_FILES: dict[str, str | None] = {
    "train": "trainset.json",
    "val": None,
    "test_seen": "seen_valset.json",
    "unseen": "unseen_valset.json",
}
DEFAULT_UNSEEN_MAPS: tuple[str, ...] = ("Carla_Town03", "ModularPark")
VIEW_FOLDERS: dict[str, str] = {v: f"{v}camera" for v in schema.VIEWS}
#: the largest world coordinate accepted, metres: the benchmark's maps span kilometres, and a value past float32's
#: range (~3.4e38) would become inf only later, in a training batch
POSITION_BOUND_M = 1e6


class OpenUAVFormatError(DataError):
    """A record of the OpenUAV tree that cannot be read: names the file, the field and the offending value."""

    def __init__(self, file: str | Path, field: str, reason: str) -> None:
        self.file, self.field, self.reason = str(file), field, reason
        super().__init__(f"{self.file}: field {field!r}: {reason}")


@dataclass(frozen=True)
class SkippedRecord:
    """One record left out: the file, the field and why."""

    file: str
    field: str
    reason: str


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_png(path: Path) -> np.ndarray:
    """An 8-bit PNG as ``uint8`` ``[H, W]`` (grey) or ``[H, W, C]``; another bit depth is a ``ValueError`` (a
    16-bit depth image read as 8-bit would be silently divided by 257)."""
    from matplotlib import image

    with open(path, "rb") as fh:
        head = fh.read(25)
    if len(head) == 25 and head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR" and head[24] != 8:
        raise ValueError(f"a {head[24]}-bit png; the benchmark's images are 8-bit")
    arr = image.imread(path, format="png")
    if arr.dtype != np.uint8:  # matplotlib returns 8-bit PNGs as float in [0, 1]
        arr = np.round(np.asarray(arr, dtype=np.float64) * 255.0).astype(np.uint8)
    return arr


def view_files(folder: Path, image_index: np.ndarray, view: str) -> list[Path]:
    """The PNG of each image frame in ``view``'s ``folder``, named either by log index (``000005.png`` for the
    frame at log index 5) or by image-frame number (``000001.png``), one scheme for the whole folder: the log
    index where every such file is there, else the frame number where every such file is; a per-file choice would
    give a frame another frame's image (frame 1 at log 5 reading frame 5's ``000005.png``)."""
    for names in ([int(i) for i in image_index], range(len(image_index))):
        paths = [folder / f"{n:06d}.png" for n in names]
        if all(p.is_file() for p in paths):
            return paths
    by_log = [folder / f"{int(i):06d}.png" for i in image_index]
    f = next(f for f, p in enumerate(by_log) if not p.is_file())
    raise OpenUAVFormatError(
        by_log[f],
        f"{view} image of frame {f}",
        "file not found (nor are the folder's images named by frame number)",
    )


def resize_area(views: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``uint8 [N, H, W]`` or ``[N, H, W, C]`` -> the same at ``size`` (area averaging; nearest when upsampling)."""
    if views.shape[1:3] == tuple(size):
        return views
    x = torch.from_numpy(views.astype(np.float32))
    x = x.unsqueeze(1) if x.dim() == 3 else x.permute(0, 3, 1, 2)
    grow = size[0] > x.shape[-2] or size[1] > x.shape[-1]
    x = F.interpolate(x, size=size, mode="nearest") if grow else F.adaptive_avg_pool2d(x, size)
    x = x[:, 0] if views.ndim == 3 else x.permute(0, 2, 3, 1)
    return x.round().clamp(0, 255).to(torch.uint8).numpy()


def _vector(value: Any, n: int, file: Path, field: str, bound: float | None = None) -> np.ndarray:
    """``value`` as ``float64 [n]``: a list of ``n`` finite JSON numbers (not strings, booleans or lists), each
    of magnitude <= ``bound`` where one is given."""
    if not isinstance(value, list | tuple) or len(value) != n:
        got = f"length {len(value)}" if isinstance(value, list | tuple) else type(value).__name__
        raise OpenUAVFormatError(file, field, f"expected a list of {n} numbers, got {got}: {str(value)[:60]}")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise OpenUAVFormatError(file, field, f"not numbers: {str(value)[:60]}")
    out = np.asarray(value, dtype=np.float64)
    if not np.isfinite(out).all():
        raise OpenUAVFormatError(file, field, f"not finite: {value}")
    if bound is not None and (np.abs(out) > bound).any():
        raise OpenUAVFormatError(file, field, f"{value}: beyond {bound:g} in magnitude")
    return out


def _view_size(view_size: Any) -> tuple[int, int]:
    """``data.source.view_size`` (an int, or ``[h, w]``) as ``(h, w)``, each an integer >= 1."""
    size = (view_size, view_size) if not isinstance(view_size, list | tuple) else tuple(view_size)
    if len(size) != 2 or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in size):
        raise ConfigError(f"data.source.view_size={view_size!r}: expected an integer >= 1 or [h, w] of them")
    return size  # type: ignore[return-value]


def _read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise OpenUAVFormatError(path, what, "file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise OpenUAVFormatError(path, what, f"bad json ({exc})") from exc


def _field(data: Any, key: str, file: Path, at: str = "") -> Any:
    """``data[key]``; an error names the field by its path in the file (``at``: the path of ``data`` itself, e.g.
    ``target`` or ``conversations[0]``) and says whether ``data`` lacks it or is not an object at all."""
    field = f"{at}.{key}" if at else key
    if not isinstance(data, dict):
        raise OpenUAVFormatError(
            file, at or field, f"expected an object with {key!r}, got {str(data)[:60]!r}"
        )
    if key not in data:
        raise OpenUAVFormatError(file, field, "missing")
    return data[key]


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
            data = _read_json(path, f"split_files.{key}")
            if not isinstance(data, list):
                raise OpenUAVFormatError(
                    path, f"split_files.{key}", f"expected a list, got {type(data).__name__}"
                )
            for i, item in enumerate(data):
                try:
                    rel = _field(item, "json", path, f"[{i}]")
                    frame = _field(item, "frame", path, f"[{i}]")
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
                self._episodes[rel] = self._read_episode(self.root / rel)
            except OpenUAVFormatError as exc:
                self._skip(exc)
                self._episodes[rel] = None
        return self._episodes[rel]

    def _read_episode(self, merged: Path) -> Episode:
        folder = merged.parent
        data = _read_json(merged, "merged_data")
        raw = _field(data, "trajectory_raw_detailed", merged)
        if not isinstance(raw, list) or len(raw) < 2:
            raise OpenUAVFormatError(merged, "trajectory_raw_detailed", "expected a list of >= 2 poses")
        reference = np.stack(
            [
                _vector(
                    _field(p, "position", merged, f"trajectory_raw_detailed[{i}]"),
                    3,
                    merged,
                    f"trajectory_raw_detailed[{i}].position",
                    POSITION_BOUND_M,
                )
                for i, p in enumerate(raw)
            ]
        )
        orientation = np.stack(
            [
                _vector(
                    _field(p, "orientation", merged, f"trajectory_raw_detailed[{i}]"),
                    4,
                    merged,
                    f"trajectory_raw_detailed[{i}].orientation",
                )
                for i, p in enumerate(raw)
            ]
        )
        norms = np.linalg.norm(orientation, axis=1)
        unusable = (norms < 1e-6) | ~np.isfinite(norms)
        if unusable.any():
            i = int(np.argmax(unusable))
            what = "zero quaternion" if norms[i] < 1e-6 else "quaternion too large to normalise"
            raise OpenUAVFormatError(merged, f"trajectory_raw_detailed[{i}].orientation", what)
        orientation = orientation / norms[:, None]
        index = _field(data, "index", merged)
        if (
            not isinstance(index, list)
            or not index
            or not all(isinstance(i, int) and not isinstance(i, bool) for i in index)
        ):
            raise OpenUAVFormatError(
                merged, "index", f"expected a non-empty list of ints, got {str(index)[:60]}"
            )
        image_index = np.asarray(index, dtype=np.int64)
        if image_index.min() < 0 or image_index.max() >= len(reference) or (np.diff(image_index) <= 0).any():
            raise OpenUAVFormatError(
                merged,
                "index",
                f"must increase within [0, {len(reference)}) log frames, got {str(index)[:60]}",
            )
        if "length" in data and data["length"] != len(index):
            raise OpenUAVFormatError(merged, "length", f"{data['length']!r} != len(index) = {len(index)}")
        conv = _field(data, "conversations", merged)
        if not isinstance(conv, list) or not conv or not isinstance(conv[0], dict):
            raise OpenUAVFormatError(merged, "conversations", "expected a non-empty list of messages")
        instruction = _field(conv[0], "value", merged, "conversations[0]")
        if not isinstance(instruction, str):
            raise OpenUAVFormatError(
                merged, "conversations[0].value", f"expected a string, got {instruction!r}"
            )
        instruction = instruction.replace("<image>", " ").strip()

        mark_path = folder / "mark.json"
        mark = _read_json(mark_path, "mark")
        target = _vector(
            _field(_field(mark, "target", mark_path), "position", mark_path, "target"),
            3,
            mark_path,
            "target.position",
            POSITION_BOUND_M,
        )
        object_name = mark.get("object_name", "")
        if not isinstance(object_name, str):
            raise OpenUAVFormatError(mark_path, "object_name", f"expected a string, got {object_name!r}")
        descriptions: list[str] = []
        desc_path = folder / "object_description.json"
        if desc_path.exists():
            desc = _read_json(desc_path, "object_description")
            if not isinstance(desc, list) or not all(isinstance(d, str) for d in desc):
                raise OpenUAVFormatError(
                    desc_path, "object_description", "expected a list of caption strings"
                )
            descriptions = desc

        extras: dict[str, Any] = {"descriptions": descriptions, "object_name": object_name}
        depth = self._read_views(folder, image_index, "_depth", gray=True) if self.load_depth else None
        if self.load_rgb:
            extras["rgb"] = self._read_views(folder, image_index, "", gray=False)
        return Episode(
            episode_id=f"{folder.parent.name}/{folder.name}",
            map_name=folder.parent.name,
            instruction=instruction,
            object_category=_category(object_name),
            target_position=target,
            reference=reference,
            orientation=orientation,
            image_index=image_index,
            depth=depth,
            semantic=None,
            source=str(merged),
            extras=extras,
        )

    def _read_views(self, folder: Path, image_index: np.ndarray, suffix: str, gray: bool) -> np.ndarray:
        """``uint8 [F, V, h, w]`` (gray) or ``[F, V, h, w, 3]`` of every image frame and view."""
        files = {
            view: view_files(folder / f"{VIEW_FOLDERS[view]}{suffix}", image_index, view)
            for view in schema.VIEWS
        }
        frames = []
        for f in range(len(image_index)):
            views = []
            for view in schema.VIEWS:
                path = files[view][f]
                try:
                    img = read_png(path)
                except Exception as exc:  # any decoder failure names the file
                    raise OpenUAVFormatError(
                        path, f"{view} image of frame {f}", f"unreadable png ({exc})"
                    ) from exc
                if gray:
                    img = img if img.ndim == 2 else img[..., 0]
                else:
                    img = np.repeat(img[..., None], 3, -1) if img.ndim == 2 else img[..., :3]
                views.append(img)
            shapes = {v.shape for v in views}
            if len(shapes) != 1:
                raise OpenUAVFormatError(
                    folder, f"images of frame {f}", f"views differ in size: {sorted(shapes)}"
                )
            frames.append(resize_area(np.stack(views), self.view_size))
        return np.stack(frames)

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


def _category(object_name: str) -> str:
    """``"SM_Woman44"`` -> ``"woman"``: the asset name without its ``SM_`` prefix and trailing digits."""
    name = object_name.removeprefix("SM_").rstrip("0123456789_")
    return name.lower() or "object"
