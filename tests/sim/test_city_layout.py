"""The city generator's layout: the street grid keeps a street around the border, objects stand clear of the
buildings with their long side along the street, and a map too small for two blocks a side is refused."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.catalog import CATEGORIES
from dynfly.sim.city import _grid_lines, _place_objects, generate_city

BLOCK, STREET = (35.0, 55.0), (12.0, 18.0)


@pytest.mark.parametrize("seed", range(20))
def test_grid_lines_leave_a_street_on_both_borders(seed: int) -> None:
    """Blocks of 35-55 m with 12-18 m streets between them, and at least one street width before the first block
    and after the last one inside the map."""
    blocks = _grid_lines(200.0, np.random.default_rng(seed), BLOCK, STREET)
    lo, hi = np.array(blocks).T
    assert lo[0] >= STREET[0] and lo[0] <= STREET[1]
    assert hi[-1] + STREET[0] <= 200.0
    assert np.all((hi - lo >= BLOCK[0]) & (hi - lo <= BLOCK[1]))
    gaps = lo[1:] - hi[:-1]
    assert np.all((gaps >= STREET[0]) & (gaps <= STREET[1]))


def test_grid_lines_fill_the_map() -> None:
    """No room for one more block is left beyond the last street: the next block would cross the border street."""
    for seed in range(20):
        blocks = _grid_lines(200.0, np.random.default_rng(seed), BLOCK, STREET)
        assert 200.0 - blocks[-1][1] < STREET[1] + BLOCK[1] + STREET[0]


def _intersects(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(a[0] < b[3] and b[0] < a[3] and a[1] < b[4] and b[1] < a[4])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_objects_stand_clear_of_buildings_on_the_ground(seed: int) -> None:
    city = generate_city("T", 300.0, seed)
    buildings, objects = city.boxes[: city.n_buildings], city.boxes[city.n_buildings :]
    assert city.n_objects > 0
    for obj in objects:
        assert not any(_intersects(obj, b) for b in buildings)
    assert np.all(objects[:, 5] == 0.0) and np.all(objects[:, 2] < 0.0)
    assert np.all((objects[:, :2] >= 0.0) & (objects[:, 3:5] <= 300.0))


def test_street_objects_lie_along_their_street_a_quarter_across() -> None:
    """One street along x (its lane ``y in [100, 116]``) and one along y (``x in [100, 116]``): every vehicle
    stands a quarter or three quarters across its lane, its long side along the street."""
    bus = next(i for i, c in enumerate(CATEGORIES) if c.name == "bus")
    lane = (100.0, 116.0)
    streets = {True: ([lane], (0.0, 300.0)), False: ([lane], (0.0, 300.0))}
    boxes, categories = _place_objects(
        [bus] * 12, streets, [[0.0, 0.0, 50.0, 50.0]], np.random.default_rng(0)
    )
    assert categories == [bus] * len(boxes) and len(boxes) >= 6
    quarter_lines = {104.0, 112.0}
    orientations = set()
    for box in boxes:
        centre = 0.5 * (box[:2] + box[3:5])
        extent = box[3:5] - box[:2]
        along_x = bool(extent[0] > extent[1])
        orientations.add(along_x)
        across = centre[1] if along_x else centre[0]  # the lane coordinate of a street running along x: y
        assert min(abs(across - q) for q in quarter_lines) < 1e-9
        assert extent.max() >= CATEGORIES[bus].length[0] and extent.min() <= CATEGORIES[bus].width[1]
    assert orientations == {True, False}


def test_park_objects_keep_four_metres_inside_their_block() -> None:
    person = next(i for i, c in enumerate(CATEGORIES) if not c.on_street)
    park = [20.0, 40.0, 60.0, 90.0]
    boxes, _ = _place_objects(
        [person] * 10, {True: ([], (0, 0)), False: ([], (0, 0))}, [park], np.random.default_rng(3)
    )
    centres = np.array([0.5 * (b[:2] + b[3:5]) for b in boxes])
    assert np.all(centres >= np.array([24.0, 44.0])) and np.all(centres <= np.array([56.0, 86.0]))


def test_a_map_of_one_block_a_side_is_refused() -> None:
    with pytest.raises(ValueError, match=r"map_size=100(\.0)? is too small"):
        generate_city("T", 100.0, [0, 0])
