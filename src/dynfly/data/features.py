"""Precomputed front-end features on disk (``data=features``, with ``front_end=precomputed``).

Format (written by ``python -m dynfly.export_features``, or :class:`FeaturesWriter`): a folder with

``manifest.json``::

    {"format": "dynfly-features", "version": 1,
     "horizon": T,                       # waypoints per sample
     "context_shape": [D] or [M, D],     # per-sample context
     "splits": {"train": ["train-00000.safetensors", ...], "val": [...], ...},
     "info": {...}}                      # free-form provenance (checkpoint, source)

one or more safetensors shards per split, each holding N samples:

=============  =====================  =====================================================================
tensor         dtype / shape          meaning
=============  =====================  =====================================================================
context        float32 [N, D|M, D]    the front-end's context h
pred_target    float32 [N, 3]         the front-end's own local target g (body frame, metres)
waypoints      float32 [N, T, 3]      the expert's next T waypoints (body frame, metres)
target         float32 [N, 3]         the expert's local target (= waypoints[:, min(4, T-1)])
episode        int64 [N]              index into the shard's ``episode_ids`` metadata
frame          int64 [N]              image-frame number within the episode
=============  =====================  =====================================================================

and string metadata ``{"split": <split>, "episode_ids": <JSON list of episode id strings>}``.
Samples come back with the :mod:`dynfly.data.schema` keys ``context``, ``pred_target``, ``waypoints``,
``target``, ``episode`` (index into the split's episode ids, merged over its shards in order of first appearance) and ``frame``.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save_file
from torch import Tensor
from torch.utils.data import Dataset

from dynfly.atomic import atomic_write, atomic_write_text
from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.data.source import check_split, keep_fraction
from dynfly.errors import ConfigError, DataError, MissingFileError

FORMAT, VERSION = "dynfly-features", 1
MANIFEST = "manifest.json"
FIELDS: tuple[str, ...] = (
    schema.CONTEXT,
    schema.PRED_TARGET,
    schema.WAYPOINTS,
    schema.TARGET,
    schema.EPISODE,
    schema.FRAME,
)


class EpisodeIds:
    """Episode names in first-seen order, each with its index (``index(name)`` adds an unseen one)."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self._index: dict[str, int] = {}

    def index(self, name: str) -> int:
        if name not in self._index:
            self._index[name] = len(self.names)
            self.names.append(name)
        return self._index[name]


class FeaturesDataset(Dataset):
    """In-memory samples of one split; ``episode_ids[i]`` names episode index ``i``."""

    def __init__(self, tensors: dict[str, Tensor], episode_ids: list[str]) -> None:
        self.tensors, self.episode_ids = tensors, episode_ids

    def __len__(self) -> int:
        return int(self.tensors[schema.TARGET].shape[0])

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        return {k: v[index] for k, v in self.tensors.items()}


class FeaturesWriter:
    """Writes the format above: ``add(split, batch_dict, episode_ids)`` buffers samples, ``close()`` flushes the
    shards (``shard_size`` samples each) and the manifest."""

    def __init__(
        self, path: str | Path, horizon: int, shard_size: int = 50_000, info: dict | None = None
    ) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        # a folder written before is no features folder again until close() writes the new manifest: an export
        # that stops halfway cannot be read as the old one with some of its shards replaced
        (self.path / MANIFEST).unlink(missing_ok=True)
        self.horizon, self.shard_size, self.info = int(horizon), int(shard_size), dict(info or {})
        self.context_shape: list[int] | None = None
        self._buffers: dict[str, list[dict[str, Tensor]]] = {}
        self._ids: dict[str, EpisodeIds] = {}
        self._shards: dict[str, list[str]] = {}

    def add(self, split: str, batch: dict[str, Tensor], episode_ids: list[str]) -> None:
        """``batch``: the :data:`FIELDS` tensors of B samples, with ``episode`` already indexing ``episode_ids``."""
        shape = list(batch[schema.CONTEXT].shape[1:])
        if self.context_shape is None:
            self.context_shape = shape
        elif shape != self.context_shape:
            raise ValueError(
                f"features: context shape {shape} differs from the first batch's {self.context_shape}"
            )
        episode = batch[schema.EPISODE]
        if len(episode) and (int(episode.min()) < 0 or int(episode.max()) >= len(episode_ids)):
            raise ValueError(
                f"features: split {split!r}: 'episode' holds indexes {int(episode.min())}..{int(episode.max())}, "
                f"outside its {len(episode_ids)} episode_ids"
            )
        ids = self._ids.setdefault(split, EpisodeIds())
        item = {k: batch[k].detach().cpu().contiguous() for k in FIELDS}
        item[schema.EPISODE] = torch.tensor(
            [ids.index(episode_ids[int(i)]) for i in episode], dtype=torch.int64
        )
        self._buffers.setdefault(split, []).append(item)
        if sum(len(b[schema.TARGET]) for b in self._buffers[split]) >= self.shard_size:
            self._flush(split)

    def _flush(self, split: str) -> None:
        parts = self._buffers.pop(split, [])
        if not parts:
            return
        tensors = {k: torch.cat([p[k] for p in parts]) for k in FIELDS}
        tensors = {k: v.float() if v.is_floating_point() else v.long() for k, v in tensors.items()}
        name = f"{split}-{len(self._shards.get(split, [])):05d}.safetensors"
        meta = {
            "split": split,
            "episode_ids": json.dumps(self._ids[split].names if split in self._ids else []),
        }
        atomic_write(self.path / name, lambda tmp: save_file(tensors, str(tmp), metadata=meta))
        self._shards.setdefault(split, []).append(name)

    def close(self) -> Path:
        """Flush every split and write ``manifest.json``; returns the folder."""
        for split in list(self._buffers):
            self._flush(split)
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "horizon": self.horizon,
            "context_shape": self.context_shape,
            "splits": self._shards,
            "info": self.info,
        }
        atomic_write_text(self.path / MANIFEST, json.dumps(manifest, indent=2))
        return self.path


