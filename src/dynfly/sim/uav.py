"""A kinematic UAV: flies straight segments through world waypoints, yaws toward its horizontal motion, logs a
state about every metre and stops where a segment first touches a box or the ground (NED, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynfly.sim.raycast import segment_collisions

_MIN_HORIZONTAL = 1e-3  # metres of horizontal motion below which the heading is kept


@dataclass
class Flight:
    """The result of one step for B drones: end ``positions [B, 3]`` and ``yaw [B]`` (radians), the ``logged``
    positions (a ``[n_b, 3]`` array each, start excluded, ~``spacing`` apart), and ``collided [B]`` / ``hit [B]``
    (box row, ``raycast.GROUND`` or ``raycast.MISS``)."""

    positions: np.ndarray
    yaw: np.ndarray
    logged: list[np.ndarray]
    collided: np.ndarray
    hit: np.ndarray


def subdivide(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """``[n, 3]`` points after ``a`` up to and including ``b``, at most ``spacing`` apart (empty if a == b)."""
    length = float(np.linalg.norm(b - a))
    if length < 1e-9:
        return np.zeros((0, 3))
    n = max(1, math.ceil(length / spacing - 1e-9))
    return a[None] + (np.arange(1, n + 1) / n)[:, None] * (b - a)[None]


def fly(
    positions: np.ndarray,
    yaw: np.ndarray,
    waypoints: np.ndarray,
    boxes: np.ndarray,
    radius: float = 0.5,
    spacing: float = 1.0,
) -> Flight:
    """Flies each drone from ``positions [B, 3]`` (heading ``yaw [B]``) through ``waypoints [B, k, 3]`` (world)
    among ``boxes [M, 6]``; a drone touching a box or the ground (within ``radius``) stops at the contact point."""
    b_count, k = waypoints.shape[:2]
    path = np.concatenate([positions[:, None], waypoints], axis=1)  # [B, k + 1, 3]
    starts, ends = path[:, :-1].reshape(-1, 3), path[:, 1:].reshape(-1, 3)
    frac, idx = segment_collisions(starts, ends, boxes, radius)
    frac, idx = frac.reshape(b_count, k), idx.reshape(b_count, k)
    new_pos, new_yaw = positions.astype(np.float64).copy(), yaw.astype(np.float64).copy()
    collided = np.zeros(b_count, bool)
    hit = np.full(b_count, -1, np.int64)
    logged = []
    for i in range(b_count):
        pts = []
        for j in range(k):
            a, b = path[i, j], path[i, j + 1]
            if np.isfinite(frac[i, j]):
                b = a + frac[i, j] * (b - a)
                collided[i], hit[i] = True, idx[i, j]
            d = b - a
            if d[0] * d[0] + d[1] * d[1] > _MIN_HORIZONTAL**2:
                new_yaw[i] = math.atan2(d[1], d[0])
            pts.append(subdivide(a, b, spacing))
            new_pos[i] = b
            if collided[i]:
                break
        logged.append(np.concatenate(pts) if pts else np.zeros((0, 3)))
    return Flight(new_pos, new_yaw, logged, collided, hit)
