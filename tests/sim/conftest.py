"""Tiny embedded worlds shared by the sim tests (generated once per session, a second or two each)."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.city import City
from dynfly.sim.source import EmbeddedSource

TINY = {
    "n_maps": 3,
    "unseen_maps": 1,
    "map_size": 200.0,
    "path_length": (40.0, 160.0),
    "resolution": 8,
    "episodes": {"train": 6, "val": 2, "test_seen": 8, "unseen_map": 6, "unseen_object": 6},
    "progress": False,
}


@pytest.fixture(scope="session")
def tiny_source(tmp_path_factory) -> EmbeddedSource:
    source = EmbeddedSource(tmp_path_factory.mktemp("embedded"), **TINY)
    source.episodes("train")
    return source


def box_city(boxes: list[list[float]], size: float = 200.0, object_rows: int = 0) -> City:
    """A hand-made city: ``boxes`` buildings, then ``object_rows`` trailing rows treated as objects of category 0."""
    arr = np.asarray(boxes, np.float64).reshape(-1, 6)
    nb = len(arr) - object_rows
    semantic = np.array([2] * nb + [3] * object_rows, np.uint8)
    return City("Hand", size, arr, semantic, nb, np.zeros(object_rows, np.int64), np.zeros((0, 4)))


@pytest.fixture
def make_city():
    """:func:`box_city` as a fixture (test modules here are not a package)."""
    return box_city
