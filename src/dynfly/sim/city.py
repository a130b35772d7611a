"""Procedural cities: a street grid of blocks holding axis-aligned box buildings, open parks and plazas, and target
objects of the :mod:`~dynfly.sim.catalog` categories standing on the ground.

World frame NED, metres: the map covers ``x, y in [0, size]``, the ground is ``z = 0`` and heights are negative z.
Every box is ``[xmin, ymin, zmin, xmax, ymax, zmax]`` with ``zmax = 0`` (on the ground) and ``zmin = -height``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynfly.data import schema
from dynfly.sim.catalog import CATEGORIES, semantic_id

OPEN_BLOCK_SHARE = 0.2  # share of blocks left without buildings (parks and plazas)
MIN_OBJECTS_PER_CATEGORY = 3
OBJECT_AREA_PER_INSTANCE = 4000.0  # m^2 of map per object instance beyond the per-category minimum


@dataclass
class City:
    """One map. ``boxes[:n_buildings]`` are buildings, ``boxes[n_buildings:]`` the objects.

    boxes:    ``[N, 6]`` float64 ``[xmin, ymin, zmin, xmax, ymax, zmax]``, world NED metres.
    semantic: ``[N]`` uint8 semantic class of each box (``SEMANTIC_BUILDING`` or an object class).
    object_category: ``[N - n_buildings]`` int64 catalog index of each object.
    open_blocks: ``[K, 4]`` float64 ``[xmin, ymin, xmax, ymax]`` of the parks and plazas.
    """

    name: str
    size: float
    boxes: np.ndarray
    semantic: np.ndarray
    n_buildings: int
    object_category: np.ndarray
    open_blocks: np.ndarray

    @property
    def n_objects(self) -> int:
        return len(self.boxes) - self.n_buildings

    def object_box_index(self, k: int) -> int:
        """Row of object ``k`` in :attr:`boxes`."""
        return self.n_buildings + k

    def object_centres(self) -> np.ndarray:
        """``[n_objects, 3]`` box centres of the objects (world)."""
        b = self.boxes[self.n_buildings :]
        return 0.5 * (b[:, :3] + b[:, 3:])

    def objects_of(self, categories: list[int]) -> np.ndarray:
        """Object indices (into the object list) whose category is in ``categories``."""
        return np.flatnonzero(np.isin(self.object_category, categories))


def _grid_lines(
    size: float, rng: np.random.Generator, block: tuple[float, float], street: tuple[float, float]
):
    """``[(lo, hi), ...]`` extents of the blocks along one axis, streets between them and around the border."""
    blocks, x = [], rng.uniform(*street)
    while True:
        width = rng.uniform(*block)
        if x + width + street[0] > size:
            break
        blocks.append((x, x + width))
        x += width + rng.uniform(*street)
    return blocks


#: the tallest building a city can have (m); the planner's fixed cruise altitude clears it.
MAX_BUILDING_HEIGHT = 90.0


def _building_height(rng: np.random.Generator) -> float:
    kind = rng.random()
    if kind < 0.6:
        return float(rng.uniform(8.0, 30.0))
    if kind < 0.9:
        return float(rng.uniform(30.0, 55.0))
    return float(rng.uniform(55.0, MAX_BUILDING_HEIGHT))


def _buildings_in_block(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> list[list[float]]:
    """Boxes of 1-4 buildings on lots of the block ``[lo, hi]`` (xy corners)."""
    dims = hi - lo
    splits = [2 if d > 40.0 and rng.random() < 0.7 else 1 for d in dims]
    out = []
    for i in range(splits[0]):
        for j in range(splits[1]):
            lot_lo = lo + dims * np.array([i / splits[0], j / splits[1]])
            lot_dims = dims / np.array(splits)
            setback = rng.uniform(1.5, 4.0)
            avail = lot_dims - 2 * setback
            foot = avail * rng.uniform(0.6, 1.0, size=2)
            start = lot_lo + setback + (avail - foot) * rng.random(2)
            h = _building_height(rng)
            out.append([start[0], start[1], -h, start[0] + foot[0], start[1] + foot[1], 0.0])
    return out


def _overlaps(box: np.ndarray, others: list[np.ndarray], gap: float) -> bool:
    for o in others:
        if box[0] < o[3] + gap and o[0] < box[3] + gap and box[1] < o[4] + gap and o[1] < box[4] + gap:
            return True
    return False


def _object_box(category: int, centre_xy: np.ndarray, along_x: bool, rng: np.random.Generator) -> np.ndarray:
    """The ground-standing box of one object of ``category`` centred at ``centre_xy``, long side along x or y."""
    cat = CATEGORIES[category]
    length = rng.uniform(*cat.length)
    width = length if cat.width == cat.length else rng.uniform(*cat.width)
    half = np.array([length, width]) / 2 if along_x else np.array([width, length]) / 2
    h = rng.uniform(*cat.height)
    return np.array([*(centre_xy - half), -h, *(centre_xy + half), 0.0])


Lanes = list[tuple[float, float]]


def _place_objects(
    wanted: list[int],
    streets: dict[bool, tuple[Lanes, tuple[float, float]]],
    open_blocks: list[list[float]],
    rng: np.random.Generator,
) -> tuple[list[np.ndarray], list[int]]:
    """The boxes ``[6]`` and categories of the objects of ``wanted`` (catalog indices), each at the first of 50
    random sites whose box keeps 2 m from those placed before; one with no such site is left out. Street objects
    stand a quarter or three quarters across a lane of ``streets`` (along x: the lanes across y and the x
    extent they run along, and the same along y), the others inside an ``open_blocks`` ``[x0, y0, x1, y1]``."""
    objects: list[np.ndarray] = []
    categories: list[int] = []
    for cat in wanted:
        for _ in range(50):
            if CATEGORIES[cat].on_street:
                along_x = bool(rng.random() < 0.5)
                lanes, span = streets[along_x]
                lo, hi = lanes[rng.integers(len(lanes))]
                offset = (hi - lo) * rng.choice([0.25, 0.75]) + lo
                pos = rng.uniform(*span)
                centre = np.array([pos, offset]) if along_x else np.array([offset, pos])
            else:
                ob = open_blocks[rng.integers(len(open_blocks))]
                centre = rng.uniform([ob[0] + 4, ob[1] + 4], [ob[2] - 4, ob[3] - 4])
                along_x = bool(rng.random() < 0.5)
            box = _object_box(cat, centre, along_x, rng)
            if not _overlaps(box, objects, 2.0):
                objects.append(box)
                categories.append(cat)
                break
    return objects, categories


def generate_city(
    name: str,
    size: float,
    seed: int | list[int],
    block: tuple[float, float] = (35.0, 55.0),
    street: tuple[float, float] = (12.0, 18.0),
    n_objects: int | None = None,
) -> City:
    """A city covering ``[0, size]^2``: blocks of ``block`` side (m) between streets of ``street`` width (m).

    ``n_objects`` defaults to ``MIN_OBJECTS_PER_CATEGORY`` per category plus one per ``OBJECT_AREA_PER_INSTANCE``.
    """
    rng = np.random.default_rng(seed)
    xs, ys = _grid_lines(size, rng, block, street), _grid_lines(size, rng, block, street)
    if len(xs) < 2 or len(ys) < 2:
        raise ValueError(
            f"map_size={size} is too small for a street grid of blocks {block} m and streets {street} m"
        )
    cells = [(np.array([x0, y0]), np.array([x1, y1])) for x0, x1 in xs for y0, y1 in ys]
    n_open = max(2, round(OPEN_BLOCK_SHARE * len(cells)))
    open_ids = set(rng.choice(len(cells), size=n_open, replace=False).tolist())
    buildings: list[list[float]] = []
    open_blocks = []
    for k, (lo, hi) in enumerate(cells):
        if k in open_ids:
            open_blocks.append([lo[0], lo[1], hi[0], hi[1]])
        else:
            buildings.extend(_buildings_in_block(lo, hi, rng))

    street_x = [(xs[i][1], xs[i + 1][0]) for i in range(len(xs) - 1)]  # streets running along y (x extent)
    street_y = [(ys[i][1], ys[i + 1][0]) for i in range(len(ys) - 1)]  # streets running along x (y extent)
    span_x, span_y = (xs[0][0], xs[-1][1]), (ys[0][0], ys[-1][1])
    total = n_objects or MIN_OBJECTS_PER_CATEGORY * len(CATEGORIES) + round(
        size * size / OBJECT_AREA_PER_INSTANCE
    )
    wanted = [c for c in range(len(CATEGORIES)) for _ in range(MIN_OBJECTS_PER_CATEGORY)]
    wanted += rng.integers(0, len(CATEGORIES), size=max(0, total - len(wanted))).tolist()
    streets = {True: (street_y, span_x), False: (street_x, span_y)}  # by along_x: the lanes and their extent
    objects, categories = _place_objects(wanted, streets, open_blocks, rng)
    boxes = np.concatenate(
        [np.asarray(buildings, np.float64).reshape(-1, 6), np.asarray(objects).reshape(-1, 6)]
    )
    semantic = np.array(
        [schema.SEMANTIC_BUILDING] * len(buildings) + [semantic_id(c) for c in categories], dtype=np.uint8
    )
    return City(
        name=name,
        size=float(size),
        boxes=boxes,
        semantic=semantic,
        n_buildings=len(buildings),
        object_category=np.asarray(categories, np.int64),
        open_blocks=np.asarray(open_blocks, np.float64).reshape(-1, 4),
    )
