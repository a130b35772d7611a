"""Boundary cases of the compiled slab tests, hand-computed: contact on a face or the ground plane, ties between a
box and the ground, segments ending exactly on a face; and ``box_distance`` against the clipped closest point."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.raycast import GROUND, box_distance, segment_collisions

# a building standing on the ground (NED: up is negative z)
BOX = np.array([[0.0, 0.0, -10.0, 10.0, 10.0, 0.0]])


@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_a_segment_starting_on_the_ground_plane_touches_it_at_zero(radius: float) -> None:
    """Starting exactly at the (raised) ground ``z = -radius``, in the open, moving up or level: contact at 0."""
    start = np.array([[50.0, 50.0, -radius], [50.0, 50.0, -radius]])
    ends = start + np.array([[0.0, 0.0, -10.0], [10.0, 0.0, 0.0]])
    frac, index = segment_collisions(start, ends, BOX, radius)
    assert frac.tolist() == [0.0, 0.0] and index.tolist() == [GROUND, GROUND]


def test_a_segment_starting_on_a_face_moving_away_touches_the_box_at_zero() -> None:
    """Boxes are closed: a start exactly on a face (here x = 10 and y = 0) is in contact, whichever way it goes."""
    starts = np.array([[10.0, 5.0, -5.0], [5.0, 0.0, -5.0]])
    ends = starts + np.array([[8.0, 0.0, 0.0], [0.0, -8.0, -2.0]])
    frac, index = segment_collisions(starts, ends, BOX)
    assert frac.tolist() == [0.0, 0.0] and index.tolist() == [0, 0]


def test_a_box_reached_as_close_as_the_ground_wins_the_tie() -> None:
    """A diagonal segment meets the box's bottom edge (x = 0, z = 0) just where it reaches the ground, at
    fraction 0.5 exactly (every number below is exact in float32); the box, not the ground, is the hit. Starting
    on the ground inside the box's footprint ties at 0: the box too."""
    starts = np.array([[-1.0, 5.0, -1.0], [5.0, 5.0, 0.0]])
    ends = np.array([[1.0, 5.0, 1.0], [5.0, 9.0, -4.0]])
    frac, index = segment_collisions(starts, ends, BOX)
    assert frac.tolist() == [0.5, 0.0] and index.tolist() == [0, 0]


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_segments_ending_exactly_on_a_face_hit_it_at_fraction_one(axis: int) -> None:
    """Segments square to a face, 8 m long (so ``8 * (1 / 8)`` is exactly 1), ending exactly on it: a hit at
    fraction 1 of that box. Their midpoints lie exactly half a length from the box, where rounding may put the
    distance a hair over the half length (the culling's slack must keep the box)."""
    rng = np.random.default_rng(axis)
    n = 64
    face = rng.uniform(-60.0, -12.0, n).astype(np.float32).astype(np.float64)
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)  # approaching the low face (+) or the high face (-)
    lo, hi = np.full((n, 3), -70.0), np.full((n, 3), -2.0)
    lo[:, axis] = np.where(sign > 0, face, face - 5.0)
    hi[:, axis] = np.where(sign > 0, face + 5.0, face)
    boxes = np.concatenate([lo, hi], axis=1)
    ends = rng.uniform(-60.0, -12.0, (n, 3)).astype(np.float32).astype(np.float64)
    ends[:, axis] = face
    starts = ends.copy()
    starts[:, axis] -= 8.0 * sign
    for i in range(n):
        frac, index = segment_collisions(starts[i : i + 1], ends[i : i + 1], boxes[i : i + 1])
        assert (frac[0], index[0]) == (1.0, 0), i


def test_box_distance_is_the_distance_to_the_clipped_closest_point() -> None:
    """Points inside (0), beside a face, past an edge and a corner, against two boxes; brute force by clipping."""
    boxes = np.array([BOX[0], [20.0, -5.0, -3.0, 22.0, 5.0, -1.0]])
    points = np.array(
        [[5.0, 5.0, -5.0], [12.0, 5.0, -5.0], [13.0, 14.0, -5.0], [-3.0, -4.0, 12.0], [21.0, 0.0, -2.0]]
    )
    got = box_distance(points, boxes)
    closest = np.clip(points[:, None], boxes[None, :, :3], boxes[None, :, 3:])
    want = np.linalg.norm(points[:, None] - closest, axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    assert got[0, 0] == 0.0 and got[4, 1] == 0.0 and got[1, 0] == pytest.approx(2.0)
    assert got[3, 0] == pytest.approx(13.0)  # (3, 4, 12) past the corner
