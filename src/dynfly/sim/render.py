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

Each view's rays are cast in tiles of 4 x 4 pixels, each tile against only the boxes whose bounding sphere can
reach one of its rays (culled per pose by distance, per view by frustum, per tile by the rays' slopes). The
culling is conservative and the slab tests are those of :func:`~dynfly.sim.raycast.cast_rays` in the same box
order, so every pixel is the one an unculled cast over all the boxes gives. A ray's hit carries its box's row and
class in one int32 label, so the uint8 views are finished in tile order (vectorised) and written four pixels (one
tile row) at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dynfly.compiled import njit_cached, split_over_threads
from dynfly.data import schema
from dynfly.geometry import quat_to_matrix
from dynfly.sim.raycast import GROUND_SLOT, MISS, ground_first, slab_update

SEMANTIC_GROUND, SEMANTIC_NONE = (
    schema.SEMANTIC_GROUND,
    schema.SEMANTIC_NONE,
)  # module globals: compile-time constants
_DEPTH_MAX, _DEPTH_UINT8_SCALE = schema.DEPTH_MAX, schema.DEPTH_UINT8_SCALE
TILE_SIDE = 4
TILE_RAYS = TILE_SIDE * TILE_SIDE
#: a ray's hit label is ``box row << LABEL_SHIFT | box class``: the class is read without a table lookup
LABEL_SHIFT = 8
MAX_BOXES = 1 << (31 - LABEL_SHIFT)  # labels are int32
_CLASS_MASK = (1 << LABEL_SHIFT) - 1
_PIXELS_PER_WORD = 4  # uint8 pixels per uint32: a tile row of TILE_SIDE pixels is written as one word
_CULL_SLACK = 0.02  # metres added to bounding spheres before culling, far above float32 rounding
#: poses a render thread takes at least: at the embedded 16 x 16 (~10 us a pose when measured; ~7 us now) two threads
#: were even with one at ~48 poses on the 2-core development machine (waking a worker costs ~0.2 ms there), 1.4x
#: faster at 64, 1.7x at 256
MIN_POSES_PER_THREAD = 32
_SQRT3 = 1.7321  # > sqrt(3): a ray whose planar depth is d has gone at most sqrt(3) d in a FOV-90 view


def view_axes() -> torch.Tensor:
    """``[V, 3, 3]``: rows forward, right, down of each view (:data:`schema.VIEW_AXES`), body frame."""
    return torch.tensor([schema.VIEW_AXES[v] for v in schema.VIEWS], dtype=torch.float32)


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


def ray_tiles(resolution: int) -> np.ndarray:
    """``order [T * TILE_RAYS]``: the row-major pixel of each ray, tile by tile. A view's rays are cast in
    square tiles of :data:`TILE_SIDE` pixels a side, each against the boxes that can reach it: ``B = ceil(R /
    TILE_SIDE)`` blocks of rows and of columns, tile ``t`` = row block ``t // B`` and column block ``t % B``, a
    tile at the bottom or right edge repeating its last pixel to fill :data:`TILE_RAYS` rays."""
    blocks = -(-resolution // TILE_SIDE)
    edges = [(b * TILE_SIDE, min((b + 1) * TILE_SIDE, resolution)) for b in range(blocks)]
    order = []
    for r0, r1 in edges:
        for c0, c1 in edges:
            pixels = (np.arange(r0, r1)[:, None] * resolution + np.arange(c0, c1)[None]).ravel()
            order += [pixels, np.full(TILE_RAYS - len(pixels), pixels[-1])]
    return np.concatenate(order).astype(np.int64)


def tile_row_words(resolution: int) -> np.ndarray:
    """``[T * TILE_SIDE]``: where the resolution is a multiple of :data:`TILE_SIDE` (and a tile row is one uint32
    of uint8 pixels), the index of each tile row's word among a view's row-major ``R * R`` pixels, in
    :func:`ray_tiles` order (rays ``4 i .. 4 i + 3`` are word ``i`` of the tile-ordered rays); else empty."""
    if TILE_SIDE != _PIXELS_PER_WORD or resolution % TILE_SIDE:
        return np.zeros(0, np.int64)
    return ray_tiles(resolution)[::TILE_SIDE] // _PIXELS_PER_WORD


@njit_cached()
def _pixel_bounds(fwd, side, rho, resolution):  # pragma: no cover - compiled
    """``(first, last)`` (floats): the pixel columns (or rows) of a view of ``resolution`` pixels whose rays can
    meet the sphere of radius ``rho`` around camera coordinates ``(fwd, side, .)`` (float64), ``first > last``
    where none. A pixel's centre ray has slope ``u = (2 c + 1) / R - 1`` (side over forward); the planes
    ``side = u fwd`` that meet the sphere have ``u`` between the roots of ``u^2 (f^2 - rho^2) - 2 u f s + s^2 -
    rho^2``, ``(f s -+ rho sqrt(f^2 + s^2 - rho^2)) / (f^2 - rho^2)`` (widened by 1e-6); every pixel where the
    sphere reaches behind the camera (``fwd <= rho``). Branch-free, so loops over candidates vectorise."""
    a = max(fwd * fwd - rho * rho, 1e-300)
    h = rho * np.sqrt(a + side * side)
    lo, hi = (fwd * side - h) / a - 1e-6, (fwd * side + h) / a + 1e-6
    half, top, ahead = 0.5 * resolution, resolution - 1.0, fwd > rho
    first = max(np.ceil((lo + 1.0) * half - 0.5), 0.0) if ahead else 0.0
    last = min(np.floor((hi + 1.0) * half - 0.5), top) if ahead else top
    return first, last


@njit_cached()
def _pose_candidates(
    centre, radius, reach, position, near, cand_centre, cand_radius, cand_row
):  # pragma: no cover
    """The boxes whose bounding sphere (``centre [M, 3]``, ``radius [M]``) comes within ``reach`` of
    ``position [3]``: writes their centres relative to it into ``cand_centre [3, M]``, their radii and rows;
    returns how many. ``near [M]`` is scratch."""
    ox, oy, oz = position[0], position[1], position[2]
    for m in range(centre.shape[0]):
        dx, dy, dz = centre[m, 0] - ox, centre[m, 1] - oy, centre[m, 2] - oz
        r = reach + radius[m]
        near[m] = dx * dx + dy * dy + dz * dz <= r * r
    n = 0
    for m in range(centre.shape[0]):
        if near[m]:
            cand_centre[0, n], cand_centre[1, n] = centre[m, 0] - ox, centre[m, 1] - oy
            cand_centre[2, n], cand_radius[n], cand_row[n] = centre[m, 2] - oz, radius[m], m
            n += 1
    return n


@njit_cached()
def _view_candidates(
    cand_centre,
    cand_radius,
    cand_row,
    n,
    axes,
    far,
    boxes,
    position,
    resolution,
    flags,
    picked,
    cam,
    bounds,
    rel,
    classes,
    labels,
    count,
    lists,
):  # pragma: no cover - compiled
    """Of the ``n`` pose candidates (:func:`_pose_candidates`), the boxes whose bounding sphere may meet the
    FOV-90 frustum of the view with world axes ``axes [3, 3]`` (rows forward, right, down) closer than ``far``
    along its axis (conservative: side planes of normals ``(f +- s) / sqrt2``): their bounds relative to ``position``
    go to ``rel [k, 6]`` and their hit labels (row ``<< LABEL_SHIFT | classes [M]`` int32 of the row) to ``labels
    [k]`` (in row order), and each joins the list ``lists [t]``
    (``count [t]`` long) of every tile its sphere can reach (:func:`ray_tiles` of ``resolution``). ``flags`` /
    ``picked [M]``, ``cam [3, M]`` (camera coordinates) and ``bounds [4, M]`` (:func:`_pixel_bounds`) are
    scratch."""
    sqrt2 = np.float32(2**0.5)
    cx, cy, cz = cand_centre[0], cand_centre[1], cand_centre[2]
    fwd_of, right_of, down_of = cam[0], cam[1], cam[2]
    f0, f1, f2 = axes[0, 0], axes[0, 1], axes[0, 2]  # locals: loads the compiler need not repeat
    r0, r1, r2 = axes[1, 0], axes[1, 1], axes[1, 2]
    d0, d1, d2 = axes[2, 0], axes[2, 1], axes[2, 2]
    for c in range(n):
        x, y, z, radius = cx[c], cy[c], cz[c], cand_radius[c]
        fwd, right, down = x * f0 + y * f1 + z * f2, x * r0 + y * r1 + z * r2, x * d0 + y * d1 + z * d2
        fwd_of[c], right_of[c], down_of[c] = fwd, right, down
        reach = fwd + radius * sqrt2
        flags[c] = (reach >= abs(right)) & (reach >= abs(down)) & (fwd >= -radius) & (fwd - radius <= far)
    flagged = 0
    for c in range(n):  # compacted without branches: few are flagged, and not predictably
        picked[flagged] = c
        flagged += flags[c]
    col_first, col_last, row_first, row_last = bounds[0], bounds[1], bounds[2], bounds[3]
    for q in range(flagged):
        c = picked[q]
        fwd, rho = np.float64(fwd_of[c]), np.float64(cand_radius[c]) * 1.0001 + _CULL_SLACK
        col_first[q], col_last[q] = _pixel_bounds(fwd, np.float64(right_of[c]), rho, resolution)
        row_first[q], row_last[q] = _pixel_bounds(fwd, np.float64(down_of[c]), rho, resolution)
    blocks = -(-resolution // TILE_SIDE)
    count[:] = 0
    ox, oy, oz = position[0], position[1], position[2]
    k = 0
    for q in range(flagged):
        if not (col_first[q] <= col_last[q] and row_first[q] <= row_last[q]):  # no pixel (or NaN bounds)
            continue
        m = cand_row[picked[q]]
        rel[k, 0], rel[k, 1], rel[k, 2] = boxes[m, 0] - ox, boxes[m, 1] - oy, boxes[m, 2] - oz
        rel[k, 3], rel[k, 4], rel[k, 5] = boxes[m, 3] - ox, boxes[m, 4] - oy, boxes[m, 5] - oz
        labels[k] = (m << LABEL_SHIFT) | classes[m]
        for i in range(int(row_first[q]) // TILE_SIDE, int(row_last[q]) // TILE_SIDE + 1):
            for j in range(int(col_first[q]) // TILE_SIDE, int(col_last[q]) // TILE_SIDE + 1):
                t = i * blocks + j
                lists[t, count[t]] = k
                count[t] += 1
        k += 1


@njit_cached()
def _cast_tiles(oz, dirs, rel, labels, count, lists, inv, best, slot):  # pragma: no cover - compiled
    """First hits of a view's rays ``dirs [3, N]`` (float32, world, in :func:`ray_tiles` order) from a camera
    at height ``oz``: the ground ``z = 0`` and, tile by tile, the boxes of its list (:func:`_view_candidates`).
    Fills ``best [N]`` (ray distance, inf: none) and ``slot [N]`` (the box's label from ``labels``,
    ``GROUND_SLOT`` or ``NO_SLOT``); ``inv [3, N]`` is scratch. The arithmetic and tie rules of
    :func:`raycast.cast_rays`; the loop over a tile's rays has a fixed count, which the compiler vectorises."""
    ground_first(oz, np.float32(0.0), dirs, inv, best, slot)
    for t in range(count.shape[0]):
        first, last = t * TILE_RAYS, (t + 1) * TILE_RAYS
        inv_x, inv_y, inv_z = inv[0, first:last], inv[1, first:last], inv[2, first:last]
        tile_best, tile_slot = best[first:last], slot[first:last]
        for q in range(count[t]):
            j = lists[t, q]
            lx, ly, lz, hx, hy, hz = rel[j, 0], rel[j, 1], rel[j, 2], rel[j, 3], rel[j, 4], rel[j, 5]
            slab_update(
                lx, ly, lz, hx, hy, hz, labels[j], inv_x, inv_y, inv_z, tile_best, tile_slot, TILE_RAYS
            )


@njit_cached(inline="always")
def _pixel(distance, planar, slot, far):  # pragma: no cover - compiled
    """``(planar depth, class, inside)`` of a ray that first hit ``slot`` (a label, ``GROUND_SLOT`` or ``NO_SLOT``)
    at ``distance`` along it: depth ``far`` and class ``SEMANTIC_NONE`` where nothing is within ``far`` (a hit at
    exactly ``far`` counts)."""
    z = distance * planar
    inside = z <= far
    cls = (slot & _CLASS_MASK) if slot >= 0 else (SEMANTIC_GROUND if slot == GROUND_SLOT else 0)
    return (z if inside else far), (cls if inside else SEMANTIC_NONE), inside


@njit_cached()
def _render_kernel(
    positions,
    rotations,
    view_axes,
    view_dirs,
    planar,
    order,
    words,
    resolution,
    boxes,
    classes,
    far,
    out_rows,
    depth,
    hit,
    codes,
    semantic,
    metres,
):  # pragma: no cover - compiled
    """Renders the poses ``positions [P, 3]`` / ``rotations [P, 3, 3]`` (body -> world) among ``boxes [M, 6]`` of
    classes ``classes [M]`` (ground at z = 0) into row ``out_rows[p]`` of the outputs ``[O, V, R]``:
    ``semantic`` uint8 and, with ``metres``, ``depth`` (planar metres, ``far`` where nothing is closer) and
    ``hit`` (box row, GROUND, MISS), else ``codes`` (OpenUAV's uint8 depth, as :func:`depth_to_uint8`).
    ``view_axes [V, 3, 3]`` and ``view_dirs [V, 3, R]`` in the body frame and ``planar [V, R]`` (the rays'
    cosines to their camera axis) are in the :func:`ray_tiles` order ``order`` of ``resolution``; ``words``:
    :func:`tile_row_words` of it (empty: the uint8 outputs are written pixel by pixel)."""
    n_boxes, n_rays = boxes.shape[0], view_dirs.shape[2]
    centre = np.empty((n_boxes, 3), np.float32)
    radius = np.empty(n_boxes, np.float32)
    for m in range(n_boxes):
        dx, dy, dz = boxes[m, 3] - boxes[m, 0], boxes[m, 4] - boxes[m, 1], boxes[m, 5] - boxes[m, 2]
        radius[m] = np.float32(0.5) * np.sqrt(dx * dx + dy * dy + dz * dz)
        for a in range(3):
            centre[m, a] = np.float32(0.5) * (boxes[m, a] + boxes[m, a + 3])
    reach = np.float32(_SQRT3 * far + 1.0)
    cand_centre, cand_radius = np.empty((3, n_boxes), np.float32), np.empty(n_boxes, np.float32)
    cand_row, labels = np.empty(n_boxes, np.int64), np.empty(n_boxes, np.int32)
    near, flags = np.empty(n_boxes, np.bool_), np.empty(n_boxes, np.bool_)
    cam, picked, bounds = (
        np.empty((3, n_boxes), np.float32),
        np.empty(n_boxes, np.int64),
        np.empty((4, n_boxes)),
    )
    rel = np.empty((n_boxes, 6), np.float32)
    n_tiles = n_rays // TILE_RAYS
    count, lists = np.zeros(n_tiles, np.int64), np.empty((n_tiles, n_boxes), np.int32)
    axes, dirs = np.empty((3, 3), np.float32), np.empty((3, n_rays), np.float32)
    inv, best, slot = (
        np.empty((3, n_rays), np.float32),
        np.empty(n_rays, np.float32),
        np.empty(n_rays, np.int32),
    )
    tile_class, tile_code = np.empty(n_rays, np.uint8), np.empty(n_rays, np.uint8)
    classes32 = classes.astype(np.int32)
    far32, zero = np.float32(far), np.float32(0.0)
    depth_max, scale = np.float32(_DEPTH_MAX), np.float32(_DEPTH_UINT8_SCALE)
    for p in range(positions.shape[0]):
        position, rot, o = positions[p], rotations[p], out_rows[p]
        n = _pose_candidates(centre, radius, reach, position, near, cand_centre, cand_radius, cand_row)
        for v in range(view_axes.shape[0]):
            for a in range(3):  # world axes of the view: axes[a, j] = sum_b view_axes[v, a, b] * rot[j, b]
                for j in range(3):
                    axes[a, j] = (
                        view_axes[v, a, 0] * rot[j, 0]
                        + view_axes[v, a, 1] * rot[j, 1]
                        + view_axes[v, a, 2] * rot[j, 2]
                    )
            for j in range(3):
                body_x, body_y, body_z = view_dirs[v, 0], view_dirs[v, 1], view_dirs[v, 2]
                rx, ry, rz = rot[j, 0], rot[j, 1], rot[j, 2]
                world = dirs[j]
                for r in range(n_rays):
                    world[r] = body_x[r] * rx + body_y[r] * ry + body_z[r] * rz
            _view_candidates(
                cand_centre,
                cand_radius,
                cand_row,
                n,
                axes,
                far32,
                boxes,
                position,
                resolution,
                flags,
                picked,
                cam,
                bounds,
                rel,
                classes32,
                labels,
                count,
                lists,
            )
            _cast_tiles(position[2], dirs, rel, labels, count, lists, inv, best, slot)
            if metres:
                for r in range(n_rays):  # slots are labels (>= 0), GROUND_SLOT (= GROUND) or NO_SLOT (= MISS)
                    pixel, s = order[r], slot[r]
                    d, cls, inside = _pixel(best[r], planar[v, r], s, far32)
                    semantic[o, v, pixel], depth[o, v, pixel] = cls, d
                    hit[o, v, pixel] = ((s >> LABEL_SHIFT) if s >= 0 else s) if inside else MISS
                continue
            for r in range(n_rays):  # in tile order first: no table lookup, no scatter, so it vectorises
                d, cls, _ = _pixel(best[r], planar[v, r], slot[r], far32)
                tile_class[r] = np.uint8(cls)
                tile_code[r] = np.uint8(np.rint(min(max(d, zero), depth_max) * scale))
            if words.shape[0]:  # whole tile rows, four pixels to a word
                class_words, code_words = tile_class.view(np.uint32), tile_code.view(np.uint32)
                semantic_words, depth_words = semantic[o, v].view(np.uint32), codes[o, v].view(np.uint32)
                for i in range(words.shape[0]):
                    semantic_words[words[i]], depth_words[words[i]] = class_words[i], code_words[i]
            else:
                semantic_row, code_row = semantic[o, v], codes[o, v]
                for r in range(n_rays):
                    semantic_row[order[r]], code_row[order[r]] = tile_class[r], tile_code[r]


_NO_DEPTH = np.empty((0, 0, 0), np.float32)  # outputs a kernel call does not write
_NO_HIT = np.empty((0, 0, 0), np.int64)
_NO_CODES = np.empty((0, 0, 0), np.uint8)


@dataclass
class Views:
    """Rendered views of P poses: depth ``[P, V, H, W]`` float32 metres, semantic ``[P, V, H, W]`` uint8,
    hit ``[P, V, H, W]`` int64 (box row, ``raycast.GROUND`` or ``raycast.MISS``)."""

    depth: np.ndarray
    semantic: np.ndarray
    hit: np.ndarray


def depth_to_uint8(depth: np.ndarray) -> np.ndarray:
    """Metres -> OpenUAV's uint8 (``round(metres * 2.55)`` after clipping at ``DEPTH_MAX``)."""
    clipped = np.clip(depth, 0.0, schema.DEPTH_MAX)
    return np.round(clipped * schema.DEPTH_UINT8_SCALE).astype(np.uint8)


class Renderer:
    """Renders the five views of many poses in one call against one city's boxes.

    ``resolution``: H = W pixels per view (OpenUAV stores 256; the embedded default is 16). ``threads``: how many
    threads share a call's poses (:data:`MIN_POSES_PER_THREAD` at least each); None follows torch's intra-op
    thread count (``torch.set_num_threads``), so the policy and the renderer use the same cores.
    """

    def __init__(
        self, resolution: int = 16, far: float = schema.DEPTH_MAX, threads: int | None = None
    ) -> None:
        if resolution < 1:
            raise ValueError(f"render resolution must be >= 1, got {resolution}")
        if threads is not None and threads < 1:
            raise ValueError(f"render threads must be >= 1 (or None: torch's thread count), got {threads}")
        self.resolution, self.far, self.threads = resolution, far, threads
        dirs, planar = camera_rays(resolution)
        self.dirs = np.ascontiguousarray(dirs.numpy().transpose(0, 2, 1))  # [V, 3, R] body frame
        self.planar, self.axes = planar.numpy(), view_axes().numpy()
        self._order = ray_tiles(resolution)
        self._words = tile_row_words(resolution)
        self._tiled_dirs = np.ascontiguousarray(self.dirs[:, :, self._order])
        self._tiled_planar = np.ascontiguousarray(self.planar[:, self._order])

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
        self._run(positions, quats, boxes, semantic, np.arange(p_count), depth, hit, _NO_CODES, sem, True)
        shape = (p_count, len(schema.VIEWS), res, res)
        return Views(depth.reshape(shape), sem.reshape(shape), hit.reshape(shape))

    def uint8_views(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Empty ``(depth, semantic)`` outputs for :meth:`render_uint8`: uint8 ``[count, V, H, W]`` each."""
        depth = np.empty((count, len(schema.VIEWS), self.resolution, self.resolution), np.uint8)
        return depth, np.empty_like(depth)

    def render_uint8(
        self,
        positions: np.ndarray,
        quats: np.ndarray,
        boxes: np.ndarray,
        semantic: np.ndarray,
        depth_out: np.ndarray,
        semantic_out: np.ndarray,
        rows: np.ndarray,
    ) -> None:
        """Writes the views of pose p (``positions [P, 3]`` / ``quats [P, 4]`` world, among ``boxes [M, 6]`` of
        classes ``semantic [M]``) into row ``rows[p]`` of ``depth_out`` (OpenUAV's uint8 depth, the same as
        ``depth_to_uint8(render(...).depth)``) and ``semantic_out``: uint8 ``[N, V, H, W]``, C-contiguous (as
        :meth:`uint8_views` makes them)."""
        res = self.resolution
        shape = (len(depth_out), len(schema.VIEWS), res * res)
        for out in (depth_out, semantic_out):
            if out.dtype != np.uint8 or not out.flags.c_contiguous or out.size != np.prod(shape):
                raise ValueError(
                    f"render_uint8: outputs must be C-contiguous uint8 of {shape[0]} rows of views"
                )
        rows = np.asarray(rows, np.int64)
        if rows.shape != (len(positions),) or (len(rows) and not 0 <= rows.min() <= rows.max() < shape[0]):
            raise ValueError(
                f"render_uint8: rows must be {len(positions)} indices of the {shape[0]} output rows"
            )
        codes, sem = depth_out.reshape(shape), semantic_out.reshape(shape)
        self._run(positions, quats, boxes, semantic, rows, _NO_DEPTH, _NO_HIT, codes, sem, False)

    def _run(self, positions, quats, boxes, semantic, rows, depth, hit, codes, sem, metres: bool) -> None:
        """Renders the poses in parts over ``self.threads`` (each pose's pixels are computed alone, so the views
        are the same however the poses are split)."""
        rot = quat_to_matrix(np.asarray(quats, np.float64)).astype(np.float32)  # [P, 3, 3] body -> world
        rot = rot.reshape(-1, 3, 3)
        positions = np.ascontiguousarray(positions, np.float32).reshape(-1, 3)
        boxes = np.ascontiguousarray(boxes, np.float32).reshape(-1, 6)
        if len(boxes) > MAX_BOXES:
            raise ValueError(f"render: {len(boxes)} boxes, at most {MAX_BOXES} (hit labels are int32)")
        semantic, rows = np.ascontiguousarray(semantic, np.uint8).reshape(-1), np.asarray(rows, np.int64)

        def run(start: int, stop: int) -> None:
            _render_kernel(
                positions[start:stop],
                rot[start:stop],
                self.axes,
                self._tiled_dirs,
                self._tiled_planar,
                self._order,
                self._words,
                self.resolution,
                boxes,
                semantic,
                self.far,
                rows[start:stop],
                depth,
                hit,
                codes,
                sem,
                metres,
            )

        split_over_threads(run, len(positions), MIN_POSES_PER_THREAD, self.threads)
