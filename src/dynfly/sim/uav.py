"""A kinematic UAV: flies straight segments through world waypoints, yaws toward its horizontal motion, logs a
state about every metre and stops where a segment first touches a box or the ground (NED, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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


def subdivide_segments(starts: np.ndarray, ends: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along the segments ``starts [S, 3] -> ends [S, 3]``: of each, the points after its start up to
    and including its end, at most ``spacing`` apart (none where start == end). Returns ``points [P, 3]``
    (segment after segment) and ``counts [S]``."""
    delta = ends - starts
    length = np.linalg.norm(delta, axis=-1)
    pieces = np.maximum(1.0, np.ceil(length / spacing - 1e-9))
    counts = np.where(length < 1e-9, 0, pieces).astype(np.int64)
    segment = np.repeat(np.arange(len(starts)), counts)
    first = np.cumsum(counts) - counts  # index of each segment's first point
    piece = np.arange(len(segment)) - first[segment] + 1  # 1 .. counts within the segment
    points = starts[segment] + (piece / counts[segment])[:, None] * delta[segment]
    return points, counts


def _first_true(mask: np.ndarray) -> np.ndarray:
    """``[B]`` index of the first True of each row of ``mask [B, k]``; ``k`` where a row has none."""
    if mask.shape[1] == 0:
        return np.zeros(len(mask), np.int64)
    return np.where(mask.any(axis=1), mask.argmax(axis=1), mask.shape[1])


def _last_true(mask: np.ndarray) -> np.ndarray:
    """``[B]`` index of the last True of each row of ``mask [B, k]``; ``-1`` where a row has none."""
    return mask.shape[1] - 1 - _first_true(mask[:, ::-1])


def _headings(delta: np.ndarray, segment: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``[B]`` float64 heading ``atan2(dy, dx)`` of the motion ``delta [B, k, 3]`` of each drone's segment
    ``segment [B]``; ``fallback [B]`` where ``segment`` is -1. libm's atan2 per drone: numpy's SIMD arctan2
    differs from it in the last bit on some CPUs, which would make headings depend on the machine."""
    out = fallback.astype(np.float64)
    turned = np.flatnonzero(segment >= 0)
    out[turned] = [math.atan2(dy, dx) for dx, dy, _ in delta[turned, segment[turned]].tolist()]
    return out


def _stop_at_first_collision(
    starts: np.ndarray, ends: np.ndarray, boxes: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cuts each drone's path of segments ``starts -> ends [B, k, 3]`` at its first contact with a box or the
    ground: returns the segment ends (the contact point on the colliding segment), ``flown [B, k]`` (the
    segments up to and including that one), ``collided [B]`` and ``hit [B]`` (box row, ``raycast.GROUND`` or
    ``raycast.MISS``)."""
    b_count, k = starts.shape[:2]
    frac, idx = segment_collisions(starts.reshape(-1, 3), ends.reshape(-1, 3), boxes, radius)
    frac, idx = frac.reshape(b_count, k), idx.reshape(b_count, k)
    first_hit = _first_true(np.isfinite(frac))  # k: no collision
    collided = first_hit < k
    crashed = np.flatnonzero(collided)
    at = first_hit[crashed]
    a = starts[crashed, at]
    ends = ends.copy()
    ends[crashed, at] = a + frac[crashed, at][:, None] * (ends[crashed, at] - a)
    hit = np.full(b_count, MISS, np.int64)
    hit[crashed] = idx[crashed, at]
    flown = np.arange(k) < np.minimum(first_hit + 1, k)[:, None]
    return ends, flown, collided, hit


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
    ``_MIN_HORIZONTAL``."""
    path = np.concatenate([positions[:, None], waypoints], axis=1)  # [B, k + 1, 3]
    starts = path[:, :-1]
    ends, flown, collided, hit = _stop_at_first_collision(starts, path[:, 1:], boxes, radius)
    delta = ends - starts
    horizontal = flown & (delta[..., 0] * delta[..., 0] + delta[..., 1] * delta[..., 1] > _MIN_HORIZONTAL**2)
    new_yaw = _headings(delta, _last_true(horizontal), yaw)
    last = _last_true(flown)
    moved = np.flatnonzero(last >= 0)
    new_pos = positions.astype(np.float64)
    new_pos[moved] = ends[moved, last[moved]]
    points, counts = subdivide_segments(starts[flown], ends[flown], spacing)
    drone = np.nonzero(flown)[0]  # the drone of each flown segment, in drone order
    per_drone = np.bincount(drone, weights=counts, minlength=len(positions)).astype(np.int64)
    return Flight(new_pos, new_yaw, points, per_drone, collided, hit)
