"""The stop detector: distance, FOV and occlusion rules on hand-placed boxes."""

from __future__ import annotations

import numpy as np

from dynfly.geometry import yaw_to_quat
from dynfly.sim.detector import target_visible

TARGET = [10.0, -1.0, -2.0, 12.0, 1.0, 0.0]  # centre (11, 0, -1)


def visible(position, yaw, boxes, stop=18.0):
    boxes = np.asarray(boxes, np.float64)
    return bool(
        target_visible(np.array([position]), yaw_to_quat(np.array([yaw])), np.array([0]), boxes, stop)[0]
    )


def test_in_front_close_enough():
    assert visible([0.0, 0.0, -5.0], 0.0, [TARGET])
    assert not visible([0.0, 0.0, -5.0], 0.0, [TARGET], stop=11.0)  # centre is 11.7 m away
    assert not visible([-10.0, 0.0, -5.0], 0.0, [TARGET])  # 21.4 m: too far


def test_behind_or_beside_is_not_seen():
    assert not visible([0.0, 0.0, -5.0], np.pi, [TARGET])
    assert not visible([0.0, 0.0, -5.0], np.pi / 2, [TARGET])


def test_seen_straight_down_by_the_down_view():
    assert visible([11.0, 0.0, -12.0], np.pi / 2, [TARGET])  # facing east, target right below


def test_occluded_by_a_wall():
    wall = [5.0, -5.0, -20.0, 6.0, 5.0, 0.0]
    assert not visible([0.0, 0.0, -5.0], 0.0, [TARGET, wall])
    assert visible(
        [0.0, 0.0, -25.0], 0.0, [TARGET, [5.0, -5.0, -4.0, 6.0, 5.0, 0.0]], stop=30.0
    )  # over a low wall


def test_a_wall_that_hides_the_centre_leaves_the_top_face_in_sight():
    """The detector also looks at a point just under the target's top face: a wall reaching 1.4 m hides the
    centre (1 m up) from 1.5 m up, but not the top (2 m)."""
    low_wall = [5.0, -5.0, -1.4, 6.0, 5.0, 0.0]
    assert visible([0.0, 0.0, -1.5], 0.0, [TARGET, low_wall])
    assert not visible(
        [0.0, 0.0, -1.5], 0.0, [TARGET, [5.0, -5.0, -2.5, 6.0, 5.0, 0.0]]
    )  # taller than the target
