"""Ray / segment tests against axis-aligned boxes and the ground plane ``z = 0`` (NED, z down), compiled.

Boxes are ``[M, 6]`` ``[xmin, ymin, zmin, xmax, ymax, zmax]`` (world, metres). Each origin's rays are tested only
against its candidate boxes (far ones culled first: by frustum in the renderer, by distance for segments); the slab
tests are compiled, in float32 with the operation order of the textbook slab test (no fused or reassociated
arithmetic, so results do not depend on the machine's SIMD width).
Hit indices: a box row ``>= 0``, :data:`GROUND`, or :data:`MISS`.
"""

from __future__ import annotations

import numpy as np

from dynfly.compiled import njit_cached

MISS = -1
GROUND = -2
NO_SLOT, GROUND_SLOT = -1, -2  # per-ray state of the slab loop: no hit yet / the ground; >= 0: a candidate
_EPS = 1e-9


def box_distance(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """``[C, M]`` Euclidean distance from each point ``[C, 3]`` to each box ``[M, 6]`` (0 inside)."""
    p = np.asarray(points, np.float32)[:, None, :]
    b = np.asarray(boxes, np.float32).reshape(-1, 6)[None]
    gap = np.maximum(np.maximum(b[..., :3] - p, p - b[..., 3:]), np.float32(0.0))
    return np.linalg.norm(gap, axis=-1)


@njit_cached(inline="always")
def ground_first(oz, ground, dirs, inv, best, slot):  # pragma: no cover - compiled
    """Starts the first-hit search of the rays ``dirs [3, R]`` (float32, world) from height ``oz``: fills ``inv
    [3, R]`` with the reciprocal directions (``1 / eps`` for a component under ``eps``) and ``best [R]`` /
    ``slot [R]`` with the ground plane ``z = ground`` as the first candidate (``GROUND_SLOT``, distance 0 from
    at or below it, inf / ``NO_SLOT`` for a ray that never reaches it)."""
    eps, zero, one, inf = np.float32(_EPS), np.float32(0.0), np.float32(1.0), np.float32(np.inf)
    n_rays = dirs.shape[1]
    for a in range(3):
        for r in range(n_rays):
            d = dirs[a, r]
            inv[a, r] = one / (eps if abs(d) < eps else d)
    for r in range(n_rays):
        dz = dirs[2, r]
        t_g = max((ground - oz) / dz, zero) if dz > eps else inf
        t_g = zero if oz >= ground else t_g  # starts at / below the ground
        on_ground = t_g < inf
        best[r] = t_g if on_ground else inf
        slot[r] = GROUND_SLOT if on_ground else NO_SLOT


@njit_cached(inline="always")
def slab_update(lx, ly, lz, hx, hy, hz, label, inv_x, inv_y, inv_z, best, slot, n_rays):  # pragma: no cover
    """One box (bounds ``lx ly lz hx hy hz`` relative to the rays' origin) against the first ``n_rays`` rays (reciprocal
    directions ``inv_x / inv_y / inv_z``): where the box is hit closer than ``best`` (or as close as the ground),
    its distance goes to ``best`` and ``label`` to ``slot``. No loop-carried dependency: vectorised over rays."""
    zero = np.float32(0.0)
    for r in range(n_rays):
        t1, t2 = lx * inv_x[r], hx * inv_x[r]
        near, far = min(t1, t2), max(t1, t2)
        t1, t2 = ly * inv_y[r], hy * inv_y[r]
        near, far = max(near, min(t1, t2)), min(far, max(t1, t2))
        t1, t2 = lz * inv_z[r], hz * inv_z[r]
        near, far = max(near, min(t1, t2)), min(far, max(t1, t2))
        near = max(near, zero)
        b, s = best[r], slot[r]
        closer = (far >= near) & ((near < b) | ((near == b) & (s == GROUND_SLOT)))
        best[r] = near if closer else b
        slot[r] = label if closer else s


@njit_cached()
def cast_rays(
    oz, dirs, rel, members, k, t_max, ground, inv, best, slot, t_out, idx_out
):  # pragma: no cover - compiled
    """First hits of the rays ``dirs [3, R]`` (float32, world, structure of arrays) from one origin (height
    ``oz``) among the ``k`` candidate boxes (bounds relative to the origin ``rel [k, 6]``, rows ``members``)
    and the ground plane ``z = ground``, nothing beyond ``t_max``; fills ``t_out [R]`` / ``idx_out [R]``.
    ``inv [3, R]``, ``best [R]`` float32 and ``slot [R]`` int32 are scratch. A ray starting inside a box hits
    it at ``t = 0``."""
    n_rays = dirs.shape[1]
    ground_first(oz, np.float32(ground), dirs, inv, best, slot)
    inv_x, inv_y, inv_z = inv[0], inv[1], inv[2]
    for j in range(k):
        lx, ly, lz, hx, hy, hz = rel[j, 0], rel[j, 1], rel[j, 2], rel[j, 3], rel[j, 4], rel[j, 5]
        slab_update(lx, ly, lz, hx, hy, hz, np.int32(j), inv_x, inv_y, inv_z, best, slot, n_rays)
    inf, t_max32 = np.float32(np.inf), np.float32(t_max)
    for r in range(n_rays):
        s = slot[r]
        idx = members[max(s, 0)] if s >= 0 else (GROUND if s == GROUND_SLOT else MISS)
        beyond = best[r] > t_max32
        t_out[r] = inf if beyond else best[r]
        idx_out[r] = MISS if beyond else idx


@njit_cached()
def _segment_kernel(starts, ends, boxes, ground, group, t_out, idx_out):  # pragma: no cover - compiled
    """First hits ``t_out [N]`` (fraction along the segment) / ``idx_out [N]`` of the segments ``starts ->
    ends [N, 3]`` (float32) among ``boxes [M, 6]`` and the ground ``z = ground``; a box is tested when its
    distance to the segment's midpoint is within half the segment's length (+ 1 mm). The boxes are first
    culled for ``group`` consecutive segments at a time: those that overlap the cubes around their midpoints
    (+ 1 cm + 1e-6 of the coordinates), the only ones that can pass that test."""
    n_boxes = boxes.shape[0]
    half, slack = np.float32(0.5), np.float32(1e-3)
    pool, candidates = np.empty(n_boxes, np.int64), np.empty(n_boxes, np.bool_)
    rel, members = np.empty((n_boxes, 6), np.float32), np.empty(n_boxes, np.int64)
    mid, reach = np.empty((starts.shape[0], 3), np.float32), np.empty(starts.shape[0], np.float32)
    d = np.empty((3, 1), np.float32)
    inv, best, slot = np.empty((3, 1), np.float32), np.empty(1, np.float32), np.empty(1, np.int32)
    for i in range(starts.shape[0]):
        for a in range(3):
            d[a, 0] = ends[i, a] - starts[i, a]
            mid[i, a] = half * (starts[i, a] + ends[i, a])
        reach[i] = half * np.sqrt(d[0, 0] * d[0, 0] + d[1, 0] * d[1, 0] + d[2, 0] * d[2, 0]) + slack
    for first in range(0, starts.shape[0], group):
        last = min(first + group, starts.shape[0])
        lo, hi = np.full(3, np.inf, np.float32), np.full(3, -np.inf, np.float32)
        for i in range(first, last):
            for a in range(3):
                lo[a], hi[a] = min(lo[a], mid[i, a] - reach[i]), max(hi[a], mid[i, a] + reach[i])
        size = max(max(abs(lo[0]), abs(lo[1]), abs(lo[2])), max(abs(hi[0]), abs(hi[1]), abs(hi[2])))
        margin = np.float32(1e-2) + np.float32(1e-6) * size  # far above the rounding of the test below
        n_pool = 0
        for m in range(n_boxes):
            if (
                (boxes[m, 0] <= hi[0] + margin)
                & (boxes[m, 3] >= lo[0] - margin)
                & (boxes[m, 1] <= hi[1] + margin)
                & (boxes[m, 4] >= lo[1] - margin)
                & (boxes[m, 2] <= hi[2] + margin)
                & (boxes[m, 5] >= lo[2] - margin)
            ):
                pool[n_pool] = m
                n_pool += 1
        for i in range(first, last):
            for a in range(3):
                d[a, 0] = ends[i, a] - starts[i, a]
            mx, my, mz, r = mid[i, 0], mid[i, 1], mid[i, 2], reach[i]
            for q in range(n_pool):
                m = pool[q]
                gx = max(max(boxes[m, 0] - mx, mx - boxes[m, 3]), np.float32(0.0))
                gy = max(max(boxes[m, 1] - my, my - boxes[m, 4]), np.float32(0.0))
                gz = max(max(boxes[m, 2] - mz, mz - boxes[m, 5]), np.float32(0.0))
                candidates[q] = gx * gx + gy * gy + gz * gz <= r * r
            ox, oy, oz = starts[i, 0], starts[i, 1], starts[i, 2]
            k = 0
            for q in range(n_pool):
                if candidates[q]:
                    m = pool[q]
                    rel[k, 0], rel[k, 1], rel[k, 2] = boxes[m, 0] - ox, boxes[m, 1] - oy, boxes[m, 2] - oz
                    rel[k, 3], rel[k, 4], rel[k, 5] = boxes[m, 3] - ox, boxes[m, 4] - oy, boxes[m, 5] - oz
                    members[k] = m
                    k += 1
            cast_rays(
                oz, d, rel, members, k, 1.0, ground, inv, best, slot, t_out[i : i + 1], idx_out[i : i + 1]
            )


def segment_collisions(
    starts: np.ndarray,
    ends: np.ndarray,
    boxes: np.ndarray,
    radius: float = 0.0,
    group: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Where each straight segment ``start -> end`` (``[N, 3]`` world) first comes within ``radius`` of a box or
    of the ground (boxes inflated by ``radius``, ground raised to ``z = -radius``). ``group``: how many
    consecutive segments share a first cull of the boxes (the segments of one path: fewer boxes to test each;
    the results do not depend on it).

    Returns ``fraction [N]`` float64 in ``[0, 1]`` along the segment (inf: no collision) and ``index [N]``
    (box row, GROUND, MISS).
    """
    a = np.ascontiguousarray(starts, np.float32).reshape(-1, 3)
    b = np.ascontiguousarray(ends, np.float32).reshape(-1, 3)
    grown = np.asarray(boxes, np.float32).reshape(-1, 6) + np.float32(radius) * np.array(
        [-1, -1, -1, 1, 1, 1], np.float32
    )
    t, idx = np.empty(len(a), np.float32), np.empty(len(a), np.int64)
    _segment_kernel(a, b, np.ascontiguousarray(grown), -float(radius), max(int(group), 1), t, idx)
    return t.astype(np.float64), idx
