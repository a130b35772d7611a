"""Value checks of the planner's height grid, clearance, and city storage round trips."""

from __future__ import annotations

import numpy as np

from dynfly.data import schema
from dynfly.sim.city import City
from dynfly.sim.planner import Planner, height_grid
from dynfly.sim.storage import arrays_to_cities, cities_to_arrays


def test_height_grid_inflated_cells() -> None:
    """Guards height_grid's floor/ceil cell bounds (a box grown by 3 m over x, y in [7, 15) covers cells 7..14)."""
    grid = height_grid(np.array([[10.0, 10.0, -5.0, 12.0, 12.0, 0.0]]), 30.0, 1.0, 3.0)
    assert grid.shape == (30, 30)
    rows, cols = np.nonzero(grid)
    assert sorted(set(rows.tolist())) == list(range(7, 15))
    assert sorted(set(cols.tolist())) == list(range(7, 15))
    assert len(rows) == 8 * 8
    np.testing.assert_array_equal(grid[rows, cols], 5.0)


def test_free_at_keeps_vertical_clearance() -> None:
    """Guards free_at dropping the vertical clearance over a box (10 m box, 3 m clearance: 12 m blocked, 13 m free)."""
    planner = Planner(
        np.array([[20.0, 20.0, -10.0, 24.0, 24.0, 0.0]]), 60.0, cell=2.0, clearance=3.0, cruise=None
    )
    i, j = planner.cell_of(np.array([22.0, 22.0]))
    assert planner.heights[i, j] == 10.0
    assert not planner.free_at(12.0)[i, j]
    assert planner.free_at(13.0)[i, j]
    assert planner.free_at(3.0)[0, 0]


def test_city_storage_keeps_object_category() -> None:
    """Guards arrays_to_cities recovering object categories with a wrong semantic offset."""
    boxes = np.array(
        [[0, 0, -10, 10, 10, 0], [20, 20, -2, 22, 22, 0], [30, 30, -1, 31, 31, 0], [40, 40, -1, 41, 41, 0]],
        np.float64,
    )
    category = np.array([0, 4, 2], np.int64)
    semantic = np.concatenate([[schema.SEMANTIC_BUILDING], schema.SEMANTIC_OBJECT0 + category]).astype(
        np.uint8
    )
    city = City("Hand", 100.0, boxes, semantic, 1, category, np.zeros((0, 4)))
    (back,) = arrays_to_cities(cities_to_arrays([city]))
    np.testing.assert_array_equal(back.object_category, category)
    np.testing.assert_array_equal(back.boxes, boxes)
    assert back.n_buildings == 1
