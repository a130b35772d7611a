"""Vectorised ray / segment tests against axis-aligned boxes and the ground plane ``z = 0`` (NED, z down).

Boxes are ``[M, 6]`` ``[xmin, ymin, zmin, xmax, ymax, zmax]`` (world, metres). Every test works on a batch of
origins, each with its own list of candidate boxes (``[C, K]`` indices into the boxes, ``-1`` padding) so that far
boxes are culled before the ``[C, R, K]`` slab test. Hit indices: a box row ``>= 0``, :data:`GROUND`, or :data:`MISS`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch

MISS = -1
GROUND = -2
_EPS = 1e-9
_CHUNK_ELEMENTS = 1 << 16  # C * R * K slab tests per chunk: float32 temporaries of 256 KB stay in cache


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Runs torch ops on one intra-op thread, restoring the setting after: the slab tests are chains of
    memory-bound element-wise kernels that gain little from threads and lose several-fold on shared cores."""
    before = torch.get_num_threads()
    if before == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def as_tensor(x: np.ndarray | torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    return x.to(dtype) if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x), dtype=dtype)


def pack_candidates(mask: torch.Tensor) -> torch.Tensor:
    """Bool ``[C, M]`` (box m is a candidate of origin c) -> ``[C, K]`` int64 box indices, ``-1`` padded, K = max count."""
    if mask.shape[1] == 0:
        return torch.full((mask.shape[0], 0), -1, dtype=torch.int64)
    k = int(mask.sum(1).max()) if mask.numel() else 0
    order = torch.sort(mask.to(torch.int8), dim=1, descending=True, stable=True).indices[:, :k]
    return torch.where(torch.gather(mask, 1, order), order, torch.full_like(order, -1))


