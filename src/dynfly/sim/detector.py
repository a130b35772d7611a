"""The stop signal: an ideal detector that fires when the target object is seen closer than the stop distance.

The target counts as seen from a pose when its box centre (the episode's ``target_position``) is closer than
``stop_distance`` (3-D, metres) and one of its sample points (box centre, a point just under its top face) lies
inside the front or the down camera's FOV-90 frustum with a line of sight that first enters the target's own box
(nothing else in between). This is a per-instance check on
exact rays, so it does not depend on the render resolution.
"""

from __future__ import annotations

import numpy as np

from dynfly.geometry import quat_to_matrix
from dynfly.sim.raycast import segment_collisions

_TOP_INSET = 0.1  # metres under the top face for the second sample point


def target_points(box: np.ndarray) -> np.ndarray:
    """``[..., 2, 3]`` the sample points (centre, top) of boxes ``[..., 6]``."""
    centre = 0.5 * (box[..., :3] + box[..., 3:])
    top = centre.copy()
    top[..., 2] = np.minimum(box[..., 2] + _TOP_INSET, centre[..., 2])
    return np.stack([centre, top], axis=-2)


def in_front_or_down(body: np.ndarray) -> np.ndarray:
    """Bool ``[...]``: body-frame points ``[..., 3]`` inside the front (+x) or down (+z) FOV-90 frustum."""
    x, y, z = body[..., 0], body[..., 1], body[..., 2]
    front = (x > 0) & (np.abs(y) <= x) & (np.abs(z) <= x)
    down = (z > 0) & (np.abs(x) <= z) & (np.abs(y) <= z)
    return front | down


def target_visible(
    positions: np.ndarray,
    quats: np.ndarray,
    target_index: np.ndarray,
    boxes: np.ndarray,
    stop_distance: float = 18.0,
) -> np.ndarray:
    """Bool ``[P]``: whether the detector fires at each pose.

    positions ``[P, 3]``, quats ``[P, 4]`` (world); target_index ``[P]`` row of each pose's target in ``boxes [M, 6]``.
    """
    positions = np.asarray(positions, np.float64)
    if len(positions) == 0:
        return np.zeros(0, bool)
    target_index = np.asarray(target_index, np.int64)
    points = target_points(np.asarray(boxes, np.float64)[target_index])  # [P, 2, 3]
    rel = points - positions[:, None, :]
    dist = np.linalg.norm(rel, axis=-1)  # [P, 2]
    body = np.einsum("pkj,pji->pki", rel, quat_to_matrix(np.asarray(quats, np.float64)))  # R^T rel
    candidate = (dist[:, :1] < stop_distance) & in_front_or_down(body)
    visible = np.zeros(candidate.shape, bool)
    rows, cols = np.nonzero(candidate)
    if len(rows):
        _, hit = segment_collisions(positions[rows], points[rows, cols], boxes)
        visible[rows, cols] = hit == target_index[rows]
    return visible.any(axis=1)
