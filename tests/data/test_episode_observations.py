"""The batched observations: one row of :func:`make_observations` is :func:`make_observation` of that pose,
history buffers included (fewer past frames than the history, none, more, and no history at all)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dynfly.data import schema
from dynfly.data.episode import instruction_features, make_observation, make_observations
from dynfly.data.text import numbers, tokenize
from dynfly.geometry import quat_to_matrix, yaw_to_quat

VIEWS, RES, LENGTH, K = len(schema.VIEWS), 3, 6, schema.INSTRUCTION_NUMBERS_K


def _random_rows(rng: np.random.Generator, b: int, history: int, with_depth: bool) -> list[dict]:
    """``b`` random single-pose inputs; each row has its own number of past frames (0 .. history + 2)."""
    rows = []
    for _ in range(b):
        k = int(rng.integers(0, history + 3))
        rows.append(
            {
                "position": rng.normal(0.0, 50.0, 3),
                "quat": rng.normal(size=4),
                "depth": rng.integers(0, 256, (VIEWS, RES, RES), dtype=np.uint8) if with_depth else None,
                "semantic": rng.integers(0, 9, (VIEWS, RES, RES), dtype=np.uint8) if with_depth else None,
                "past": rng.normal(0.0, 50.0, (k, 3)),
                "past_depth": rng.integers(0, 256, (k, VIEWS, RES, RES), dtype=np.uint8)
                if with_depth
                else None,
                "ids": rng.integers(0, 1024, LENGTH),
                "numbers": (rng.normal(size=K).astype(np.float32), rng.random(K) < 0.5),
                "start_position": rng.normal(0.0, 50.0, 3),
                "start_quat": rng.normal(size=4),
            }
        )
    return rows


def _one(row: dict, history: int) -> dict[str, np.ndarray]:
    return make_observation(
        row["position"],
        row["quat"],
        row["depth"],
        row["semantic"],
        row["past"],
        row["past_depth"],
        row["ids"],
        history,
        start_position=row["start_position"],
        start_quat=row["start_quat"],
        instruction_numbers=row["numbers"],
    )


def _batched(rows: list[dict], history: int, with_depth: bool) -> dict[str, np.ndarray]:
    """:func:`make_observations` of ``rows``, the past frames of each right-aligned in the history buffers."""
    past = np.full((len(rows), history, 3), np.nan)  # unused entries must not leak into the observation
    past_depth = np.full((len(rows), history, VIEWS, RES, RES), 77, np.uint8)
    count = np.zeros(len(rows), np.int64)
    for b, row in enumerate(rows):
        k = min(len(row["past"]), history)
        count[b] = k
        past[b, history - k :] = row["past"][len(row["past"]) - k :]
        if with_depth:
            past_depth[b, history - k :] = row["past_depth"][len(row["past"]) - k :]

    def stack(key: str) -> np.ndarray:
        return np.stack([row[key] for row in rows])

    return make_observations(
        stack("position"),
        stack("quat"),
        stack("depth") if with_depth else None,
        stack("semantic") if with_depth else None,
        past,
        past_depth if with_depth else None,
        count,
        stack("ids"),
        start_positions=stack("start_position"),
        start_quats=stack("start_quat"),
        instruction_numbers=(
            np.stack([row["numbers"][0] for row in rows]),
            np.stack([row["numbers"][1] for row in rows]),
        ),
    )


@pytest.mark.parametrize(("history", "with_depth"), [(4, True), (1, True), (0, True), (3, False)])
def test_batched_observations_equal_the_single_pose_ones(history, with_depth):
    rng = np.random.default_rng(history)
    rows = _random_rows(rng, 24, history, with_depth)
    batched = _batched(rows, history, with_depth)
    assert any(len(row["past"]) < history for row in rows) or history == 0
    for b, row in enumerate(rows):
        one = _one(row, history)
        assert list(one) == list(batched)
        for key, value in one.items():
            got = batched[key][b]
            assert got.dtype == value.dtype and got.shape == value.shape, key
            np.testing.assert_array_equal(got, value, err_msg=f"{key} of row {b}")
        k = min(len(row["past"]), history)
        assert batched[schema.HISTORY_MASK][b].tolist() == [i >= history - k for i in range(history)]
        assert not np.isnan(batched[schema.HISTORY][b]).any()
        assert (batched[schema.HISTORY][b, : history - k] == 0).all()
        assert (batched[schema.HISTORY_DEPTH][b, : history - k] == 0).all()


def test_batched_history_by_hand():
    # at the origin facing east; of the buffers' 3 entries only the last 2 are past frames: 10 m north (on the
    # left, 2 m up) and 5 m west (behind)
    past = np.array([[[99.0, 99.0, 99.0], [10.0, 0.0, -2.0], [0.0, -5.0, 0.0]]])
    past_depth = np.zeros((1, 3, VIEWS, 1, 1), np.uint8)
    past_depth[0, 0], past_depth[0, 1], past_depth[0, 2] = 200, 51, 255
    east = yaw_to_quat(np.array([math.pi / 2]))
    obs = make_observations(
        np.zeros((1, 3)),
        east,
        np.full((1, VIEWS, 1, 1), 102, np.uint8),
        None,
        past,
        past_depth,
        np.array([2]),
        np.zeros((1, LENGTH), np.int64),
        start_positions=np.array([[0.0, 10.0, 0.0]]),
        start_quats=yaw_to_quat(np.array([0.0])),
        instruction_numbers=(np.zeros((1, K), np.float32), np.zeros((1, K), bool)),
    )
    assert obs[schema.HISTORY_MASK].tolist() == [[False, True, True]]
    np.testing.assert_allclose(obs[schema.HISTORY][0], [[0, 0, 0], [0, -10, -2], [-5, 0, 0]], atol=1e-5)
    # history depth stays in codes: the first entry is no past frame, so zero
    assert obs[schema.HISTORY_DEPTH].dtype == np.uint8
    assert obs[schema.HISTORY_DEPTH][0, :, 0, 0, 0].tolist() == [0, 51, 255]
    np.testing.assert_allclose(obs[schema.DEPTH][0, :, 0, 0], 40.0, rtol=1e-6)
    # 10 m west of the start (facing north): 10 m to its left, turned right by 90 degrees
    np.testing.assert_allclose(obs[schema.ODOMETRY][0], [0, -10, 0, math.pi / 2], atol=1e-5)
    assert obs[schema.SEMANTIC].dtype == np.uint8 and (obs[schema.SEMANTIC] == 0).all()


def test_the_body_frames_rotation_entry_by_entry():
    """The observations' body frames: quat_to_matrix against the rotation written out entry by entry, numpy
    (float64 and float32, any batch shape) and torch alike."""
    rng = np.random.default_rng(0)
    for shape, dtype in [((4,), np.float64), ((5, 4), np.float32), ((2, 3, 4), np.float64)]:
        q = rng.normal(size=shape).astype(dtype)
        x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
        expected = np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
                np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
                np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
            ],
            axis=-2,
        )
        got = quat_to_matrix(q)
        assert got.dtype == dtype and got.shape == (*shape[:-1], 3, 3) and got.flags["C_CONTIGUOUS"]
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(quat_to_matrix(torch.from_numpy(q)).numpy(), expected)
    east = quat_to_matrix(yaw_to_quat(np.array(math.pi / 2)))
    np.testing.assert_allclose(east @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)  # the nose points east


def test_the_body_frames_rotation_is_scipys():
    """An independent reference for the same [x, y, z, w] convention: scipy's Rotation, on rotations that
    pitch and roll as well as yaw (and on non-unit quaternions, which both normalise)."""
    from scipy.spatial.transform import Rotation

    q = np.random.default_rng(1).normal(size=(64, 4)) * 3.0
    expected = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(quat_to_matrix(q), expected, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(torch.from_numpy(q)).numpy(), expected, atol=1e-12)


def test_instruction_features_are_fresh_arrays_of_the_parsed_text():
    text = "There is a target at a yaw angle of -37.5 degrees from you, 120 meters away."
    ids, (values, mask) = instruction_features(text, 16, 256)
    np.testing.assert_array_equal(ids, tokenize(text, 16, 256))
    np.testing.assert_array_equal(values, numbers(text, K)[0])
    np.testing.assert_array_equal(mask, numbers(text, K)[1])
    assert values[:2].tolist() == [-37.5, 120.0] and ids.dtype == np.int64
    ids[:] = 0
    values[:] = 0.0
    again, (values_again, _) = instruction_features(text, 16, 256)  # the caller's edits do not stick
    np.testing.assert_array_equal(again, tokenize(text, 16, 256))
    assert values_again[:2].tolist() == [-37.5, 120.0]
    assert not np.array_equal(instruction_features(text, 12, 256)[0][:12], np.zeros(12))


def test_the_given_arrays_are_never_written_and_a_single_pose_owns_its_views():
    rng = np.random.default_rng(5)
    b, history = 6, 3
    past_depth = rng.integers(1, 256, (b, history, VIEWS, RES, RES), dtype=np.uint8)  # no zeros anywhere
    before = past_depth.copy()
    count = np.array([0, 1, 2, 3, 3, 1])
    obs = make_observations(
        rng.normal(size=(b, 3)),
        yaw_to_quat(rng.uniform(-3, 3, b)),
        rng.integers(0, 256, (b, VIEWS, RES, RES), dtype=np.uint8),
        rng.integers(0, 9, (b, VIEWS, RES, RES), dtype=np.uint8),
        rng.normal(size=(b, history, 3)),
        past_depth,
        count,
        np.zeros((b, LENGTH), np.int64),
        start_positions=np.zeros((b, 3)),
        start_quats=yaw_to_quat(np.zeros(b)),
        instruction_numbers=(np.zeros((b, K), np.float32), np.zeros((b, K), bool)),
    )
    np.testing.assert_array_equal(past_depth, before)  # the entries that are no past frames zeroed in a copy
    mask = obs[schema.HISTORY_MASK]
    assert (obs[schema.HISTORY_DEPTH][~mask] == 0).all()
    np.testing.assert_array_equal(obs[schema.HISTORY_DEPTH][mask], before[mask])
    # a dataset sample's views are its own, not views of the episode's arrays
    row = _random_rows(rng, 1, history, True)[0]
    one = _one(row, history)
    assert not np.shares_memory(one[schema.SEMANTIC], row["semantic"])
    assert not np.shares_memory(one[schema.HISTORY_DEPTH], row["past_depth"])
