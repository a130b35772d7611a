"""Multi-view depth and semantic sensors by batched ray casting (five FOV-90 pinhole cameras per pose).

Camera axes in the body frame (x forward, y right, z down); image rows go down, columns go right:

============  ===========  ===========  ===========
view          looks along  image right  image down
============  ===========  ===========  ===========
front         +x           +y           +z
rear          -x           -y           +z
left          -y           +x           +z
right         +y           -x           +z
down          +z           +y           -x (image top = forward)
============  ===========  ===========  ===========

Depth is planar (distance along the camera axis, like a z-buffer), metres, clipped at ``schema.DEPTH_MAX``; a pixel
with nothing within that range has depth ``DEPTH_MAX`` and class ``SEMANTIC_NONE``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dynfly.data import schema
from dynfly.geometry import quat_to_matrix
from dynfly.sim.raycast import GROUND, MISS, as_tensor, first_hits, pack_candidates, single_thread

#: camera axes (forward, right, down) in the body frame, in :data:`schema.VIEWS` order.
VIEW_AXES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "rear": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "left": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "down": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}
_POSES_PER_CHUNK = 256


def view_axes() -> torch.Tensor:
    """``[V, 3, 3]``: rows forward, right, down of each view, body frame."""
    return torch.tensor([VIEW_AXES[v] for v in schema.VIEWS], dtype=torch.float32)


def camera_rays(height: int, width: int | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit ray directions ``[V, H*W, 3]`` (body frame, row-major pixels) and planar factors ``[V, H*W]``
    (cosine to the camera axis: planar depth = ray distance * factor). FOV 90 in both image axes."""
    width = width or height
    u = (torch.arange(width, dtype=torch.float32) + 0.5) / width * 2 - 1  # tan of the column angle
    v = (torch.arange(height, dtype=torch.float32) + 0.5) / height * 2 - 1
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    cam = torch.stack([torch.ones_like(uu), uu, vv], dim=-1).reshape(-1, 3)  # (forward, right, down) coords
    norm = cam.norm(dim=-1, keepdim=True)
    dirs = (cam / norm) @ view_axes()  # [V, R, 3]: sum_k cam_k * axis_k
    return dirs, (1.0 / norm[:, 0]).expand(len(schema.VIEWS), -1).contiguous()


def frustum_candidates(
    origins: torch.Tensor, axes_world: torch.Tensor, boxes: torch.Tensor, far: float
) -> torch.Tensor:
    """Candidates ``[C, K]`` of each camera (origin ``[C, 3]``, world axes ``[C, 3, 3]``): boxes whose bounding
    sphere meets the FOV-90 frustum closer than ``far`` along the axis (conservative)."""
    centre = 0.5 * (boxes[:, :3] + boxes[:, 3:])
    radius = 0.5 * (boxes[:, 3:] - boxes[:, :3]).norm(dim=-1)
    rel = centre[None] - origins[:, None]  # [C, M, 3]
    proj = torch.einsum("cmj,caj->cma", rel, axes_world)  # (forward, right, down) coordinates
    fwd, side = proj[..., 0], proj[..., 1:]
    slack = radius[None] * 2**0.5  # plane normals (f +- r)/sqrt2: distance*sqrt2 >= -r*sqrt2
    inside = (
        ((fwd + slack)[..., None] >= side.abs()).all(-1)
        & (fwd >= -radius[None])
        & (fwd - radius[None] <= far)
    )
    return pack_candidates(inside)


@dataclass
class Views:
    """Rendered views of P poses: depth ``[P, V, H, W]`` float32 metres, semantic ``[P, V, H, W]`` uint8,
    hit ``[P, V, H, W]`` int64 (box row, ``raycast.GROUND`` or ``raycast.MISS``)."""

    depth: np.ndarray
    semantic: np.ndarray
    hit: np.ndarray

    def depth_uint8(self) -> np.ndarray:
        return depth_to_uint8(self.depth)


def depth_to_uint8(depth: np.ndarray) -> np.ndarray:
    """Metres -> OpenUAV's uint8 (``round(metres * 2.55)`` after clipping at ``DEPTH_MAX``)."""
    clipped = np.clip(depth, 0.0, schema.DEPTH_MAX)
    return np.round(clipped * schema.DEPTH_UINT8_SCALE).astype(np.uint8)


class Renderer:
    """Renders the five views of many poses in one call against one city's boxes.

    ``resolution``: H = W pixels per view (OpenUAV stores 256; the embedded default is 16).
    """

    def __init__(self, resolution: int = 16, far: float = schema.DEPTH_MAX) -> None:
        if resolution < 1:
            raise ValueError(f"render resolution must be >= 1, got {resolution}")
        self.resolution, self.far = resolution, far
        self.dirs, self.planar = camera_rays(resolution)
        self.axes = view_axes()

    @property
    def rays_per_pose(self) -> int:
        return len(schema.VIEWS) * self.resolution**2

    def render(
        self, positions: np.ndarray, quats: np.ndarray, boxes: np.ndarray, semantic: np.ndarray
    ) -> Views:
        """Views of the poses ``positions [P, 3]`` / ``quats [P, 4]`` (world) among ``boxes [M, 6]`` whose classes
        are ``semantic [M]``."""
        with single_thread():
            return self._render(positions, quats, boxes, semantic)

    def _render(
        self, positions: np.ndarray, quats: np.ndarray, boxes: np.ndarray, semantic: np.ndarray
    ) -> Views:
        p_count, v_count, res = len(positions), len(schema.VIEWS), self.resolution
        depth = np.empty((p_count, v_count, res, res), np.float32)
        sem = np.empty((p_count, v_count, res, res), np.uint8)
        hit = np.empty((p_count, v_count, res, res), np.int64)
        boxes_t = as_tensor(boxes)
        classes = torch.as_tensor(np.asarray(semantic, np.int64))
        for s in range(0, p_count, _POSES_PER_CHUNK):
            pos = as_tensor(positions[s : s + _POSES_PER_CHUNK])
            rot = as_tensor(
                quat_to_matrix(np.asarray(quats[s : s + _POSES_PER_CHUNK], np.float64))
            )  # [P, 3, 3]
            n = len(pos)
            axes_world = torch.einsum("vab,pjb->pvaj", self.axes, rot).reshape(n * v_count, 3, 3)
            origins = pos.repeat_interleave(v_count, dim=0)  # [C, 3], C = P * V
            dirs = torch.einsum("vrb,pjb->pvrj", self.dirs, rot).reshape(n * v_count, -1, 3)
            cand = frustum_candidates(origins, axes_world, boxes_t, self.far)
            t, idx = first_hits(origins, dirs, boxes_t, cand, t_max=float("inf"), ground=0.0)
            planar = t * self.planar.repeat(n, 1)
            far = ~(planar <= self.far)
            cls = torch.where(idx >= 0, classes[idx.clamp(min=0)], torch.zeros_like(idx))
            cls = torch.where(idx == GROUND, torch.full_like(cls, schema.SEMANTIC_GROUND), cls)
            cls = torch.where(far, torch.full_like(cls, schema.SEMANTIC_NONE), cls)
            idx = torch.where(far, torch.full_like(idx, MISS), idx)
            shape = (n, v_count, res, res)
            depth[s : s + n] = (
                torch.where(far, torch.full_like(planar, self.far), planar).reshape(shape).numpy()
            )
            sem[s : s + n] = cls.reshape(shape).numpy().astype(np.uint8)
            hit[s : s + n] = idx.reshape(shape).numpy()
        return Views(depth, sem, hit)
