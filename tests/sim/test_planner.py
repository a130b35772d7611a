"""Reference paths: A* optimality, smoothing helpers, and planned episodes that are ~1 m spaced, collision-free,
and end where the detector first fires within 20 m of the target."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra

from dynfly.geometry import quat_to_yaw
from dynfly.sim.catalog import CATEGORIES
from dynfly.sim.city import generate_city
from dynfly.sim.detector import target_visible
from dynfly.sim.episodes import IMAGE_EVERY, sample_episode
from dynfly.sim.planner import Planner, astar, chaikin, chord_walk, resample, slope_envelope
from dynfly.sim.raycast import box_distance


def grid_cost(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> float:
    """Dijkstra on the same 8-connected graph (no corner cutting) as the reference for A*."""
    g = free.shape[1]
    graph = lil_matrix((free.size, free.size))
    for i in range(free.shape[0]):
        for j in range(g):
            if not free[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    ni, nj = i + di, j + dj
                    if (di or dj) and 0 <= ni < free.shape[0] and 0 <= nj < g and free[ni, nj]:
                        if di and dj and not (free[i, nj] and free[ni, j]):
                            continue
                        graph[i * g + j, ni * g + nj] = math.hypot(di, dj)
    return float(dijkstra(graph.tocsr(), indices=a[0] * g + a[1])[b[0] * g + b[1]])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_astar_is_optimal(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((14, 14)) > 0.3
    free[0, 0] = free[13, 13] = True
    path = astar(free, (0, 0), (13, 13))
    best = grid_cost(free, (0, 0), (13, 13))
    if np.isinf(best):
        assert path is None
        return
    cost = sum(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in itertools.pairwise(path))
    assert path[0] == (0, 0) and path[-1] == (13, 13)
    assert all(free[c] for c in path)
    np.testing.assert_allclose(cost, best, rtol=1e-9)


def test_resample_chaikin_and_envelope():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.4]])
    pts = resample(line, 1.0)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert len(pts) == 21 and np.allclose(np.delete(steps, 9), 20.4 / 20, atol=1e-9)  # equal arc steps
    assert 0.8 < steps[9] < 1.02  # the chord across the corner is a little shorter
    np.testing.assert_allclose(pts[[0, -1]], line[[0, -1]])
    smooth = chaikin(line, 2)
    np.testing.assert_allclose(smooth[[0, -1]], line[[0, -1]])
    last = smooth[-1] - smooth[-2]
    assert abs(last[0]) < 1e-12 and last[1] > 0  # the last segment keeps its direction
    req = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    env = slope_envelope(req, 1.0, 2.0)
    np.testing.assert_allclose(env, [4.0, 6.0, 8.0, 10.0, 8.0, 6.0])
    walk = chord_walk(np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 0.0, 3.7]]), 1.0)
    steps = np.linalg.norm(np.diff(walk, axis=0), axis=1)
    np.testing.assert_allclose(steps[:-1], 1.0, atol=1e-9)  # exact chords
    np.testing.assert_allclose(walk[[3, -1]], [[3.0, 0.0, 0.0], [3.0, 0.0, 3.7]])
    np.testing.assert_allclose(steps[-1], 0.7)  # a remainder over half a step keeps the end point
    corner = chord_walk(np.array([[0.0, 0.0], [2.5, 0.0], [2.5, 2.5]]), 1.0)
    np.testing.assert_allclose(np.linalg.norm(np.diff(corner, axis=0), axis=1)[:-1], 1.0, atol=1e-9)
    np.testing.assert_allclose(corner[3], [2.5, np.sqrt(0.75)])  # the chord from (2, 0) across the corner


@pytest.fixture(scope="module")
def planned():
    city = generate_city("Town01", 240.0, [3, 1000])
    planner = Planner(city.boxes, city.size)
    seen = [k for k in range(len(CATEGORIES))]
    eps = [
        sample_episode(city, planner, seen, (50.0, 250.0), np.random.default_rng([3, k]), f"e{k}")
        for k in range(12)
    ]
    return city, [e for e in eps if e is not None]


def test_planned_paths_are_metre_spaced_clear_and_end_at_the_stop(planned):
    city, episodes = planned
    assert len(episodes) >= 10
    for e in episodes:
        steps = np.linalg.norm(np.diff(e.reference, axis=0), axis=1)
        np.testing.assert_allclose(steps, 1.0, atol=1e-6)  # exact 1 m log frames (trimmed at a frame)
        assert 50.0 <= e.length <= 250.0
        clearance = float(box_distance(e.reference, city.boxes).min())
        assert clearance >= 0.5  # never closer than the drone radius to any box
        assert (e.reference[:, 2] < -1.0).all()  # above the ground
        end_dist = np.linalg.norm(e.reference[-1] - e.target_position)
        assert end_dist < 18.0  # within the stop distance, hence the 20 m success radius
        box = np.full(len(e.reference), e.extras["target_box"])
        fires = target_visible(e.reference, e.orientation, box, city.boxes, 18.0)
        assert fires[-1] and not fires[:-1].any()  # the reference ends where the detector first fires
        assert e.image_index.tolist() == list(range(0, len(e.reference), IMAGE_EVERY))
        d = np.diff(e.reference[:, :2], axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        err = np.angle(np.exp(1j * (quat_to_yaw(e.orientation[1:]) - yaw)))
        assert np.abs(err).max() < 1e-6  # heading = direction of arrival
        assert e.object_category in e.instruction or any(c in e.instruction for c in e.extras["captions"])


def test_planned_paths_take_off_low_climb_gently_and_cruise(planned):
    _, episodes = planned
    for e in episodes:
        h = -e.reference[:, 2]
        assert 1.5 <= h[0] <= 3.0  # take-off point near the ground
        assert h.max() > h[0] + 8.0  # climbs to a cruise altitude
        horizontal = np.linalg.norm(np.diff(e.reference[:, :2], axis=0), axis=1)
        dz = np.abs(np.diff(h))
        assert dz.max() < 0.95  # no vertical jumps (1 m steps)
        assert np.quantile(dz / horizontal, 0.98) <= 0.81  # climb / descent slope 0.8 (tight corners aside)


def test_the_planner_cruise_replaces_the_requested_one():
    # an empty 400 m field: a 300 m leg-to-leg flight climbs at slope 0.8 to the planner's cruise, whatever was asked
    start = np.array([20.0, 20.0, -2.0])
    leg_a, leg_b = np.array([320.0, 20.0]), np.array([340.0, 20.0])
    fixed = Planner(np.zeros((0, 6)), 400.0, cruise=50.0)
    for asked in (20.0, 80.0):
        path, _ = fixed.plan(start, leg_a, leg_b, 10.0, asked, 0.0)
        assert -path[:, 2].min() == pytest.approx(50.0, abs=1e-6)
        np.testing.assert_allclose(-path[-1, 2], 10.0, atol=1e-6)  # the final leg flown level
    assert Planner(np.zeros((0, 6)), 400.0, cruise=50.0).plan(start, leg_a, leg_b, 48.0, 20.0, 0.0)[0][
        :, 2
    ].min() == pytest.approx(-53.0, abs=1e-6)  # at least 5 m over the final leg
    free, _ = Planner(np.zeros((0, 6)), 400.0, cruise=None).plan(start, leg_a, leg_b, 10.0, 30.0, 0.0)
    assert -free[:, 2].min() == pytest.approx(30.0, abs=1e-6)  # None: each call's own cruise
    with pytest.raises(ValueError, match="cruise"):
        Planner(np.zeros((0, 6)), 400.0, cruise=2.0)