def box_distance(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """``[C, M]`` Euclidean distance from each point ``[C, 3]`` to each box ``[M, 6]`` (0 inside)."""
    lo, hi = boxes[None, :, :3], boxes[None, :, 3:]
    p = points[:, None, :]
    gap = torch.clamp(torch.maximum(lo - p, p - hi), min=0.0)
    return gap.norm(dim=-1)


def cull_sphere(points: torch.Tensor, radius: torch.Tensor | float, boxes: torch.Tensor) -> torch.Tensor:
    """Candidates ``[C, K]``: the boxes within ``radius`` (scalar or ``[C]``) of each point ``[C, 3]``."""
    radius = torch.as_tensor(radius, dtype=points.dtype)
    if radius.ndim == 1:
        radius = radius[:, None]
    return pack_candidates(box_distance(points, boxes) <= radius)


def _slab_chunk(origins, dirs, boxes, candidates, t_max, ground):
    c, r, _ = dirs.shape
    safe = torch.where(dirs.abs() < _EPS, torch.full_like(dirs, _EPS), dirs)
    inv = 1.0 / safe  # [C, R, 3]
    t_best = torch.full((c, r), float("inf"), dtype=dirs.dtype)
    idx_best = torch.full((c, r), MISS, dtype=torch.int64)
    if candidates.shape[1] > 0:
        valid = candidates >= 0  # [C, K]
        sel = boxes[candidates.clamp(min=0)]  # [C, K, 6]
        lo = sel[..., :3] - origins[:, None, :]  # [C, K, 3], origin-relative
        hi = sel[..., 3:] - origins[:, None, :]
        t_near = t_far = None
        for axis in range(3):  # per-axis slabs on [C, R, K] (cheaper than reducing a trailing dim of 3)
            inv_a = inv[:, :, axis, None]
            t1, t2 = lo[:, None, :, axis] * inv_a, hi[:, None, :, axis] * inv_a
            near, far = torch.minimum(t1, t2), torch.maximum(t1, t2)
            t_near = near if t_near is None else torch.maximum(t_near, near, out=t_near)
            t_far = far if t_far is None else torch.minimum(t_far, far, out=t_far)
        t_near = t_near.clamp_(min=0.0)
        miss = (t_far < t_near) | ~valid[:, None, :]
        t_best, k_best = t_near.masked_fill_(miss, float("inf")).min(-1)
        idx_best = torch.where(torch.isfinite(t_best), torch.gather(candidates, 1, k_best), idx_best)
    if ground is not None:
        dz = dirs[..., 2]
        t_g = (ground - origins[:, 2:3]) / torch.where(dz > _EPS, dz, torch.ones_like(dz))
        t_g = torch.where(dz > _EPS, t_g.clamp(min=0.0), torch.full_like(t_g, float("inf")))
        t_g = torch.where(
            origins[:, 2:3] >= ground, torch.zeros_like(t_g), t_g
        )  # starts at / below the ground
        closer = t_g < t_best
        t_best = torch.where(closer, t_g, t_best)
        idx_best = torch.where(closer, torch.full_like(idx_best, GROUND), idx_best)
    beyond = t_best > t_max
    t_best = torch.where(beyond, torch.full_like(t_best, float("inf")), t_best)
    idx_best = torch.where(beyond, torch.full_like(idx_best, MISS), idx_best)
    return t_best, idx_best


def first_hits(
    origins: torch.Tensor,
    dirs: torch.Tensor,
    boxes: torch.Tensor,
    candidates: torch.Tensor,
    t_max: float = float("inf"),
    ground: float | None = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """First intersection along each ray ``origin + t * dir``, ``t >= 0``.

    origins ``[C, 3]``, dirs ``[C, R, 3]`` (any length: t is in units of the direction vector), boxes ``[M, 6]``,
    candidates ``[C, K]``; ``ground``: the plane ``z = ground`` also stops rays (None: no ground).
    Returns ``t [C, R]`` (inf where nothing is hit within ``t_max``) and ``index [C, R]`` (box row, GROUND, MISS).
    A ray starting inside a box hits it at ``t = 0``.
    """
    c, r, _ = dirs.shape
    t_out = torch.empty((c, r), dtype=dirs.dtype)
    idx_out = torch.empty((c, r), dtype=torch.int64)
    counts = (candidates >= 0).sum(1)
    order = torch.argsort(counts, descending=True)  # chunks of similar candidate counts pad little
    s = 0
    while s < c:
        k = max(1, int(counts[order[s]]))
        rows = order[s : s + max(1, _CHUNK_ELEMENTS // (r * k))]
        t, i = _slab_chunk(origins[rows], dirs[rows], boxes, candidates[rows, :k], t_max, ground)
        t_out[rows], idx_out[rows] = t, i
        s += len(rows)
    return t_out, idx_out


def segment_collisions(
    starts: np.ndarray | torch.Tensor,
    ends: np.ndarray | torch.Tensor,
    boxes: np.ndarray | torch.Tensor,
    radius: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Where each straight segment ``start -> end`` (``[N, 3]`` world) first comes within ``radius`` of a box or
    of the ground (boxes inflated by ``radius``, ground raised to ``z = -radius``).

    Returns ``fraction [N]`` float64 in ``[0, 1]`` along the segment (inf: no collision) and ``index [N]``
    (box row, GROUND, MISS).
    """
    a, b = as_tensor(starts), as_tensor(ends)
    boxes_t = as_tensor(boxes)
    if len(a) == 0:
        return np.zeros(0), np.zeros(0, np.int64)
    with single_thread():
        grown = boxes_t + torch.tensor(
            [-radius, -radius, -radius, radius, radius, radius], dtype=boxes_t.dtype
        )
        d = b - a
        mid = 0.5 * (a + b)
        cand = cull_sphere(mid, 0.5 * d.norm(dim=-1) + 1e-3, grown)
        t, idx = first_hits(a, d[:, None, :], grown, cand, t_max=1.0, ground=-radius)
    return t[:, 0].double().numpy(), idx[:, 0].numpy()
