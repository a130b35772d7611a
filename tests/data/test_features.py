"""The precomputed-features format: write -> read with the schema keys, shards, fractions and clear errors."""

from __future__ import annotations

import json

import pytest
import torch

from dynfly.data import schema
from dynfly.data.datamodule import DynflyDataModule
from dynfly.data.features import FeaturesSource, FeaturesWriter
from dynfly.errors import DataError


def _batch(n: int, episode: list[int], d=(4, 8)) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(n)
    wp = torch.randn(n, 7, 3, generator=g)
    return {
        schema.CONTEXT: torch.randn(n, *d, generator=g),
        schema.PRED_TARGET: torch.randn(n, 3, generator=g),
        schema.WAYPOINTS: wp,
        schema.TARGET: wp[:, 4],
        schema.EPISODE: torch.tensor(episode),
        schema.FRAME: torch.arange(n),
    }


@pytest.fixture()
def features(tmp_path):
    writer = FeaturesWriter(tmp_path / "f", horizon=7, shard_size=3, info={"checkpoint": "x.ckpt"})
    a, b = _batch(3, [0, 0, 1]), _batch(5, [1, 1, 0, 2, 2])
    writer.add("train", a, ["ep/a", "ep/b"])
    writer.add("train", b, ["ep/b", "ep/c", "ep/d"])  # indices into this batch's own id list
    writer.add("test_seen", _batch(2, [0, 0]), ["ep/z"])
    return writer.close(), a, b


def test_round_trip_values_and_episode_ids(features):
    path, a, b = features
    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["context_shape"] == [4, 8] and manifest["horizon"] == 7
    assert len(manifest["splits"]["train"]) == 2  # flushed after 3 and after 8 samples
    src = FeaturesSource(path)
    ds = src.dataset("train", horizon=7, history=4)
    assert len(ds) == 8 and ds.episode_ids == ["ep/a", "ep/b", "ep/c", "ep/d"]
    names = [ds.episode_ids[int(ds[i][schema.EPISODE])] for i in range(8)]
    assert names == ["ep/a", "ep/a", "ep/b", "ep/c", "ep/c", "ep/b", "ep/d", "ep/d"]
    torch.testing.assert_close(ds[4][schema.CONTEXT], b[schema.CONTEXT][1])
    torch.testing.assert_close(ds[0][schema.WAYPOINTS], a[schema.WAYPOINTS][0])
    dm = DynflyDataModule(src, horizon=7, history=4, batch_size=8)
    batch = next(iter(dm.train_dataloader()))
    assert batch[schema.CONTEXT].shape == (8, 4, 8) and batch[schema.PRED_TARGET].shape == (8, 3)
    assert src.episodes("train") == [] and src.world() is None


def test_fraction_keeps_whole_episodes(features):
    from collections import Counter

    from dynfly.data.source import keep_fraction

    src = FeaturesSource(features[0])
    full, half = src.dataset("train", 7, 4), src.dataset("train", 7, 4, fraction=0.5)

    def samples_per_episode(ds) -> Counter:
        return Counter(ds.episode_ids[int(ds[i][schema.EPISODE])] for i in range(len(ds)))

    kept, every = samples_per_episode(half), samples_per_episode(full)
    # the episodes every other source keeps at this fraction, each with all of its samples
    assert set(kept) == keep_fraction(full.episode_ids, 0.5) and len(kept) == 2
    assert all(kept[e] == every[e] for e in kept)
    with pytest.raises(ValueError, match=r"data\.fraction"):
        src.dataset("train", 7, 4, fraction=1.5)


def test_errors_name_the_file_and_setting(features, tmp_path):
    path = features[0]
    src = FeaturesSource(path)
    with pytest.raises(ValueError, match=r"data\.horizon=8 but the features .* hold horizon 7"):
        src.dataset("train", 8, 4)
    with pytest.raises(ValueError, match=r"no features for split 'val'; available: test_seen, train"):
        src.dataset("val", 7, 4)
    with pytest.raises(FileNotFoundError, match=r"data\.source\.path=.*no manifest\.json"):
        FeaturesSource(tmp_path / "nothing")
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["context_shape"] = [4, 9]
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(
        ValueError,
        match=r"train-00000\.safetensors: tensor 'context' has shape \(3, 4, 8\), expected \(3, 4, 9\)",
    ):
        FeaturesSource(path).dataset("train", 7, 4)


