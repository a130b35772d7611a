"""The planner's geometry: line of sight sampled finely enough to see a clipped corner, routes through cell
centres, and an altitude profile that keeps the clearance over every roof it crosses."""

from __future__ import annotations

import numpy as np

from dynfly.sim.planner import Planner, segment_free


def test_segment_free_sees_a_corner_clipped_over_a_metre_and_a_half() -> None:
    """Cell 4 m, cell (5, 5) blocked (x, y in [20, 24)): the line y = x + 3 crosses its corner for x in [20, 21),
    1.4 m of segment, which sampling every cell / 4 finds and sampling every cell steps over."""
    free = np.ones((12, 12), bool)
    free[5, 5] = False
    assert not segment_free(free, np.array([0.0, 3.0]), np.array([40.0, 43.0]), 4.0)
    assert segment_free(free, np.array([0.0, 5.0]), np.array([40.0, 45.0]), 4.0)  # passes above the corner


def test_routes_turn_at_cell_centres() -> None:
    """A 4 m wall at x in [28, 32), y < 44 on a 4 m grid: the route from (10, 10) to (60, 10) goes round its end, its
    inner vertices at cell centres ((p / cell) % 1 == 0.5), its ends exactly where asked."""
    planner = Planner(
        np.array([[28.0, 0.0, -50.0, 32.0, 44.0, 0.0]]), 80.0, cell=4.0, clearance=3.0, cruise=None
    )
    route = planner.route(np.array([10.0, 10.0]), np.array([60.0, 10.0]), 20.0)
    assert route is not None and len(route) >= 3
    np.testing.assert_array_equal(route[0], [10.0, 10.0])
    np.testing.assert_array_equal(route[-1], [60.0, 10.0])
    np.testing.assert_array_equal((route[1:-1] / 4.0) % 1.0, 0.5)
    assert route[1:-1, 1].min() > 44.0 + 3.0  # round the wall's end with the clearance


def test_profile_keeps_the_clearance_over_a_roof_it_crosses() -> None:
    """A 10 m building between the take-off and a final leg flown at 5 m, cruise 20 m: over every (inflated) cell of
    the building the path flies at least 10 + 3 m, less what the 0.8 climb limit can lose between the profile's
    0.5 m samples."""
    planner = Planner(
        np.array([[30.0, 20.0, -10.0, 36.0, 40.0, 0.0]]), 80.0, cell=4.0, clearance=3.0, cruise=None
    )
    planned = planner.plan(
        np.array([5.0, 30.0, 0.0]), np.array([45.0, 30.0]), np.array([55.0, 30.0]), 5.0, 20.0, 0.0
    )
    assert planned is not None
    path, _ = planned
    altitude, under = -path[:, 2], planner.height_at(path[:, :2])
    over = under > 0
    assert over.sum() >= 10
    assert np.all(altitude[over] >= under[over] + 3.0 - 0.8 * 0.5)
    assert altitude[over].max() >= 13.0
    assert altitude.max() <= 20.0 + 1e-9
    np.testing.assert_allclose(altitude[-3:], 5.0)
