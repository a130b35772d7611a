"""A kinematic UAV: flies straight segments through world waypoints, yaws toward its horizontal motion, logs a
state about every metre and stops where a segment first touches a box or the ground (NED, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynfly.compiled import njit_cached
from dynfly.sim.raycast import MISS, segment_collisions

_MIN_HORIZONTAL = 1e-3  # metres of horizontal motion below which the heading is kept


@dataclass
class Flight:
    """The result of one step for B drones: end ``positions [B, 3]`` and ``yaw [B]`` (radians), the logged
    positions (start excluded, ~``spacing`` apart) of all drones in drone order, ``logged_points [P, 3]`` with
    ``logged_counts [B]`` per drone, and ``collided [B]`` / ``hit [B]`` (box row, ``raycast.GROUND`` or
    ``raycast.MISS``)."""

    positions: np.ndarray
    yaw: np.ndarray
    logged_points: np.ndarray
    logged_counts: np.ndarray
    collided: np.ndarray
    hit: np.ndarray

    @property
    def logged(self) -> list[np.ndarray]:
        """The logged positions of each drone, a ``[n_b, 3]`` array each."""
        return np.split(self.logged_points, np.cumsum(self.logged_counts)[:-1])


@njit_cached()
def _flight_kernel(positions, yaw, waypoints, frac, index, spacing, new_pos, new_yaw, collided, hit, counts):
    """One step of :func:`fly` once the segments' first contacts are known (``frac`` / ``index [B * k]`` of
    :func:`~dynfly.sim.raycast.segment_collisions`, segment after segment of drone after drone): fills the end
    poses ``new_pos [B, 3]`` / ``new_yaw [B]``, ``collided`` / ``hit [B]`` and ``counts [B]`` (logged points
    per drone) and returns the logged points ``[P, 3]``: of each flown segment, the points after its start up to
    and including its end, at most ``spacing`` apart (none for a hover); float64, libm's atan2."""
    n, k = waypoints.shape[0], waypoints.shape[1]
    ends = np.empty((n, k, 3))
    flown = np.zeros(n, np.int64)  # segments flown by each drone (up to and including a collision)
    pieces = np.zeros((n, k), np.int64)
    for b in range(n):
        new_pos[b], new_yaw[b], collided[b], hit[b] = positions[b], yaw[b], False, MISS
        start = positions[b]
        for j in range(k):
            end = waypoints[b, j]
            f = frac[b * k + j]
            if np.isfinite(f):  # stops at the contact point
                for a in range(3):
                    ends[b, j, a] = start[a] + f * (end[a] - start[a])
                collided[b], hit[b] = True, index[b * k + j]
            else:
                ends[b, j] = end
            dx, dy, dz = ends[b, j, 0] - start[0], ends[b, j, 1] - start[1], ends[b, j, 2] - start[2]
            if dx * dx + dy * dy > _MIN_HORIZONTAL**2:
                new_yaw[b] = math.atan2(dy, dx)
            length = math.sqrt((dx * dx + dy * dy) + dz * dz)
            if length >= 1e-9:
                pieces[b, j] = int(max(1.0, math.ceil(length / spacing - 1e-9)))
            new_pos[b] = ends[b, j]
            flown[b] = j + 1
            start = waypoints[b, j]
            if collided[b]:
                break
    total = 0
    for b in range(n):
        counts[b] = 0
        for j in range(flown[b]):
            counts[b] += pieces[b, j]
        total += counts[b]
    points = np.empty((total, 3))
    p = 0
    for b in range(n):
        for j in range(flown[b]):
            start = positions[b] if j == 0 else waypoints[b, j - 1]
            for piece in range(1, pieces[b, j] + 1):
                share = piece / pieces[b, j]
                for a in range(3):
                    points[p, a] = start[a] + share * (ends[b, j, a] - start[a])
                p += 1
    return points


def fly(
    positions: np.ndarray,
    yaw: np.ndarray,
    waypoints: np.ndarray,
    boxes: np.ndarray,
    radius: float = 0.5,
    spacing: float = 1.0,
) -> Flight:
    """Flies each drone from ``positions [B, 3]`` (heading ``yaw [B]``) through ``waypoints [B, k, 3]``
    (world) among ``boxes [M, 6]``; a drone touching a box or the ground (within ``radius``) stops at the
    contact point. The heading turns to the last flown segment with horizontal motion over
    ``_MIN_HORIZONTAL``. Logged points: every ``spacing`` metres (at most) along the flown segments."""
    positions = np.ascontiguousarray(positions, np.float64)
    waypoints = np.ascontiguousarray(waypoints, np.float64)
    n, k = waypoints.shape[:2]
    starts = np.concatenate([positions[:, None], waypoints], axis=1)[:, :-1]  # [B, k, 3]
    frac, index = segment_collisions(starts.reshape(-1, 3), waypoints.reshape(-1, 3), boxes, radius, group=k)
    new_pos, new_yaw = np.empty((n, 3)), np.empty(n)
    collided, hit, counts = np.empty(n, bool), np.empty(n, np.int64), np.empty(n, np.int64)
    points = _flight_kernel(
        positions,
        np.asarray(yaw, np.float64),
        waypoints,
        frac,
        index,
        float(spacing),
        new_pos,
        new_yaw,
        collided,
        hit,
        counts,
    )
    return Flight(new_pos, new_yaw, points, counts, collided, hit)
