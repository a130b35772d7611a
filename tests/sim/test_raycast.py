"""The compiled slab tests against a per-segment float64 reference over every box: first hits, ground, culling."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.raycast import GROUND, MISS, segment_collisions


def reference_hit(start, end, boxes, radius):
    """``(fraction, index)`` of the first contact of one segment, by a float64 slab test over all the boxes
    grown by ``radius`` and the ground raised to ``z = -radius``."""
    direction, ground = end - start, -radius
    grown = boxes + radius * np.array([-1, -1, -1, 1, 1, 1])
    best, index = np.inf, MISS
    with np.errstate(divide="ignore", invalid="ignore"):
        for m, box in enumerate(grown):
            t1, t2 = (box[:3] - start) / direction, (box[3:] - start) / direction
            near = max(np.nanmax(np.minimum(t1, t2)), 0.0)
            far = np.nanmin(np.maximum(t1, t2))
            if far >= near and near < best:
                best, index = near, m
    if start[2] >= ground:
        t_g = 0.0
    elif direction[2] > 1e-9:
        t_g = (ground - start[2]) / direction[2]
    else:
        t_g = np.inf
    if t_g < best:
        best, index = t_g, GROUND
    return (best, index) if best <= 1.0 else (np.inf, MISS)


def random_segments(seed: int, n_boxes: int = 30, n_segments: int = 500):
    rng = np.random.default_rng(seed)
    lo = np.column_stack([rng.uniform(0, 90, (n_boxes, 2)), -rng.uniform(5, 40, n_boxes)])
    boxes = np.column_stack([lo, lo[:, :2] + rng.uniform(2, 12, (n_boxes, 2)), np.zeros(n_boxes)])
    starts = np.column_stack([rng.uniform(-10, 100, (n_segments, 2)), -rng.uniform(1, 50, n_segments)])
    moves = rng.normal(size=(n_segments, 3)) * rng.uniform(1, 30, (n_segments, 1))
    moves[:3] = [[30.0, 0.0, 0.0], [0.0, 0.0, 60.0], [0.0, -30.0, 0.0]]  # axis-parallel (zero components)
    return boxes, starts, starts + moves


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_segment_collisions_match_the_reference(seed, radius):
    boxes, starts, ends = random_segments(seed)
    frac, index = segment_collisions(starts, ends, boxes, radius)
    assert frac.shape == index.shape == (len(starts),) and index.dtype == np.int64
    hits = 0
    for i in range(len(starts)):
        want_t, want_i = reference_hit(starts[i], ends[i], boxes, radius)
        assert index[i] == want_i, i
        if np.isfinite(want_t):
            hits += want_i >= 0
            np.testing.assert_allclose(frac[i], want_t, rtol=1e-5, atol=1e-5)
        else:
            assert np.isinf(frac[i])
    assert hits > 20  # the boxes are hit, not only the ground


def test_segments_starting_inside_a_box_or_under_the_ground_hit_at_zero():
    boxes = np.array([[0.0, 0.0, -10.0, 10.0, 10.0, 0.0]])
    starts = np.array([[5.0, 5.0, -5.0], [50.0, 50.0, 1.0]])
    ends = starts + np.array([[10.0, 0.0, 0.0], [0.0, 0.0, -10.0]])
    frac, index = segment_collisions(starts, ends, boxes)
    assert frac.tolist() == [0.0, 0.0] and index.tolist() == [0, GROUND]


def _chained_paths(seed: int, drones: int = 60, legs: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``drones`` paths of ``legs`` joined segments each among random boxes, flattened path after path."""
    boxes, starts, _ = random_segments(seed, n_segments=drones)
    rng = np.random.default_rng(seed + 10)
    points = starts[:, None] + np.cumsum(rng.normal(size=(drones, legs + 1, 3)) * 6.0, axis=1)
    points[:, 0] = starts
    return boxes, points[:, :-1].reshape(-1, 3), points[:, 1:].reshape(-1, 3)


@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_culling_groups_of_segments_changes_no_hit(radius):
    boxes, starts, ends = _chained_paths(3)
    frac, index = segment_collisions(starts, ends, boxes, radius)
    assert (index >= 0).sum() > 20
    for group in (2, 5, 7, len(starts)):
        grouped_frac, grouped_index = segment_collisions(starts, ends, boxes, radius, group=group)
        np.testing.assert_array_equal(grouped_frac, frac, err_msg=f"group {group}")
        np.testing.assert_array_equal(grouped_index, index, err_msg=f"group {group}")
    for i in range(0, len(starts), 7):
        assert index[i] == reference_hit(starts[i], ends[i], boxes, radius)[1], i
