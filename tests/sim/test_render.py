"""Ray-cast sensors: known boxes at known distances, and agreement with a brute-force per-ray slab test."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.geometry import quat_to_matrix, yaw_to_quat
from dynfly.sim.city import generate_city
from dynfly.sim.render import Renderer, camera_rays, depth_to_uint8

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
    return Renderer(8).render(pos, quat, boxes, classes).depth


def test_rendering_works_in_a_process_forked_after_rendering():
    """DataLoader workers and multiprocessing pools fork: the renderer (and torch) must keep working there."""
    import multiprocessing

    city = generate_city("T", 200.0, [4, 7])
    pos = np.array([[50.0, 60.0, -10.0], [120.0, 80.0, -25.0]])
    quat = yaw_to_quat(np.array([0.3, -2.0]))
    here = (
        Renderer(8).render(pos, quat, city.boxes, city.semantic).depth
    )  # compiled kernels loaded in the parent
    with multiprocessing.get_context("fork").Pool(1) as pool:
        there = pool.map(_render_in_child, [(pos, quat, city.boxes, city.semantic)])[0]
    np.testing.assert_array_equal(here, there)
