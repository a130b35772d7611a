"""Segment collisions against boxes and the ground, and the kinematic UAV stopping at the contact point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynfly.sim.raycast import GROUND, MISS, segment_collisions
from dynfly.sim.uav import fly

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
    np.testing.assert_allclose(steps, 1.0, atol=1e-12)  # a point every metre, 1 to 19 m north
    assert len(flight.logged[0]) == 19
    np.testing.assert_allclose(flight.carry, [0.5], atol=1e-4)  # half a metre flown since the last point
    assert flight.yaw[0] == 0.0  # heading turned to the motion (north)


def test_uav_free_flight_yaw_and_hover():
    wp = np.array([[[0.0, 3.0, -5.0], [0.0, 3.0, -5.0], [0.0, 3.0, -7.0]]])
    flight = fly(np.array([[0.0, 0.0, -5.0]]), np.array([0.3]), wp, np.zeros((0, 6)))
    assert not flight.collided[0]
    np.testing.assert_allclose(flight.positions[0], [0.0, 3.0, -7.0])
    np.testing.assert_allclose(flight.yaw[0], np.pi / 2)  # east; the vertical segment keeps it
    assert len(flight.logged[0]) == 3 + 2  # 3 m east in 1 m pieces, no duplicate for the hover, 2 m up


def _fly_alone(position, yaw, waypoints, boxes, radius, spacing, carry=0.0):
    """One drone by brute force: segment by segment (each tested alone), stop at the first contact, heading
    from the last flown segment with more than a millimetre of horizontal motion (math.atan2), and a logged
    point wherever the metres flown since the last one (``carry`` at the start) reach ``spacing``, walked along
    each flown segment. Returns ``(position, heading, collided, hit, logged [m, 3], carry)``."""
    pos, heading, hit, logged = np.asarray(position, np.float64), float(yaw), MISS, []
    for end in waypoints:
        start = pos
        frac, idx = segment_collisions(start[None], end[None], boxes, radius)
        if np.isfinite(frac[0]):
            end, hit = start + frac[0] * (end - start), int(idx[0])
        d = end - start
        if d[0] ** 2 + d[1] ** 2 > 1e-3**2:
            heading = math.atan2(d[1], d[0])
        length = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if length >= 1e-9:
            walked = spacing - carry  # metres into this segment of the next logged point
            while walked <= length + 1e-6:
                logged.append(start + min(1.0, walked / length) * d)
                walked += spacing
            carry = max(0.0, length - (walked - spacing))
        pos = end
        if hit != MISS:
            break
    return pos, heading, hit != MISS, hit, np.array(logged).reshape(-1, 3), carry


def test_uav_flies_all_drones_as_one_by_one():
    rng = np.random.default_rng(0)
    boxes = np.concatenate([rng.uniform(0, 60, (12, 3)), np.zeros((12, 3))], axis=1)
    boxes[:, 2] = -rng.uniform(5, 25, 12)  # buildings standing on the ground (z = 0)
    boxes[:, 3:5] = boxes[:, :2] + rng.uniform(3, 10, (12, 2))
    kinds = {"collided": 0, "ground": 0, "hover": 0, "vertical": 0}
    for k, spacing in [(5, 1.0), (1, 0.5), (3, 2.0), (0, 1.0)]:
        b = 64
        start = np.concatenate([rng.uniform(0, 70, (b, 2)), rng.uniform(-30, -1, (b, 1))], axis=1)
        moves = rng.normal(0.0, 4.0, (b, k, 3))
        moves[rng.random((b, k)) < 0.15] = 0.0  # hovers
        moves[rng.random((b, k)) < 0.15, :2] = 0.0  # straight up or down
        waypoints = start[:, None] + np.cumsum(moves, axis=1)
        yaw = rng.uniform(-np.pi, np.pi, b)
        carries = rng.uniform(0.0, spacing, b) * (rng.random(b) < 0.5)  # half the drones start mid-metre
        flight = fly(start, yaw, waypoints, boxes, radius=0.5, spacing=spacing, carry=carries)
        for i in range(b):
            pos, heading, collided, hit, logged, carry = _fly_alone(
                start[i], yaw[i], waypoints[i], boxes, 0.5, spacing, carries[i]
            )
            np.testing.assert_array_equal(flight.positions[i], pos)
            assert flight.yaw[i] == heading
            assert flight.collided[i] == collided and flight.hit[i] == hit
            np.testing.assert_allclose(flight.logged[i], logged, rtol=0, atol=1e-12)
            np.testing.assert_allclose(flight.carry[i], carry, rtol=0, atol=1e-12)
            kinds["collided"] += collided
            kinds["ground"] += hit == GROUND
        kinds["hover"] += int((moves == 0).all(-1).sum())
        kinds["vertical"] += int(((moves[..., :2] == 0).all(-1) & (moves[..., 2] != 0)).sum())
        assert flight.logged_points.shape == (flight.logged_counts.sum(), 3)
    assert all(count > 3 for count in kinds.values()), kinds


def test_uav_fleet_flies_each_drone_as_alone():
    rng = np.random.default_rng(5)
    lo = np.column_stack([rng.uniform(0, 80, (25, 2)), -rng.uniform(5, 30, 25)])
    boxes = np.column_stack([lo, lo[:, :2] + rng.uniform(3, 10, (25, 2)), np.zeros(25)])
    n, k = 80, 4
    positions = np.column_stack([rng.uniform(0, 90, (n, 2)), -rng.uniform(1, 35, n)])
    waypoints = positions[:, None] + np.cumsum(rng.normal(size=(n, k, 3)) * [4.0, 4.0, 2.0], axis=1)
    waypoints[:5, 1:] = waypoints[:5, :1]  # hovering after the first waypoint
    waypoints[5:10] = positions[5:10, None] + [0.0, 0.0, 1.5] * np.arange(1, k + 1)[:, None]  # straight down
    yaw = rng.uniform(-np.pi, np.pi, n)
    flight = fly(positions, yaw, waypoints, boxes, radius=0.5, spacing=0.7)
    logged = flight.logged
    assert 10 < flight.collided.sum() < n and (flight.hit[~flight.collided] == MISS).all()
    for b in range(n):
        end, heading, _, hit, points, _ = _fly_alone(positions[b], yaw[b], waypoints[b], boxes, 0.5, 0.7)
        np.testing.assert_array_equal(flight.positions[b], end, err_msg=f"drone {b}")
        assert flight.yaw[b] == heading and flight.hit[b] == hit and flight.collided[b] == (hit != MISS), b
        np.testing.assert_allclose(logged[b], points, rtol=0, atol=1e-12, err_msg=f"drone {b}")
    assert (flight.yaw[5:10] == yaw[5:10]).all()  # vertical motion keeps the heading


def test_the_log_keeps_a_metre_whatever_the_waypoints_spacing():
    # 1.01 m and float32-rounded 1 m waypoints along a straight line, flown in three steps of 5: a point at every
    # whole metre of the path, never a half-metre piece of a segment a hair over 1 m
    for gap in (1.01, float(np.float32(1.0 + 3e-7)), 0.7):
        line = gap * np.arange(1, 16)[:, None] * np.array([[0.6, 0.8, 0.0]]) + [0.0, 0.0, -5.0]
        pos, carry, logged = np.array([[0.0, 0.0, -5.0]]), None, []
        for step in range(3):
            flight = fly(pos, np.zeros(1), line[None, 5 * step : 5 * step + 5], np.zeros((0, 6)), carry=carry)
            pos, carry = flight.positions, flight.carry
            logged.append(flight.logged[0])
        along = np.concatenate(logged) @ np.array([0.6, 0.8, 0.0])
        np.testing.assert_allclose(along, np.arange(1, len(along) + 1), atol=1e-9)
        assert len(along) == int(15 * gap + 1e-6)
        np.testing.assert_allclose(carry, [15 * gap - len(along)], atol=1e-9)


def test_fly_rejects_a_carry_outside_the_spacing():
    with pytest.raises(ValueError, match=r"carry must be \[1\] metres in \[0, spacing=1.0\)"):
        fly(np.zeros((1, 3)), np.zeros(1), np.ones((1, 2, 3)), np.zeros((0, 6)), carry=np.array([1.0]))
