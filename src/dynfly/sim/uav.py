"""A kinematic UAV: flies straight segments through world waypoints, yaws toward its horizontal motion, logs a
state every metre of flown path (as a simulator logging at a fixed rate at 1 m/s) and stops where a segment first
touches a box or the ground (NED, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynfly.compiled import njit_cached
from dynfly.sim.raycast import MISS, segment_collisions

_MIN_HORIZONTAL = 1e-3  # metres of horizontal motion below which the heading is kept
_LOG_SLACK = 1e-6  # metres: a log point due this far past a segment's end is logged at the end itself


@dataclass
class Flight:
    """The result of one step for B drones: end ``positions [B, 3]`` and ``yaw [B]`` (radians), the logged
    positions of all drones in drone order, ``logged_points [P, 3]`` with ``logged_counts [B]`` per drone (one
    every ``spacing`` metres of flown path), ``carry [B]``: the metres flown since each drone's last logged
    point (``[0, spacing)``, to hand to the next step), and ``collided [B]`` / ``hit [B]`` (box row,
    ``raycast.GROUND`` or ``raycast.MISS``)."""

    positions: np.ndarray
    yaw: np.ndarray
    logged_points: np.ndarray
    logged_counts: np.ndarray
    carry: np.ndarray
    collided: np.ndarray
    hit: np.ndarray

    @property
    def logged(self) -> list[np.ndarray]:
        """The logged positions of each drone, a ``[n_b, 3]`` array each."""
        return np.split(self.logged_points, np.cumsum(self.logged_counts)[:-1])


@njit_cached()
def _flight_kernel(
    positions, yaw, waypoints, frac, index, spacing, carry, new_pos, new_yaw, collided, hit, counts
):
    """One step of :func:`fly` once the segments' first contacts are known (``frac`` / ``index [B * k]`` of
    :func:`~dynfly.sim.raycast.segment_collisions`, segment after segment of drone after drone): fills the end
    poses ``new_pos [B, 3]`` / ``new_yaw [B]``, ``collided`` / ``hit [B]`` and ``counts [B]`` (logged points
    per drone), updates ``carry [B]`` (metres flown since the last logged point) and returns the logged points
    ``[P, 3]``: a point every ``spacing`` metres along the flown segments, the first ``spacing - carry`` in
    (none for a hover); float64, libm's atan2."""
    n, k = waypoints.shape[0], waypoints.shape[1]
    ends = np.empty((n, k, 3))
    lengths = np.zeros((n, k))
    firsts = np.zeros((n, k))  # metres into each segment of its first logged point
    pieces = np.zeros((n, k), np.int64)
    flown = np.zeros(n, np.int64)  # segments flown by each drone (up to and including a collision)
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
            first = spacing - carry[b]
            lengths[b, j], firsts[b, j] = length, first
            if length < 1e-9:  # a hover logs nothing
                pass
            elif length + _LOG_SLACK >= first:
                pieces[b, j] = math.floor((length + _LOG_SLACK - first) / spacing) + 1
                carry[b] = max(0.0, length - (first + (pieces[b, j] - 1) * spacing))
            else:
                carry[b] += length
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
            for piece in range(pieces[b, j]):
                share = min(1.0, (firsts[b, j] + piece * spacing) / lengths[b, j])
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
    carry: np.ndarray | None = None,
) -> Flight:
    """Flies each drone from ``positions [B, 3]`` (heading ``yaw [B]``) through ``waypoints [B, k, 3]``
    (world) among ``boxes [M, 6]``; a drone touching a box or the ground (within ``radius``) stops at the
    contact point. The heading turns to the last flown segment with horizontal motion over
    ``_MIN_HORIZONTAL``. Logged points: one every ``spacing`` metres of flown path, the first once
    ``spacing - carry`` metres are flown (``carry [B]``: metres since the last logged point, zeros if None;
    the next step takes ``Flight.carry``), so that the log's spacing does not depend on the waypoints'."""
    if not spacing > 0:
        raise ValueError(f"fly: spacing must be > 0 metres, got {spacing!r}")
    positions = np.ascontiguousarray(positions, np.float64)
    waypoints = np.ascontiguousarray(waypoints, np.float64)
    n, k = waypoints.shape[:2]
    starts = np.concatenate([positions[:, None], waypoints], axis=1)[:, :-1]  # [B, k, 3]
    frac, index = segment_collisions(starts.reshape(-1, 3), waypoints.reshape(-1, 3), boxes, radius, group=k)
    new_pos, new_yaw = np.empty((n, 3)), np.empty(n)
    collided, hit, counts = np.empty(n, bool), np.empty(n, np.int64), np.empty(n, np.int64)
    carry = np.zeros(n) if carry is None else np.array(carry, np.float64)  # a copy: updated in place
    if carry.shape != (n,) or not ((carry >= 0) & (carry < spacing)).all():
        raise ValueError(f"fly: carry must be [{n}] metres in [0, spacing={spacing}), got {carry!r}")
    points = _flight_kernel(
        positions,
        np.asarray(yaw, np.float64),
        waypoints,
        frac,
        index,
        float(spacing),
        carry,
        new_pos,
        new_yaw,
        collided,
        hit,
        counts,
    )
    return Flight(new_pos, new_yaw, points, counts, carry, collided, hit)
