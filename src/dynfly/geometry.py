"""Frame conversions between the world (NED) and a pose's body frame (x forward, y right, z down).

Quaternions are ``[x, y, z, w]`` (AirSim / OpenUAV order) and rotate body vectors into the world.
Every function takes numpy arrays or torch tensors with leading batch dimensions and returns the same kind.
"""

from __future__ import annotations

import math

import numpy as np
import torch

Array = np.ndarray | torch.Tensor


def _stack(parts: list, like: Array) -> Array:
    if isinstance(like, torch.Tensor):
        return torch.stack(parts, dim=-1)
    return np.stack(parts, axis=-1)


def quat_to_matrix(q: Array) -> Array:
    """``[..., 4]`` quaternion [x, y, z, w] -> ``[..., 3, 3]`` rotation body -> world (normalised first)."""
    norm = (
        q.norm(dim=-1, keepdim=True)
        if isinstance(q, torch.Tensor)
        else np.linalg.norm(q, axis=-1, keepdims=True)
    )
    x, y, z, w = (q / norm)[..., 0], (q / norm)[..., 1], (q / norm)[..., 2], (q / norm)[..., 3]
    rows = [
        _stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], q),
        _stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], q),
        _stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], q),
    ]
    if isinstance(q, torch.Tensor):
        return torch.stack(rows, dim=-2)
    return np.stack(rows, axis=-2)


def yaw_to_quat(yaw: Array) -> Array:
    """Heading ``yaw`` (radians, about world z-down, 0 = north, +pi/2 = east) -> level quaternion [x, y, z, w]."""
    if isinstance(yaw, torch.Tensor):
        zeros = torch.zeros_like(yaw)
        return torch.stack([zeros, zeros, torch.sin(yaw / 2), torch.cos(yaw / 2)], dim=-1)
    yaw = np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(yaw)
    return np.stack([zeros, zeros, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def quat_to_yaw(q: Array) -> Array:
    """Heading (radians) of quaternion(s) [x, y, z, w] (ZYX Euler yaw)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    if isinstance(q, torch.Tensor):
        return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def world_to_body(points: Array, position: Array, quat: Array) -> Array:
    """World points ``[..., N, 3]`` -> body frame of the pose (``position [..., 3]``, ``quat [..., 4]``)."""
    rot = quat_to_matrix(quat)  # [..., 3, 3] body -> world
    rel = points - position[..., None, :]
    # p_body = R^T (p_world - position); as row vectors: rel @ R
    return rel @ rot


def body_to_world(points: Array, position: Array, quat: Array) -> Array:
    """Body-frame points ``[..., N, 3]`` of the pose -> world frame (inverse of :func:`world_to_body`)."""
    rot = quat_to_matrix(quat)
    transposed = rot.transpose(-1, -2) if isinstance(rot, torch.Tensor) else np.swapaxes(rot, -1, -2)
    return points @ transposed + position[..., None, :]


def wrap_angle(angle: Array) -> Array:
    """Angle(s) wrapped to ``(-pi, pi]``."""
    return (angle + math.pi) % (2 * math.pi) - math.pi