def test_writer_rejects_episode_indexes_outside_the_ids(tmp_path):
    """A negative index would silently name the last episode (Python indexing), a large one fail obscurely."""
    writer = FeaturesWriter(tmp_path / "f", horizon=7)
    for episode in ([0, -1], [0, 2]):
        with pytest.raises(
            ValueError, match=r"split 'train': 'episode' holds indexes .* outside its 2 episode_ids"
        ):
            writer.add("train", _batch(2, episode), ["ep/a", "ep/b"])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        (
            "context_shape",
            None,
            r"field 'context_shape' must be \[D\] or \[M, D\], got None \(no sample was exported\)",
        ),
        ("context_shape", [4, "8"], r"field 'context_shape' must be \[D\] or \[M, D\], got \[4, '8'\]"),
        ("horizon", "seven", r"field 'horizon' must be a positive integer, got 'seven'"),
        ("splits", {"train": "train-00000.safetensors"}, r"field 'splits' must map split names to lists"),
    ],
)
def test_a_malformed_manifest_names_the_file_and_field(features, field, value, message):
    path = features[0]
    manifest = json.loads((path / "manifest.json").read_text())
    manifest[field] = value
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"manifest\.json: " + message):
        FeaturesSource(path)


def test_a_manifest_that_is_not_an_object_is_named(features):
    path = features[0]
    (path / "manifest.json").write_text("[1, 2]")
    with pytest.raises(DataError, match=r"manifest\.json: expected a JSON object, got a list"):
        FeaturesSource(path)


def _rewrite_shard(path, tensors=None, metadata=None):
    """Rewrite the first train shard with some tensors or its metadata replaced."""
    from safetensors.torch import load_file, save_file

    shard = path / "train-00000.safetensors"
    data = load_file(str(shard))
    data.update(tensors or {})
    save_file(data, str(shard), metadata=metadata or {"episode_ids": json.dumps(["ep/a", "ep/b"])})
    return shard


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"bytes": b"not a shard"}, r"train-00000\.safetensors: not a readable safetensors shard"),
        (
            {"metadata": {"episode_ids": "[unclosed"}},
            r"train-00000\.safetensors: metadata 'episode_ids' is not JSON",
        ),
        (
            {"metadata": {"episode_ids": '{"a": 1}'}},
            r"metadata 'episode_ids' must be a list of episode names",
        ),
        ({"metadata": {"other": "x"}}, r"train-00000\.safetensors: no 'episode_ids' metadata"),
        (
            {"tensors": {schema.EPISODE: torch.tensor([0.0, 0.0, 1.0])}},
            r"tensor 'episode' is torch\.float32, expected an integer dtype",
        ),
        (
            {"tensors": {schema.WAYPOINTS: torch.full((3, 7, 3), float("nan"))}},
            r"tensor 'waypoints' has NaN/Inf in row 0 \(episode index 0, frame 0\)",
        ),
    ],
)
def test_a_bad_shard_is_named_when_the_split_is_read(features, change, message):
    """Each was a safetensors / JSON / IndexError traceback, or (NaN) a run that trained on it."""
    path = features[0]
    if "bytes" in change:
        (path / "train-00000.safetensors").write_bytes(change["bytes"])
    else:
        _rewrite_shard(path, change.get("tensors"), change.get("metadata"))
    with pytest.raises(DataError, match=message):
        FeaturesSource(path).dataset("train", 7, 4)


def test_a_front_end_of_another_width_is_named_when_the_data_is_built(features, tmp_path):
    """Found at the first validation batch before, after the setup."""
    from dynfly.build import build_datamodule
    from dynfly.errors import ConfigError
    from helpers import composed

    path = features[0]
    base = ["data=features", f"data.source.path={path}", "front_end=precomputed"]
    with composed([*base, "size.context_dim=8"], output_dir=tmp_path) as cfg:
        assert build_datamodule(cfg).source.context_shape == (4, 8)
    with (
        composed([*base, "size.context_dim=16"], output_dir=tmp_path) as cfg,
        pytest.raises(
            ConfigError,
            match=r"front_end\.context_dim=16 but the features at data\.source\.path=.* hold context \[4, 8\] "
            r"\(width 8\): set size\.context_dim=8",
        ),
    ):
        build_datamodule(cfg)
