"""Value checks of the features reader's shard and manifest validation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from dynfly.data import schema
from dynfly.data.features import FORMAT, MANIFEST, VERSION, FeaturesSource
from dynfly.errors import DataError

N, T, D = 4, 3, 8


def _tensors() -> dict[str, torch.Tensor]:
    return {
        schema.CONTEXT: torch.zeros(N, D),
        schema.PRED_TARGET: torch.zeros(N, 3),
        schema.WAYPOINTS: torch.zeros(N, T, 3),
        schema.TARGET: torch.zeros(N, 3),
        schema.EPISODE: torch.zeros(N, dtype=torch.int64),
        schema.FRAME: torch.arange(N, dtype=torch.int64),
    }


def _write(path: Path, tensors: dict[str, torch.Tensor], context_shape: object = (D,)) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    meta = {"split": "train", "episode_ids": json.dumps(["ep-a", "ep-b"])}
    save_file(tensors, str(path / "train-00000.safetensors"), metadata=meta)
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "horizon": T,
        "context_shape": list(context_shape),
        "splits": {"train": ["train-00000.safetensors"]},
        "info": {},
    }
    (path / MANIFEST).write_text(json.dumps(manifest))
    return path


def test_valid_shard_reads(tmp_path: Path) -> None:
    """Guards the helpers below: an unedited shard loads, so the failures are the edits' doing."""
    ds = FeaturesSource(_write(tmp_path, _tensors())).dataset("train", horizon=T, history=4)
    assert len(ds) == N


def test_negative_episode_index_is_rejected(tmp_path: Path) -> None:
    """Guards a negative 'episode' index wrapping around to the last episode id instead of failing."""
    tensors = _tensors()
    tensors[schema.EPISODE] = torch.tensor([0, 1, -1, 0], dtype=torch.int64)
    src = FeaturesSource(_write(tmp_path, tensors))
    with pytest.raises(DataError, match="episode"):
        src.dataset("train", horizon=T, history=4)


def test_pred_target_without_z_is_rejected(tmp_path: Path) -> None:
    """Guards pred_target's shape check accepting [N, 2] targets."""
    tensors = _tensors()
    tensors[schema.PRED_TARGET] = torch.zeros(N, 2)
    src = FeaturesSource(_write(tmp_path, tensors))
    with pytest.raises(DataError, match="pred_target"):
        src.dataset("train", horizon=T, history=4)


def test_three_dimensional_context_shape_is_rejected(tmp_path: Path) -> None:
    """Guards the manifest check accepting a context_shape of more than two dimensions."""
    tensors = _tensors()
    tensors[schema.CONTEXT] = torch.zeros(N, 2, 4, 8)
    with pytest.raises(DataError, match="context_shape"):
        FeaturesSource(_write(tmp_path, tensors, context_shape=[2, 4, 8]))
