"""Values of the data pipeline worked out by hand: the hashed instruction ids, the history of a sample deep in an
episode, a one-frame episode's sample, and the data module's loaders."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
import torch

from dynfly.data import schema
from dynfly.data.datamodule import DynflyDataModule
from dynfly.data.episode import Episode, EpisodeDataset
from dynfly.data.text import tokenize
from dynfly.geometry import yaw_to_quat


def test_word_ids_are_the_crc32_hash_of_each_lower_cased_word() -> None:
    """Each word's id is ``1 + crc32(word) % (vocab - 1)``: "fly" and "north" by hand, digits as words, case
    ignored, 0 only as padding."""
    ids = tokenize("Fly NORTH 37", 5, 1024)
    expected = [1 + zlib.crc32(w) % 1023 for w in (b"fly", b"north", b"37")]
    assert ids.tolist() == [*expected, 0, 0] and ids.dtype == np.int64
    np.testing.assert_array_equal(tokenize("fly north 37", 5, 1024), ids)


@pytest.mark.parametrize("vocab", [2, 3, 5, 64])
def test_word_ids_stay_inside_the_vocabulary(vocab: int) -> None:
    """Over many words every id is in ``1 .. vocab - 1`` (an embedding of ``vocab`` rows can look it up, and
    no word reads as padding), a small vocabulary's ids all used; with a vocabulary of 2 every word is id 1."""
    words = " ".join(f"w{chr(97 + k % 26)}{'x' * (k // 26)}" for k in range(300))
    ids = tokenize(words, 300, vocab)
    assert ids.min() >= 1 and ids.max() <= vocab - 1
    if vocab <= 5:
        assert len(set(ids.tolist())) == vocab - 1  # every id is used: the hash spreads over the whole range
    if vocab == 2:
        assert (ids == 1).all()


def test_a_vocabulary_without_a_word_id_is_refused() -> None:
    with pytest.raises(ValueError, match="vocab must be >= 2"):
        tokenize("go north", 4, 1)


def test_long_instructions_keep_their_first_words() -> None:
    """An instruction longer than ``length`` words keeps the first ``length`` (the start says where to go)."""
    np.testing.assert_array_equal(tokenize("one two three four five", 3), tokenize("one two three", 3))
    assert tokenize("one", 3)[1:].tolist() == [0, 0]


def _straight_episode(frames: int) -> Episode:
    """North along x at 5 m altitude, a log frame a metre, an image every 5th; image frame f's depth views are all
    ``10 f + 1`` (so each past frame is recognisable)."""
    logs = 5 * (frames - 1) + 1
    reference = np.stack([np.arange(logs, dtype=np.float64), np.zeros(logs), np.full(logs, -5.0)], axis=1)
    depth = np.broadcast_to(
        (10 * np.arange(frames) + 1).astype(np.uint8)[:, None, None, None], (frames, 5, 2, 2)
    )
    return Episode(
        episode_id="straight",
        map_name="Hand",
        instruction="fly north",
        object_category="car",
        target_position=reference[-1],
        reference=reference,
        orientation=np.tile(yaw_to_quat(np.array(0.0)), (logs, 1)),
        image_index=np.arange(0, logs, 5),
        depth=np.ascontiguousarray(depth),
        semantic=np.zeros((frames, 5, 2, 2), np.uint8),
    )


def test_a_sample_deep_in_an_episode_holds_the_previous_history_frames() -> None:
    """At image frame 5 (25 m north) with history 2 the sample's history is image frames 3 and 4 (10 and 5 m
    behind: body x -10, -5), oldest first, both marked, with their depth codes; at frame 1 with history 3 only
    frame 0 exists, right-aligned after two empty entries."""
    episode = _straight_episode(7)
    deep = EpisodeDataset([episode], horizon=3, history=2)[5]
    np.testing.assert_allclose(deep[schema.HISTORY], [[-10.0, 0.0, 0.0], [-5.0, 0.0, 0.0]], atol=1e-6)
    assert deep[schema.HISTORY_MASK].tolist() == [True, True]
    assert deep[schema.HISTORY_DEPTH][:, 0, 0, 0].tolist() == [31, 41]
    assert deep[schema.FRAME] == 5
    np.testing.assert_allclose(deep[schema.WAYPOINTS], [[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]], atol=1e-6)
    early = EpisodeDataset([episode], horizon=3, history=3)[1]
    np.testing.assert_allclose(early[schema.HISTORY], [[0, 0, 0], [0, 0, 0], [-5.0, 0, 0]], atol=1e-6)
    assert early[schema.HISTORY_MASK].tolist() == [False, False, True]
    assert early[schema.HISTORY_DEPTH][:, 0, 0, 0].tolist() == [0, 0, 1]


def test_a_one_frame_episode_still_gives_one_sample() -> None:
    """Every image frame but the last is a sample, except that an episode of a single image frame gives that
    frame (its expert waypoints hold the last reference point)."""
    one, three = _straight_episode(1), _straight_episode(3)
    dataset = EpisodeDataset([one, three], horizon=3, history=2)
    assert dataset.frames == [(0, 0), (1, 0), (1, 1)] and len(dataset) == 3
    np.testing.assert_allclose(dataset[0][schema.WAYPOINTS], np.zeros((3, 3)), atol=1e-6)
    assert dataset[0][schema.EPISODE] == 0 and dataset[2][schema.EPISODE] == 1


class _CountingSource:
    """A source whose every split is the samples 0 .. 9."""

    name = "counting"

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> list[int]:
        return list(range(10))


def _batches(loader: torch.utils.data.DataLoader) -> list[list[int]]:
    return [batch.tolist() for batch in loader]


def test_the_loaders_batch_sizes_and_order() -> None:
    """Validation and evaluation loaders read every sample in order at the evaluation batch size, the last
    batch short; the training loader takes every sample once an epoch at the training batch size."""
    data = DynflyDataModule(_CountingSource(), batch_size=3, eval_batch_size=4)  # type: ignore[arg-type]
    in_order = [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]
    assert _batches(data.val_dataloader()) == in_order
    assert _batches(data.eval_dataloader("test_seen")) == in_order
    torch.manual_seed(0)
    train = _batches(data.train_dataloader())
    assert [len(b) for b in train] == [3, 3, 3, 1]
    assert sorted(i for batch in train for i in batch) == list(range(10))
