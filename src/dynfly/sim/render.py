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

from dynfly.compiled import njit_cached
from dynfly.data import schema
from dynfly.geometry import quat_to_matrix
from dynfly.sim.raycast import GROUND, MISS, cast_rays, gather_candidates

SEMANTIC_GROUND, SEMANTIC_NONE = (
    schema.SEMANTIC_GROUND,
    schema.SEMANTIC_NONE,
)  # module globals: compile-time constants

#: camera axes (forward, right, down) in the body frame, in :data:`schema.VIEWS` order.
VIEW_AXES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "rear": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "left": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "down": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}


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


@njit_cached()
def in_frustum(rel_centre, radius, axes, far, out):  # pragma: no cover - compiled
    """Bool ``out [M]``: boxes whose bounding sphere (centre relative to the camera ``[M, 3]``, ``radius [M]``)
    meets the camera's FOV-90 frustum closer than ``far`` along its axis (conservative). ``axes [3, 3]``: rows
    forward, right, down (world). The side planes have normals ``(f +- s) / sqrt2``."""
    sqrt2 = np.float32(2**0.5)
    for m in range(rel_centre.shape[0]):
        x, y, z = rel_centre[m, 0], rel_centre[m, 1], rel_centre[m, 2]
        fwd = x * axes[0, 0] + y * axes[0, 1] + z * axes[0, 2]
        right = x * axes[1, 0] + y * axes[1, 1] + z * axes[1, 2]
        down = x * axes[2, 0] + y * axes[2, 1] + z * axes[2, 2]
        reach = fwd + radius[m] * sqrt2
        out[m] = (reach >= abs(right)) & (reach >= abs(down)) & (fwd >= -radius[m]) & (fwd - radius[m] <= far)


@njit_cached()
def _render_kernel(
    positions, rotations, view_axes, view_dirs, planar, boxes, classes, far, depth, semantic, hit
):  # pragma: no cover - compiled
    """Fills ``depth [P, V, R]`` (planar metres, ``far`` where nothing is closer), ``semantic [P, V, R]`` uint8
    and ``hit [P, V, R]`` (box row, GROUND, MISS) of the poses ``positions [P, 3]`` / ``rotations [P, 3, 3]``
    (body -> world) among ``boxes [M, 6]`` of classes ``classes [M]``; ``view_axes [V, 3, 3]`` and ``view_dirs
    [V, 3, R]`` in the body frame, ``planar [V, R]`` the rays' cosines to their camera axis; ground at z = 0."""
    n_boxes, n_rays = boxes.shape[0], view_dirs.shape[2]
    centre = np.empty((n_boxes, 3), np.float32)
    radius = np.empty(n_boxes, np.float32)
    for m in range(n_boxes):
        dx, dy, dz = boxes[m, 3] - boxes[m, 0], boxes[m, 4] - boxes[m, 1], boxes[m, 5] - boxes[m, 2]
        radius[m] = np.float32(0.5) * np.sqrt(dx * dx + dy * dy + dz * dz)
        for a in range(3):
            centre[m, a] = np.float32(0.5) * (boxes[m, a] + boxes[m, a + 3])
    rel_centre = np.empty((n_boxes, 3), np.float32)
    candidates = np.empty(n_boxes, np.bool_)
    rel, members = np.empty((n_boxes, 6), np.float32), np.empty(n_boxes, np.int64)
    axes, dirs = np.empty((3, 3), np.float32), np.empty((3, n_rays), np.float32)
    inv, best, slot = (
        np.empty((3, n_rays), np.float32),
        np.empty(n_rays, np.float32),
        np.empty(n_rays, np.int32),
    )
    t, idx = np.empty(n_rays, np.float32), np.empty(n_rays, np.int64)
    far32 = np.float32(far)
    for p in range(positions.shape[0]):
        ox, oy, oz = positions[p, 0], positions[p, 1], positions[p, 2]
        rot = rotations[p]
        for m in range(n_boxes):
            for a in range(3):
                rel_centre[m, a] = centre[m, a] - positions[p, a]
        for v in range(view_axes.shape[0]):
            for a in range(3):  # world axes of the view: axes[a, j] = sum_b view_axes[v, a, b] * rot[j, b]
                for j in range(3):
                    axes[a, j] = (
                        view_axes[v, a, 0] * rot[j, 0]
                        + view_axes[v, a, 1] * rot[j, 1]
                        + view_axes[v, a, 2] * rot[j, 2]
                    )
            for j in range(3):
                for r in range(n_rays):
                    dirs[j, r] = (
                        view_dirs[v, 0, r] * rot[j, 0]
                        + view_dirs[v, 1, r] * rot[j, 1]
                        + view_dirs[v, 2, r] * rot[j, 2]
                    )
            in_frustum(rel_centre, radius, axes, far32, candidates)
            k = gather_candidates(boxes, candidates, ox, oy, oz, rel, members)
            cast_rays(oz, dirs, rel, members, k, np.inf, 0.0, inv, best, slot, t, idx)
            for r in range(n_rays):
                z = t[r] * planar[v, r]
                if z <= far32:
                    depth[p, v, r], hit[p, v, r] = z, idx[r]
                    if idx[r] >= 0:
                        semantic[p, v, r] = classes[idx[r]]
                    else:
                        semantic[p, v, r] = SEMANTIC_GROUND if idx[r] == GROUND else 0
                else:
                    depth[p, v, r], semantic[p, v, r], hit[p, v, r] = far32, SEMANTIC_NONE, MISS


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
        dirs, planar = camera_rays(resolution)
        self.dirs = np.ascontiguousarray(dirs.numpy().transpose(0, 2, 1))  # [V, 3, R] body frame
        self.planar, self.axes = planar.numpy(), view_axes().numpy()

    @property
    def rays_per_pose(self) -> int:
        return len(schema.VIEWS) * self.resolution**2

    def render(
        self, positions: np.ndarray, quats: np.ndarray, boxes: np.ndarray, semantic: np.ndarray
    ) -> Views:
        """Views of the poses ``positions [P, 3]`` / ``quats [P, 4]`` (world) among ``boxes [M, 6]`` whose classes
        are ``semantic [M]``."""
        p_count, res = len(positions), self.resolution
        rays = (p_count, len(schema.VIEWS), res * res)
        depth, sem, hit = np.empty(rays, np.float32), np.empty(rays, np.uint8), np.empty(rays, np.int64)
        rot = quat_to_matrix(np.asarray(quats, np.float64)).astype(np.float32)  # [P, 3, 3] body -> world
        boxes = np.ascontiguousarray(boxes, np.float32).reshape(-1, 6)
        classes = np.ascontiguousarray(semantic, np.uint8).reshape(-1)
        _render_kernel(
            np.ascontiguousarray(positions, np.float32).reshape(-1, 3),
            rot,
            self.axes,
            self.dirs,
            self.planar,
            boxes,
            classes,
            self.far,
            depth,
            sem,
            hit,
        )
        shape = (p_count, len(schema.VIEWS), res, res)
        return Views(depth.reshape(shape), sem.reshape(shape), hit.reshape(shape))
