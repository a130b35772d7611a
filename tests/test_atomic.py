"""Files replaced whole or not at all: a failed write leaves the old file and no temporary behind; a features
export that stops halfway leaves no manifest to read the folder by."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from dynfly.atomic import atomic_write, atomic_write_text


def test_a_write_replaces_the_file_and_a_failed_one_leaves_it(tmp_path: Path) -> None:
    path = atomic_write_text(tmp_path / "metrics.json", '{"old": 1}')
    assert path.read_text() == '{"old": 1}'

    def half_then_fail(tmp: Path) -> None:
        tmp.write_text('{"new": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, half_then_fail)
    assert path.read_text() == '{"old": 1}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]  # no temporary left
    atomic_write_text(path, '{"new": 2}')
    assert path.read_text() == '{"new": 2}' and len(list(tmp_path.iterdir())) == 1


def test_a_features_export_that_stops_halfway_leaves_no_readable_folder(tmp_path: Path) -> None:
    """Before, the old manifest stayed beside shards of the new export, read as one dataset of two front-ends."""
    from dynfly.data import schema
    from dynfly.data.features import MANIFEST, FeaturesSource, FeaturesWriter
    from dynfly.errors import MissingFileError

    def batch(value: float) -> dict:
        wp = torch.full((2, 7, 3), value)
        return {
            schema.CONTEXT: torch.full((2, 4), value),
            schema.PRED_TARGET: wp[:, 4],
            schema.WAYPOINTS: wp,
            schema.TARGET: wp[:, 4],
            schema.EPISODE: torch.tensor([0, 0]),
            schema.FRAME: torch.arange(2),
        }

    first = FeaturesWriter(tmp_path / "f", horizon=7)
    first.add("train", batch(1.0), ["ep"])
    assert FeaturesSource(first.close()).dataset("train", 7, 4).tensors[schema.CONTEXT].unique().tolist() == [
        1.0
    ]
    second = FeaturesWriter(tmp_path / "f", horizon=7, shard_size=2)
    second.add("train", batch(2.0), ["ep"])  # a full shard: written over the first export's
    assert not (tmp_path / "f" / MANIFEST).exists()  # the export is cut short here, before close()
    with pytest.raises(MissingFileError, match=MANIFEST):
        FeaturesSource(tmp_path / "f")
