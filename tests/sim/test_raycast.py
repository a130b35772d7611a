"""The compiled slab-test kernel against a per-ray float64 reference: first hits, ground, t_max and culling."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.raycast import GROUND, MISS, cull_sphere, first_hits


def reference_hit(origin, direction, boxes, allowed, t_max, ground):
    """``(t, index)`` of the first hit of one ray by a float64 slab test over the allowed boxes and the ground."""
    best, index = np.inf, MISS
    with np.errstate(divide="ignore", invalid="ignore"):
        for m in np.flatnonzero(allowed):
            t1, t2 = (boxes[m, :3] - origin) / direction, (boxes[m, 3:] - origin) / direction
            near = max(np.nanmax(np.minimum(t1, t2)), 0.0)
            far = np.nanmin(np.maximum(t1, t2))
            if far >= near and near < best:
                best, index = near, m
    if ground is not None:
        if origin[2] >= ground:
            t_g = 0.0
        elif direction[2] > 1e-9:
            t_g = (ground - origin[2]) / direction[2]
        else:
            t_g = np.inf
        if t_g < best:
            best, index = t_g, GROUND
    return (best, index) if best <= t_max else (np.inf, MISS)


def random_scene(seed: int, n_boxes: int = 30, n_origins: int = 12, n_rays: int = 40):
    rng = np.random.default_rng(seed)
    lo = np.column_stack([rng.uniform(0, 90, (n_boxes, 2)), -rng.uniform(5, 40, n_boxes)])
    boxes = np.column_stack([lo, lo[:, :2] + rng.uniform(2, 12, (n_boxes, 2)), np.zeros(n_boxes)])
    origins = np.column_stack([rng.uniform(-10, 100, (n_origins, 2)), -rng.uniform(1, 50, n_origins)])
    dirs = rng.normal(size=(n_origins, n_rays, 3))
    dirs[:, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]  # axis-parallel rays (zero components)
    return boxes, origins, dirs * rng.uniform(1, 30, (n_origins, n_rays, 1))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("t_max", "ground"), [(np.inf, 0.0), (1.5, 0.0), (np.inf, None), (2.0, -3.0)])
def test_first_hits_match_the_reference(seed, t_max, ground):
    boxes, origins, dirs = random_scene(seed)
    rng = np.random.default_rng(seed + 10)
    candidates = rng.random((len(origins), len(boxes))) < 0.7  # some boxes are not tested from some origins
    t, index = first_hits(origins, dirs, boxes, candidates, t_max=t_max, ground=ground)
    assert t.shape == index.shape == dirs.shape[:2] and t.dtype == np.float32 and index.dtype == np.int64
    hits = 0
    for c in range(len(origins)):
        for r in range(dirs.shape[1]):
            want_t, want_i = reference_hit(origins[c], dirs[c, r], boxes, candidates[c], t_max, ground)
            assert index[c, r] == want_i, (c, r)
            if np.isfinite(want_t):
                hits += 1
                np.testing.assert_allclose(t[c, r], want_t, rtol=1e-5, atol=1e-5)
            else:
                assert np.isinf(t[c, r])
    assert hits > 50  # the scene is not trivially empty


def test_rays_starting_inside_a_box_or_under_the_ground_hit_at_zero():
    boxes = np.array([[0.0, 0.0, -10.0, 10.0, 10.0, 0.0]])
    origins = np.array([[5.0, 5.0, -5.0], [50.0, 50.0, 1.0]])
    dirs = np.array([[[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]]])
    t, index = first_hits(origins, dirs, boxes, np.ones((2, 1), bool))
    assert t.tolist() == [[0.0], [0.0]] and index.tolist() == [[0], [GROUND]]


def test_sphere_culling_keeps_exactly_the_boxes_within_reach():
    boxes, origins, _ = random_scene(3)
    radius = np.linspace(5, 40, len(origins))
    mask = cull_sphere(origins, radius, boxes)
    gap = np.maximum(
        np.maximum(boxes[None, :, :3] - origins[:, None], origins[:, None] - boxes[None, :, 3:]), 0
    )
    np.testing.assert_array_equal(mask, np.linalg.norm(gap, axis=-1) <= radius[:, None])
    assert mask.any() and not mask.all()


def test_candidates_shape_is_checked():
    with pytest.raises(ValueError, match="candidates"):
        first_hits(np.zeros((2, 3)), np.ones((2, 1, 3)), np.zeros((4, 6)), np.ones((2, 3), bool))
