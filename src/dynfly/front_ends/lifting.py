"""Depth views -> body-frame 3-D points (pinhole cameras of FOV 90, fixed mounting rotations).

Camera frame of every view: x along the optical axis, y to the image right (columns), z to the image bottom
(rows). Body frame: x forward, y right, z down. Mounting rotations (camera -> body, from
:data:`~dynfly.data.schema.VIEW_AXES`): front = identity, rear = yaw 180, left = yaw -90, right = yaw +90,
down = pitch -90 (optical axis along +z body, image top forward).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from dynfly.data import schema
from dynfly.errors import ConfigError

DEPTH_KINDS: tuple[str, ...] = ("planar", "perspective")


def view_rotations(views: tuple[str, ...] = schema.VIEWS) -> Tensor:
    """``[V, 3, 3]`` float32 rotations camera -> body of the named views: columns the cameras' axes
    (:data:`~dynfly.data.schema.VIEW_AXES`, whose rows they are)."""
    axes = torch.tensor([schema.VIEW_AXES[v] for v in views], dtype=torch.float32)
    return axes.transpose(1, 2).contiguous()


def pixel_rays(height: int, width: int, fov_deg: float = 90.0, kind: str = "planar") -> Tensor:
    """``[H, W, 3]`` camera-frame ray of each pixel centre, scaled so that ``point = depth * ray``.

    ``planar``: depth is the distance along the optical axis (ray x = 1); ``perspective``: depth is the distance
    along the ray (unit rays). Focal length ``f = (W / 2) / tan(fov / 2)`` in pixels for both axes.
    """
    if kind not in DEPTH_KINDS:
        raise ConfigError(f"front_end.depth_kind={kind!r}: unknown; known: {', '.join(DEPTH_KINDS)}")
    f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
    cols = (torch.arange(width, dtype=torch.float32) + 0.5 - width / 2.0) / f
    rows = (torch.arange(height, dtype=torch.float32) + 0.5 - height / 2.0) / f
    y, z = cols[None, :].expand(height, width), rows[:, None].expand(height, width)
    rays = torch.stack([torch.ones_like(y), y, z], dim=-1)
    if kind == "perspective":
        rays = rays / rays.norm(dim=-1, keepdim=True)
    return rays


def lift_depth(depth: Tensor, rotations: Tensor, kind: str = "planar", fov_deg: float = 90.0) -> Tensor:
    """Depth ``[B, V, H, W]`` metres -> body-frame points ``[B, V, H, W, 3]`` (``rotations`` ``[V', 3, 3]``, V <= V')."""
    v, h, w = depth.shape[-3:]
    rays = pixel_rays(h, w, fov_deg, kind).to(depth)  # [H, W, 3]
    cam = depth.unsqueeze(-1) * rays  # [B, V, H, W, 3]
    rot = rotations[:v].to(depth)  # [V, 3, 3]
    return torch.einsum("vij,bvhwj->bvhwi", rot, cam)
