"""The goal fields of every sample: odometry since the first image frame and the numbers of the instruction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.data.episode import Episode, EpisodeDataset, make_observation, odometry
from dynfly.data.text import numbers, tokenize
from dynfly.geometry import yaw_to_quat


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("The target is at a yaw angle of 37.0 degrees from you.", [37.0]),
        ("turn -37.5 degrees, climb +2 m, then .5 km; 100 m more", [-37.5, 2.0, 0.5, 100.0]),
        ("at 1 2 3 4 5 6", [1.0, 2.0, 3.0, 4.0]),
        ("Town-3 is 12.5.", [3.0, 12.5]),  # a hyphen joining a word is no minus sign; a full stop no decimal
        ("no numbers here", []),
    ],
)
def test_numbers_in_order(text, values):
    got, mask = numbers(text, 4)
    assert got.dtype == np.float32 and mask.dtype == bool and got.shape == mask.shape == (4,)
    np.testing.assert_array_equal(mask, [i < len(values) for i in range(4)])
    np.testing.assert_allclose(got, values + [0.0] * (4 - len(values)))
    with pytest.raises(ValueError, match="k must be >= 0"):
        numbers(text, -1)


def test_odometry_by_hand():
    east = yaw_to_quat(np.array(math.pi / 2))
    # start facing east at the origin; 10 m north and 10 m east later, facing south
    got = odometry(np.array([10.0, 10.0, -8.0]), yaw_to_quat(np.array(math.pi)), np.zeros(3), east)
    np.testing.assert_allclose(
        got, [10.0, -10.0, -8.0, math.pi / 2], atol=1e-6
    )  # north = left of an east nose
    # the yaw change is wrapped: from 170 to -170 degrees is 20 degrees to the right
    q0, q1 = yaw_to_quat(np.radians(170.0)), yaw_to_quat(np.radians(-170.0))
    np.testing.assert_allclose(odometry(np.zeros(3), q1, np.zeros(3), q0)[3], math.radians(20.0), atol=1e-6)


def _turning_episode() -> Episode:
    """North 20 m (yaw 0), then east 20 m (yaw 90), log frames 1 m apart, an image every 5th."""
    north = np.stack([np.arange(21.0), np.zeros(21), np.full(21, -5.0)], axis=1)
    east = np.stack([np.full(20, 20.0), np.arange(1.0, 21.0), np.full(20, -5.0)], axis=1)
    ref = np.concatenate([north, east])
    yaw = np.where(np.arange(len(ref)) <= 20, 0.0, math.pi / 2)
    return Episode(
        episode_id="turn",
        map_name="Hand",
        instruction="The target is at a yaw angle of 45.0 degrees from you. A red car.",
        object_category="car",
        target_position=ref[-1],
        reference=ref,
        orientation=yaw_to_quat(yaw),
        image_index=np.arange(0, len(ref), 5),
    )


def test_samples_carry_odometry_and_instruction_numbers():
    ds = EpisodeDataset([_turning_episode()], horizon=7, history=4)
    first, turned = ds[0], ds[6]  # image frame 6 = log frame 30: 20 m north, 10 m east, facing east
    np.testing.assert_allclose(first[schema.ODOMETRY], [0, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(turned[schema.ODOMETRY], [20.0, 10.0, 0.0, math.pi / 2], atol=1e-6)
    for s in (first, turned):
        assert s[schema.ODOMETRY].dtype == np.float32
        np.testing.assert_allclose(s[schema.INSTRUCTION_NUMBERS], [45.0, 0, 0, 0])
        assert s[schema.INSTRUCTION_NUMBERS_MASK].tolist() == [True, False, False, False]


def test_make_observation_needs_the_start_pose():
    q = yaw_to_quat(np.array(0.0))
    args = (np.zeros(3), q, None, None, np.zeros((0, 3)), None, tokenize("go"), 4)
    with pytest.raises(TypeError, match="start_position"):
        make_observation(*args)  # type: ignore[call-arg]
    obs = make_observation(
        *args, start_position=np.array([0.0, -3.0, 0.0]), start_quat=q, instruction_numbers=numbers("go", 4)
    )
    np.testing.assert_allclose(obs[schema.ODOMETRY], [0.0, 3.0, 0.0, 0.0])
    assert not obs[schema.INSTRUCTION_NUMBERS_MASK].any()
