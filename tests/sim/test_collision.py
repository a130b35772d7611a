"""Segment collisions against boxes and the ground, and the kinematic UAV stopping at the contact point."""

from __future__ import annotations

import numpy as np

from dynfly.sim.raycast import GROUND, MISS, segment_collisions
from dynfly.sim.uav import fly, subdivide

WALL = np.array([[20.0, -10.0, -30.0, 22.0, 10.0, 0.0]])


def test_segment_through_a_wall_hits_at_the_inflated_face():
    frac, idx = segment_collisions(
        np.array([[0.0, 0.0, -5.0]]), np.array([[40.0, 0.0, -5.0]]), WALL, radius=0.5
    )
    np.testing.assert_allclose(frac, [19.5 / 40.0], atol=1e-5)
    assert idx.tolist() == [0]


def test_segments_that_miss_or_graze():
    starts = np.array([[0.0, 11.0, -5.0], [0.0, 10.3, -5.0], [0.0, 0.0, -31.0], [0.0, 0.0, -5.0]])
    ends = np.array([[40.0, 11.0, -5.0], [40.0, 10.3, -5.0], [40.0, 0.0, -31.0], [10.0, 0.0, -5.0]])
    frac, idx = segment_collisions(starts, ends, WALL, radius=0.5)
    assert np.isinf(frac[0]) and idx[0] == MISS  # passes 1 m beside the wall
    np.testing.assert_allclose(frac[1], 19.5 / 40.0, atol=1e-5)  # 0.3 m beside: within the radius
    assert np.isinf(frac[2])  # 1 m over the roof, more than the radius
    assert np.isinf(frac[3])  # stops short of the wall


def test_ground_collision():
    frac, idx = segment_collisions(
        np.array([[0.0, 0.0, -2.0]]), np.array([[0.0, 0.0, 2.0]]), np.zeros((0, 6)), 0.5
    )
    np.testing.assert_allclose(frac, [1.5 / 4.0], atol=1e-6)
    assert idx.tolist() == [GROUND]


def test_uav_stops_at_the_wall_and_logs_every_metre():
    wp = np.array([[[5.0 * (k + 1), 0.0, -5.0] for k in range(5)]])
    flight = fly(np.array([[0.0, 0.0, -5.0]]), np.array([1.0]), wp, WALL, radius=0.5)
    assert flight.collided.tolist() == [True] and flight.hit.tolist() == [0]
    np.testing.assert_allclose(flight.positions[0], [19.5, 0.0, -5.0], atol=1e-4)
    steps = np.linalg.norm(np.diff(np.concatenate([[[0.0, 0.0, -5.0]], flight.logged[0]]), axis=0), axis=1)
    assert steps.max() <= 1.0 + 1e-9 and len(flight.logged[0]) == 20
    assert flight.yaw[0] == 0.0  # heading turned to the motion (north)


def test_uav_free_flight_yaw_and_hover():
    wp = np.array([[[0.0, 3.0, -5.0], [0.0, 3.0, -5.0], [0.0, 3.0, -7.0]]])
    flight = fly(np.array([[0.0, 0.0, -5.0]]), np.array([0.3]), wp, np.zeros((0, 6)))
    assert not flight.collided[0]
    np.testing.assert_allclose(flight.positions[0], [0.0, 3.0, -7.0])
    np.testing.assert_allclose(flight.yaw[0], np.pi / 2)  # east; the vertical segment keeps it
    assert len(flight.logged[0]) == 3 + 2  # 3 m east in 1 m pieces, no duplicate for the hover, 2 m up
    assert subdivide(np.zeros(3), np.zeros(3), 1.0).shape == (0, 3)