def _read_shard(file: Path) -> tuple[dict[str, Tensor], list[str]]:
    """The :data:`FIELDS` tensors of one safetensors shard and its ``episode_ids`` metadata (a JSON list of
    names); a file that is not such a shard is a :class:`DataError` naming it."""
    try:
        with safe_open(str(file), framework="pt") as f:
            keys = set(f.keys())
            missing = [k for k in FIELDS if k not in keys]
            if missing:
                raise DataError(f"{file}: tensors {missing} missing (has {sorted(keys)})")
            shard = {k: f.get_tensor(k) for k in FIELDS}
            metadata = (f.metadata() or {}).get("episode_ids")
    except DataError:
        raise
    except Exception as exc:  # safetensors' own error types differ by version; any failure names the file
        raise DataError(f"{file}: not a readable safetensors shard ({type(exc).__name__}: {exc})") from exc
    if metadata is None:
        if shard[schema.TARGET].shape[0] == 0:
            return shard, []
        raise DataError(
            f"{file}: no 'episode_ids' metadata, the names its 'episode' tensor indexes "
            "(dynfly.export_features writes it)"
        )
    try:
        ids = json.loads(metadata)
    except json.JSONDecodeError as exc:
        raise DataError(f"{file}: metadata 'episode_ids' is not JSON ({exc})") from exc
    if not (isinstance(ids, list) and all(isinstance(i, str) for i in ids)):
        raise DataError(
            f"{file}: metadata 'episode_ids' must be a list of episode names, got {str(ids)[:60]}"
        )
    return shard, ids


