"""The features format by value: the dtypes the writer stores whatever it is given, and the reader's checks of
each shard's episode indexes, frame dtype and non-finite context, each error naming the shard file."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file
from test_features import _batch
from test_features_checks import T, _tensors, _write

from dynfly.data import schema
from dynfly.data.features import FeaturesSource, FeaturesWriter
from dynfly.errors import DataError


def test_the_writer_stores_float32_and_int64_whatever_it_is_given(tmp_path: Path) -> None:
    """float64 / bfloat16 floats and int32 indexes are written as float32 and int64 (the format's dtypes), with
    the same values, and read back so."""
    batch = _batch(3, [0, 1, 1])
    given = {
        **batch,
        schema.CONTEXT: batch[schema.CONTEXT].double(),
        schema.PRED_TARGET: batch[schema.PRED_TARGET].bfloat16(),
        schema.EPISODE: batch[schema.EPISODE].int(),
        schema.FRAME: batch[schema.FRAME].int(),
    }
    writer = FeaturesWriter(tmp_path / "f", horizon=7)
    writer.add("train", given, ["ep/a", "ep/b"])
    path = writer.close()
    stored = load_file(str(path / "train-00000.safetensors"))
    ds = FeaturesSource(path).dataset("train", 7, 4)
    for tensors in (stored, ds.tensors):
        for k in (schema.CONTEXT, schema.PRED_TARGET, schema.WAYPOINTS, schema.TARGET):
            assert tensors[k].dtype == torch.float32, k
        assert tensors[schema.EPISODE].dtype == tensors[schema.FRAME].dtype == torch.int64
        torch.testing.assert_close(tensors[schema.CONTEXT], batch[schema.CONTEXT])
        torch.testing.assert_close(tensors[schema.PRED_TARGET], given[schema.PRED_TARGET].float())
        assert tensors[schema.EPISODE].tolist() == [0, 1, 1] and tensors[schema.FRAME].tolist() == [0, 1, 2]


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        # index 2 of the shard's 2 episode_ids: one past the last
        (schema.EPISODE, torch.tensor([0, 1, 2, 0]), r"'episode' indexes outside its 2 episode_ids"),
        (
            schema.FRAME,
            torch.tensor([0.0, 1.0, 2.0, 3.0]),
            r"tensor 'frame' is torch\.float32, expected an integer",
        ),
        (
            schema.CONTEXT,
            torch.zeros(4, 8).index_fill_(0, torch.tensor([2]), float("inf")),
            r"tensor 'context' has NaN/Inf in row 2 \(episode index 0, frame 2\)",
        ),
    ],
)
def test_a_bad_shard_tensor_is_named_with_its_file(
    tmp_path: Path, key: str, value: torch.Tensor, message: str
) -> None:
    """An episode index equal to the id count (an IndexError in the remap), float frames and an infinite context
    row (trained on) are each a DataError naming the shard and the tensor."""
    tensors = {**_tensors(), key: value}
    src = FeaturesSource(_write(tmp_path, tensors))
    with pytest.raises(DataError, match=r"train-00000\.safetensors: " + message):
        src.dataset("train", horizon=T, history=4)
