"""Ray-cast sensors: known boxes at known distances, and agreement with a brute-force per-ray slab test."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.geometry import quat_to_matrix, yaw_to_quat
from dynfly.sim import render
from dynfly.sim.city import generate_city
from dynfly.sim.raycast import GROUND, MISS, cast_rays
from dynfly.sim.render import (
    LABEL_SHIFT,
    MIN_POSES_PER_THREAD,
    TILE_RAYS,
    TILE_SIDE,
    Renderer,
    camera_rays,
    depth_to_uint8,
    ray_tiles,
    tile_row_words,
)

FRONT, REAR, LEFT, RIGHT, DOWN = range(5)


def brute_force(position, quat, boxes, classes, resolution):
    """Per-ray loop over every box (no culling): planar depth and class, reference for the batched renderer."""
    dirs, planar = camera_rays(resolution)
    rot = quat_to_matrix(np.asarray(quat, np.float64))
    depth = np.full(dirs.shape[:2], schema.DEPTH_MAX)
    sem = np.zeros(dirs.shape[:2], np.int64)
    for v in range(dirs.shape[0]):
        for r in range(dirs.shape[1]):
            d = rot @ dirs[v, r].double().numpy()
            best, cls = np.inf, 0
            if d[2] > 1e-9:
                best, cls = -position[2] / d[2], schema.SEMANTIC_GROUND
            for b, c in zip(boxes, classes):
                with np.errstate(divide="ignore", invalid="ignore"):
                    t1, t2 = (b[:3] - position) / d, (b[3:] - position) / d
                near, far = np.nanmax(np.minimum(t1, t2)), np.nanmin(np.maximum(t1, t2))
                if far >= max(near, 0) and max(near, 0) < best:
                    best, cls = max(near, 0), int(c)
            z = best * float(planar[v, r])
            if z <= schema.DEPTH_MAX:
                depth[v, r], sem[v, r] = z, cls
    return depth, sem


def test_box_ahead_depth_and_class_at_the_centre():
    renderer = Renderer(16)
    boxes = np.array([[10.0, -5.0, -20.0, 12.0, 5.0, 0.0]])
    views = renderer.render(np.array([[0.0, 0.0, -10.0]]), yaw_to_quat(np.array([0.0])), boxes, np.array([2]))
    centre = views.depth[0, FRONT, 6:10, 6:10]
    np.testing.assert_allclose(centre, 10.0, atol=1e-4)  # planar depth of a face square to the axis
    assert (views.semantic[0, FRONT, 6:10, 6:10] == schema.SEMANTIC_BUILDING).all()
    assert (views.hit[0, FRONT, 6:10, 6:10] == 0).all()
    # the box spans y in [-5, 5] at 10 m: tan = 0.5, i.e. the middle 8 of 16 columns
    row = views.semantic[0, FRONT, 4]
    assert row.tolist() == [0] * 4 + [2] * 8 + [0] * 4
    # down view: ground at the altitude everywhere (planar depth), the rear sees no box
    np.testing.assert_allclose(views.depth[0, DOWN], 10.0, atol=1e-4)
    assert (views.semantic[0, DOWN] == schema.SEMANTIC_GROUND).all()
    assert not (views.semantic[0, REAR] == schema.SEMANTIC_BUILDING).any()
    # lower half of the rear view: ground at planar depth altitude / tan(row angle)
    v = (np.arange(16) + 0.5) / 16 * 2 - 1
    np.testing.assert_allclose(views.depth[0, REAR, 12, 0], 10.0 / v[12], rtol=1e-5)


def test_turning_moves_the_box_between_views():
    renderer = Renderer(8)
    boxes = np.array([[10.0, -5.0, -20.0, 12.0, 5.0, 0.0]])
    east = renderer.render(
        np.array([[0.0, 0.0, -10.0]]), yaw_to_quat(np.array([np.pi / 2])), boxes, np.array([2])
    )
    assert (east.semantic[0, LEFT, 3:5, 3:5] == schema.SEMANTIC_BUILDING).all()  # north is on the left
    np.testing.assert_allclose(east.depth[0, LEFT, 3:5, 3:5], 10.0, atol=1e-4)
    assert not (east.semantic[0, FRONT] == schema.SEMANTIC_BUILDING).any()
    west = renderer.render(
        np.array([[0.0, 0.0, -10.0]]), yaw_to_quat(np.array([-np.pi / 2])), boxes, np.array([2])
    )
    assert (west.semantic[0, RIGHT, 3:5, 3:5] == schema.SEMANTIC_BUILDING).all()


def test_far_pixels_are_clipped_and_stored_as_uint8():
    renderer = Renderer(4)
    boxes = np.array([[150.0, -50.0, -200.0, 160.0, 50.0, 0.0]])  # beyond 100 m
    views = renderer.render(np.array([[0.0, 0.0, -50.0]]), yaw_to_quat(np.array([0.0])), boxes, np.array([2]))
    assert (views.depth[0, FRONT, :2] == schema.DEPTH_MAX).all()
    assert (views.semantic[0, FRONT, :2] == schema.SEMANTIC_NONE).all()
    assert depth_to_uint8(np.array([0.0, 10.0, 100.0, 250.0])).tolist() == [0, 26, 255, 255]


@pytest.mark.parametrize("seed", [0, 1])
def test_batched_renderer_matches_brute_force(seed):
    city = generate_city("T", 200.0, [seed, 7])
    rng = np.random.default_rng(seed)
    n = 3
    pos = np.column_stack([rng.uniform(20, 180, n), rng.uniform(20, 180, n), -rng.uniform(3, 30, n)])
    quat = yaw_to_quat(rng.uniform(-np.pi, np.pi, n))
    views = Renderer(6).render(pos, quat, city.boxes, city.semantic)
    for p in range(n):
        depth, sem = brute_force(pos[p], quat[p], city.boxes, city.semantic, 6)
        np.testing.assert_allclose(views.depth[p].reshape(5, -1), depth, rtol=1e-4, atol=1e-3)
        assert (views.semantic[p].reshape(5, -1) == sem).mean() > 0.995  # ties at box edges may differ


def _render_in_child(args):
    import torch

    torch.set_num_threads(1)  # as DataLoader workers do: GNU OpenMP's pool does not survive a fork
    pos, quat, boxes, classes = args
    return Renderer(8, threads=2).render(pos, quat, boxes, classes).depth


def test_rendering_works_in_a_process_forked_after_rendering():
    """DataLoader workers and multiprocessing pools fork: the renderer (and torch) must keep working there, its
    render threads included (the parent's are not copied into the child)."""
    import multiprocessing

    city = generate_city("T", 200.0, [4, 7])
    rng = np.random.default_rng(3)
    n = 2 * MIN_POSES_PER_THREAD  # enough for two render threads
    pos = np.column_stack([rng.uniform(20, 180, n), rng.uniform(20, 180, n), -rng.uniform(3, 30, n)])
    quat = yaw_to_quat(rng.uniform(-np.pi, np.pi, n))
    # compiled kernels loaded and render threads started in the parent
    here = Renderer(8, threads=2).render(pos, quat, city.boxes, city.semantic).depth
    with multiprocessing.get_context("fork").Pool(1) as pool:
        there = pool.map_async(_render_in_child, [(pos, quat, city.boxes, city.semantic)]).get(timeout=120)[0]
    np.testing.assert_array_equal(here, there)


@pytest.mark.parametrize("threads", [2, 3])
def test_threads_share_the_poses_and_render_the_same_views(threads, monkeypatch):
    parts = []
    kernel = render._render_kernel
    monkeypatch.setattr(
        render,
        "_render_kernel",
        lambda positions, *rest: parts.append(len(positions)) or kernel(positions, *rest),
    )
    city = generate_city("T", 200.0, [5, 7])
    rng = np.random.default_rng(threads)
    n = 3 * MIN_POSES_PER_THREAD + 5  # enough for three render threads
    pos = np.column_stack([rng.uniform(0, 200, n), rng.uniform(0, 200, n), -rng.uniform(1, 40, n)])
    quat = yaw_to_quat(rng.uniform(-np.pi, np.pi, n))
    alone, shared = Renderer(8, threads=1), Renderer(8, threads=threads)
    one, many = (
        alone.render(pos, quat, city.boxes, city.semantic),
        shared.render(pos, quat, city.boxes, city.semantic),
    )
    # one kernel call for the single thread, one per part (in any order) for the others
    assert parts[0] == n
    assert sorted(parts[1:]) == sorted(n * (k + 1) // threads - n * k // threads for k in range(threads))
    for field in ("depth", "semantic", "hit"):
        np.testing.assert_array_equal(getattr(one, field), getattr(many, field), err_msg=field)
    # the closed loop's uint8 path, into scattered output rows
    rows = rng.permutation(n + 10)[:n]
    outputs = []
    for renderer in (alone, shared):
        depth_u8 = np.zeros((n + 10, 5, 8, 8), np.uint8)
        sem = np.zeros_like(depth_u8)
        renderer.render_uint8(pos, quat, city.boxes, city.semantic, depth_u8, sem, rows)
        outputs.append((depth_u8, sem))
    np.testing.assert_array_equal(outputs[0][0], outputs[1][0])
    np.testing.assert_array_equal(outputs[0][1], outputs[1][1])
    np.testing.assert_array_equal(outputs[0][0][rows], depth_to_uint8(one.depth))


def test_render_threads_must_be_positive():
    with pytest.raises(ValueError, match="threads must be >= 1"):
        Renderer(8, threads=0)


def _random_poses(rng: np.random.Generator, city, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` poses over and around ``city`` (some outside it, some below the ground, some inside boxes), half of
    them level, half tilted every way."""
    pos = np.column_stack(
        [
            rng.uniform(-30, city.size + 30, n),
            rng.uniform(-30, city.size + 30, n),
            rng.uniform(-90, 3, n),
        ]
    )
    inside = city.boxes[rng.integers(0, len(city.boxes), n // 8)]
    pos[: len(inside)] = 0.5 * (inside[:, :3] + inside[:, 3:])
    quat = rng.normal(size=(n, 4))
    quat[: n // 2] = yaw_to_quat(rng.uniform(-np.pi, np.pi, n // 2))
    return pos, quat


def _unculled_views(renderer: Renderer, position, quat, boxes, classes):
    """``(depth, semantic, hit) [V, R]`` of one pose by :func:`raycast.cast_rays` over every box (no culling),
    with the renderer's float32 arithmetic: the views the culled renderer must reproduce bit for bit."""
    rot = quat_to_matrix(np.asarray(quat, np.float64)).astype(np.float32)
    origin = np.asarray(position, np.float32)
    boxes32 = np.asarray(boxes, np.float32)
    rel = np.ascontiguousarray(boxes32 - np.concatenate([origin, origin]))
    members = np.arange(len(boxes32), dtype=np.int64)
    n_rays = renderer.dirs.shape[2]
    far = np.float32(renderer.far)
    depth, semantic = np.empty((5, n_rays), np.float32), np.empty((5, n_rays), np.uint8)
    hit = np.empty((5, n_rays), np.int64)
    for v in range(5):
        body = renderer.dirs[v]
        dirs = np.stack([body[0] * rot[j, 0] + body[1] * rot[j, 1] + body[2] * rot[j, 2] for j in range(3)])
        inv, best = np.empty((3, n_rays), np.float32), np.empty(n_rays, np.float32)
        slot, t, idx = np.empty(n_rays, np.int32), np.empty(n_rays, np.float32), np.empty(n_rays, np.int64)
        cast_rays(origin[2], dirs, rel, members, len(members), np.inf, 0.0, inv, best, slot, t, idx)
        z = t * renderer.planar[v]
        inside = z <= far
        depth[v], hit[v] = np.where(inside, z, far), np.where(inside, idx, MISS)
        box_class = np.asarray(classes, np.uint8)[np.maximum(idx, 0)]
        cls = np.where(idx >= 0, box_class, np.where(idx == GROUND, schema.SEMANTIC_GROUND, 0))
        semantic[v] = np.where(inside, cls, schema.SEMANTIC_NONE)
    return depth, semantic, hit


@pytest.mark.parametrize("resolution", [1, 5, 8, 16])
def test_culled_tiles_change_no_pixel(resolution):
    city = generate_city("T", 200.0, [resolution, 3])
    pos, quat = _random_poses(np.random.default_rng(resolution), city, 40)
    renderer = Renderer(resolution)
    views = renderer.render(pos, quat, city.boxes, city.semantic)
    boxes_seen = set()
    for p in range(len(pos)):
        depth, semantic, hit = _unculled_views(renderer, pos[p], quat[p], city.boxes, city.semantic)
        np.testing.assert_array_equal(views.depth[p].reshape(5, -1), depth, err_msg=f"pose {p}")
        np.testing.assert_array_equal(views.semantic[p].reshape(5, -1), semantic, err_msg=f"pose {p}")
        np.testing.assert_array_equal(views.hit[p].reshape(5, -1), hit, err_msg=f"pose {p}")
        boxes_seen |= set(hit[hit >= 0].tolist())
    assert len(boxes_seen) > 10  # the poses see many boxes, not only the ground and the sky


@pytest.mark.parametrize("resolution", [1, 4, 7, 16, 23])
def test_render_uint8_writes_the_rounded_views_into_the_given_rows(resolution):
    city = generate_city("T", 200.0, [1, 7])
    pos, quat = _random_poses(np.random.default_rng(resolution), city, 30)
    renderer = Renderer(resolution)
    views = renderer.render(pos, quat, city.boxes, city.semantic)
    depth_out = np.full((len(pos) + 4, 5, resolution, resolution), 7, np.uint8)
    semantic_out = np.full_like(depth_out, 9)
    rows = np.random.default_rng(0).permutation(len(pos) + 4)[: len(pos)]
    renderer.render_uint8(pos, quat, city.boxes, city.semantic, depth_out, semantic_out, rows)
    np.testing.assert_array_equal(depth_out[rows], depth_to_uint8(views.depth))
    np.testing.assert_array_equal(semantic_out[rows], views.semantic)
    untouched = np.setdiff1d(np.arange(len(depth_out)), rows)
    assert (depth_out[untouched] == 7).all() and (semantic_out[untouched] == 9).all()
    with pytest.raises(ValueError, match="indices of the"):
        renderer.render_uint8(
            pos, quat, city.boxes, city.semantic, depth_out, semantic_out, rows + len(depth_out)
        )
    with pytest.raises(ValueError, match="C-contiguous uint8"):
        renderer.render_uint8(
            pos, quat, city.boxes, city.semantic, depth_out.astype(np.int64), semantic_out, rows
        )


@pytest.mark.parametrize("resolution", [1, 3, 4, 9, 16])
def test_ray_tiles_cover_every_pixel_in_tiles_of_16(resolution):
    order = ray_tiles(resolution)
    blocks = -(-resolution // TILE_SIDE)
    assert order.shape == (blocks * blocks * TILE_RAYS,)
    assert set(order.tolist()) == set(range(resolution * resolution))
    for t, tile in enumerate(order.reshape(-1, TILE_RAYS)):
        rows, cols = tile // resolution, tile % resolution
        assert (rows // TILE_SIDE == t // blocks).all() and (cols // TILE_SIDE == t % blocks).all()
        assert len(set(tile.tolist())) == min(TILE_SIDE, resolution - (t // blocks) * TILE_SIDE) * min(
            TILE_SIDE, resolution - (t % blocks) * TILE_SIDE
        )


@pytest.mark.parametrize("resolution", [4, 8, 16])
def test_every_class_value_survives_the_hit_labels(resolution):
    # classes 0..255 over many rows: the label packs row << LABEL_SHIFT | class into int32
    city = generate_city("T", 200.0, [resolution, 11])
    classes = np.random.default_rng(resolution).integers(0, 256, len(city.boxes)).astype(np.uint8)
    classes[-1], classes[0] = 255, 0
    pos, quat = _random_poses(np.random.default_rng(resolution + 1), city, 24)
    renderer = Renderer(resolution)
    views = renderer.render(pos, quat, city.boxes, classes)
    depth_u8, semantic_u8 = renderer.uint8_views(len(pos))
    renderer.render_uint8(pos, quat, city.boxes, classes, depth_u8, semantic_u8, np.arange(len(pos)))
    seen = set()
    for p in range(len(pos)):
        _, semantic, hit = _unculled_views(renderer, pos[p], quat[p], city.boxes, classes)
        np.testing.assert_array_equal(views.semantic[p].reshape(5, -1), semantic, err_msg=f"pose {p}")
        np.testing.assert_array_equal(views.hit[p].reshape(5, -1), hit, err_msg=f"pose {p}")
        seen |= set(semantic[hit >= 0].tolist())
    np.testing.assert_array_equal(semantic_u8, views.semantic)  # the word-wise uint8 path
    assert len(seen) >= 10 and max(seen) >= 128  # many classes seen, high ones too


def test_tile_row_words_are_the_tile_rows_in_row_major_pixels():
    for resolution in (4, 8, 16):
        words, order = tile_row_words(resolution), ray_tiles(resolution)
        # word i holds rays 4i..4i+3 of the tile order: four consecutive row-major pixels starting at 4 words[i]
        np.testing.assert_array_equal(order.reshape(-1, TILE_SIDE), 4 * words[:, None] + np.arange(4))
    assert tile_row_words(6).size == 0 and tile_row_words(1).size == 0  # partial tiles: pixel by pixel


def test_too_many_boxes_for_the_labels_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(render, "MAX_BOXES", 3)
    city = generate_city("T", 200.0, [1, 3])
    with pytest.raises(ValueError, match=f"{len(city.boxes)} boxes, at most 3"):
        Renderer(4).render(np.zeros((1, 3)), yaw_to_quat(np.zeros(1)), city.boxes, city.semantic)
    assert render.MAX_BOXES == 3 and (1 << (31 - LABEL_SHIFT)) > 1_000_000