class FeaturesSource:
    """A :class:`~dynfly.data.source.DataSource` over a features folder (no episodes, no world)."""

    name = "features"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        manifest_path = self.path / MANIFEST
        if not manifest_path.is_file():
            raise MissingFileError(
                f"data.source.path={str(path)!r}: no {MANIFEST} (write one with dynfly.export_features)"
            )
        try:
            manifest = json.loads(manifest_path.read_text())
        except json.JSONDecodeError as exc:
            raise DataError(f"{manifest_path}: bad json ({exc})") from exc
        if not isinstance(manifest, dict):
            raise DataError(f"{manifest_path}: expected a JSON object, got a {type(manifest).__name__}")
        if manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
            raise DataError(
                f"{manifest_path}: format {manifest.get('format')!r} version {manifest.get('version')!r}; "
                f"expected {FORMAT!r} version {VERSION}"
            )
        for key in ("horizon", "context_shape", "splits"):
            if key not in manifest:
                raise DataError(f"{manifest_path}: field {key!r} missing")
        _check_manifest(manifest_path, manifest)
        self.manifest = manifest
        self.horizon = int(manifest["horizon"])
        self.context_shape = tuple(int(s) for s in manifest["context_shape"])
        self._cache: dict[str, FeaturesDataset] = {}

    @property
    def splits(self) -> list[str]:
        return sorted(self.manifest["splits"])

    def _load(self, split: str) -> FeaturesDataset:
        if split in self._cache:
            return self._cache[split]
        shards = self.manifest["splits"].get(split)
        if not shards:
            raise ConfigError(
                f"data.source.path={str(self.path)!r}: no features for split {split!r}; "
                f"available: {', '.join(self.splits) or 'none'}"
            )
        parts: dict[str, list[Tensor]] = {k: [] for k in FIELDS}
        ids = EpisodeIds()
        for name in shards:
            file = self.path / name
            if not file.is_file():
                raise MissingFileError(
                    f"{self.path / MANIFEST}: shard {name!r} of split {split!r} is missing"
                )
            shard, shard_ids = _read_shard(file)
            self._check_shard(file, shard, len(shard_ids))
            remap = torch.tensor([ids.index(episode_id) for episode_id in shard_ids], dtype=torch.int64)
            shard[schema.EPISODE] = remap[shard[schema.EPISODE]]
            for k in FIELDS:
                parts[k].append(shard[k])
        tensors = {k: torch.cat(v) for k, v in parts.items()}
        ds = FeaturesDataset(tensors, ids.names)
        self._cache[split] = ds
        return ds

    def _check_shard(self, file: Path, shard: dict[str, Tensor], n_ids: int) -> None:
        n = shard[schema.TARGET].shape[0]
        expected = {
            schema.CONTEXT: (n, *self.context_shape),
            schema.PRED_TARGET: (n, 3),
            schema.WAYPOINTS: (n, self.horizon, 3),
            schema.TARGET: (n, 3),
            schema.EPISODE: (n,),
            schema.FRAME: (n,),
        }
        for k, shape in expected.items():
            if tuple(shard[k].shape) != shape:
                raise DataError(f"{file}: tensor {k!r} has shape {tuple(shard[k].shape)}, expected {shape}")
            if k in (schema.EPISODE, schema.FRAME):
                if shard[k].is_floating_point() or shard[k].dtype == torch.bool:
                    raise DataError(f"{file}: tensor {k!r} is {shard[k].dtype}, expected an integer dtype")
            elif shard[k].is_floating_point() and not bool(torch.isfinite(shard[k]).all()):
                row = int((~torch.isfinite(shard[k])).reshape(n, -1).any(1).nonzero()[0])
                raise DataError(
                    f"{file}: tensor {k!r} has NaN/Inf in row {row} (episode index "
                    f"{int(shard[schema.EPISODE][row])}, frame {int(shard[schema.FRAME][row])})"
                )
        if n and (int(shard[schema.EPISODE].min()) < 0 or int(shard[schema.EPISODE].max()) >= n_ids):
            raise DataError(f"{file}: 'episode' indexes outside its {n_ids} episode_ids")

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> Dataset:
        check_split(split)
        if int(horizon) != self.horizon:
            raise ConfigError(
                f"data.horizon={horizon} but the features at {str(self.path)!r} hold horizon {self.horizon}; "
                f"set horizon={self.horizon} or export again"
            )
        ds = self._load(split)
        if fraction == 1.0:
            return ds
        kept = keep_fraction(ds.episode_ids, fraction)
        keep_ep = torch.tensor([e in kept for e in ds.episode_ids], dtype=torch.bool)
        rows = keep_ep[ds.tensors[schema.EPISODE]].nonzero().flatten()
        return FeaturesDataset({k: v[rows] for k, v in ds.tensors.items()}, ds.episode_ids)

    def episodes(self, split: str) -> list[Episode]:
        return []

    def world(self) -> None:
        return None


def _positive_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def _check_manifest(path: Path, manifest: dict) -> None:
    """The manifest's ``horizon``, ``context_shape`` and ``splits`` have the format's types, or a clear error."""
    horizon, shape, splits = manifest["horizon"], manifest["context_shape"], manifest["splits"]
    if not _positive_int(horizon):
        raise DataError(f"{path}: field 'horizon' must be a positive integer, got {horizon!r}")
    if not (isinstance(shape, list) and len(shape) in (1, 2) and all(_positive_int(s) for s in shape)):
        empty = " (no sample was exported)" if shape is None else ""
        raise DataError(f"{path}: field 'context_shape' must be [D] or [M, D], got {shape!r}{empty}")
    if not (
        isinstance(splits, dict)
        and all(isinstance(v, list) and all(isinstance(n, str) for n in v) for v in splits.values())
    ):
        raise DataError(
            f"{path}: field 'splits' must map split names to lists of shard files, got {splits!r}"
        )
