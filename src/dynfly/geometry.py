"""Frame conversions between the world (NED) and a pose's body frame (x forward, y right, z down).

Quaternions are ``[x, y, z, w]`` (AirSim / OpenUAV order) and rotate body vectors into the world.
Every function takes numpy arrays or torch tensors with leading batch dimensions and returns the same kind.
"""

from __future__ import annotations

import math

import numpy as np
import torch

Array = np.ndarray | torch.Tensor


# The rotation's entries, row-major, as the textbook formula of the unit quaternion u = [x, y, z, w]: each combines
# two products u_a u_b + sign * u_c u_d, as 1 - 2 (...) on the diagonal and 2 (...) off it.
_X, _Y, _Z, _W = range(4)
_ENTRIES = (
    ((_Y, _Y), (_Z, _Z), 1.0), ((_X, _Y), (_Z, _W), -1.0), ((_X, _Z), (_Y, _W), 1.0),
    ((_X, _Y), (_Z, _W), 1.0), ((_X, _X), (_Z, _Z), 1.0), ((_Y, _Z), (_X, _W), -1.0),
    ((_X, _Z), (_Y, _W), -1.0), ((_Y, _Z), (_X, _W), 1.0), ((_X, _X), (_Y, _Y), 1.0),
)  # fmt: skip
# indices into the 16 products (u u^T).ravel()
_FIRST = np.array([4 * a + b for (a, b), _, _ in _ENTRIES])
_SECOND = np.array([4 * c + d for _, (c, d), _ in _ENTRIES])
_SIGN = np.array([sign for _, _, sign in _ENTRIES])
_DIAGONAL = np.eye(3, dtype=bool).ravel()


def quat_to_matrix(q: Array) -> Array:
    """``[..., 4]`` quaternion [x, y, z, w] -> ``[..., 3, 3]`` rotation body -> world (normalised first)."""
    if isinstance(q, torch.Tensor):
        return _quat_to_matrix_torch(q)
    unit = q / np.linalg.norm(q, axis=-1, keepdims=True)
    products = (unit[..., :, None] * unit[..., None, :]).reshape(*unit.shape[:-1], 16)
    inner = products[..., _FIRST] + products[..., _SECOND] * _SIGN.astype(unit.dtype)
    entries = np.where(_DIAGONAL, 1 - 2 * inner, 2 * inner)
    # C order, as matmul takes the same (BLAS) path for it as for any other freshly built matrix
    return np.ascontiguousarray(entries).reshape(*unit.shape[:-1], 3, 3)


def _quat_to_matrix_torch(q: torch.Tensor) -> torch.Tensor:
    unit = q / q.norm(dim=-1, keepdim=True)
    x, y, z, w = unit[..., 0], unit[..., 1], unit[..., 2], unit[..., 3]
    rows = [
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], dim=-1),
        torch.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], dim=-1),
        torch.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], dim=-1),
    ]
    return torch.stack(rows, dim=-2)


def yaw_to_quat(yaw: Array) -> Array:
    """Heading ``yaw`` (radians, about world z-down, 0 = north, +pi/2 = east) -> level quaternion [x, y, z, w]."""
    if isinstance(yaw, torch.Tensor):
        zeros = torch.zeros_like(yaw)
        return torch.stack([zeros, zeros, torch.sin(yaw / 2), torch.cos(yaw / 2)], dim=-1)
    yaw = np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(yaw)
    return np.stack([zeros, zeros, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def quat_to_yaw(q: Array) -> Array:
    """Heading (radians) of unit quaternion(s) [x, y, z, w] (ZYX Euler yaw; the form assumes |q| = 1)."""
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
    """Angle(s) wrapped to ``[-pi, pi)``."""
    return (angle + math.pi) % (2 * math.pi) - math.pi
