"""Flat array form of cities and episodes (ragged arrays concatenated with offsets) for ``np.savez`` caching.

Keys are ``<prefix>.<field>``; strings are stored as fixed-width unicode arrays (no pickling).
"""

from __future__ import annotations

import numpy as np

from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.sim.catalog import CATEGORIES, CATEGORY_NAMES
from dynfly.sim.city import City


def _offsets(lengths: list[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)


def _cat(arrays: list[np.ndarray], width: tuple[int, ...], dtype) -> np.ndarray:
    return np.concatenate(arrays).astype(dtype) if arrays else np.zeros((0, *width), dtype)


def episodes_to_arrays(episodes: list[Episode], prefix: str) -> dict[str, np.ndarray]:
    """Arrays of rendered embedded episodes (``extras['target_box']`` is kept, captions come from the catalog)."""
    if any(e.depth is None or e.semantic is None for e in episodes):
        raise ValueError(f"episodes of {prefix!r} must be rendered before they are stored")
    views = episodes[0].depth.shape[1:] if episodes else (0, 0, 0)
    p = prefix + "."
    return {
        p + "id": np.array([e.episode_id for e in episodes], dtype=str),
        p + "map": np.array([e.map_name for e in episodes], dtype=str),
        p + "instruction": np.array([e.instruction for e in episodes], dtype=str),
        p + "category": np.array([e.object_category for e in episodes], dtype=str),
        p + "target": np.asarray([e.target_position for e in episodes], np.float64).reshape(-1, 3),
        p + "target_box": np.array([int(e.extras["target_box"]) for e in episodes], np.int64),
        p + "log_offsets": _offsets([len(e.reference) for e in episodes]),
        p + "reference": _cat([e.reference for e in episodes], (3,), np.float64),
        p + "orientation": _cat([e.orientation for e in episodes], (4,), np.float64),
        p + "frame_offsets": _offsets([e.n_frames for e in episodes]),
        p + "image_index": _cat([e.image_index for e in episodes], (), np.int64),
        p + "depth": _cat([e.depth for e in episodes], views, np.uint8),
        p + "semantic": _cat([e.semantic for e in episodes], views, np.uint8),
    }


def arrays_to_episodes(arrays: dict[str, np.ndarray], prefix: str, source: str = "") -> list[Episode]:
    """Inverse of :func:`episodes_to_arrays` (array views, no copies of the big arrays)."""
    p = prefix + "."
    lo, fo = arrays[p + "log_offsets"], arrays[p + "frame_offsets"]
    out = []
    for k, eid in enumerate(arrays[p + "id"].tolist()):
        category = str(arrays[p + "category"][k])
        out.append(
            Episode(
                episode_id=eid,
                map_name=str(arrays[p + "map"][k]),
                instruction=str(arrays[p + "instruction"][k]),
                object_category=category,
                target_position=arrays[p + "target"][k],
                reference=arrays[p + "reference"][lo[k] : lo[k + 1]],
                orientation=arrays[p + "orientation"][lo[k] : lo[k + 1]],
                image_index=arrays[p + "image_index"][fo[k] : fo[k + 1]],
                depth=arrays[p + "depth"][fo[k] : fo[k + 1]],
                semantic=arrays[p + "semantic"][fo[k] : fo[k + 1]],
                source=source,
                extras={
                    "target_box": int(arrays[p + "target_box"][k]),
                    "captions": list(CATEGORIES[CATEGORY_NAMES.index(category)].captions),
                },
            )
        )
    return out


def cities_to_arrays(cities: list[City]) -> dict[str, np.ndarray]:
    return {
        "city.name": np.array([c.name for c in cities], dtype=str),
        "city.size": np.array([c.size for c in cities], np.float64),
        "city.n_buildings": np.array([c.n_buildings for c in cities], np.int64),
        "city.box_offsets": _offsets([len(c.boxes) for c in cities]),
        "city.boxes": _cat([c.boxes for c in cities], (6,), np.float64),
        "city.semantic": _cat([c.semantic for c in cities], (), np.uint8),
        "city.open_offsets": _offsets([len(c.open_blocks) for c in cities]),
        "city.open_blocks": _cat([c.open_blocks for c in cities], (4,), np.float64),
    }


def arrays_to_cities(arrays: dict[str, np.ndarray]) -> list[City]:
    bo, oo = arrays["city.box_offsets"], arrays["city.open_offsets"]
    out = []
    for k, name in enumerate(arrays["city.name"].tolist()):
        boxes = arrays["city.boxes"][bo[k] : bo[k + 1]]
        semantic = arrays["city.semantic"][bo[k] : bo[k + 1]]
        nb = int(arrays["city.n_buildings"][k])
        out.append(
            City(
                name=name,
                size=float(arrays["city.size"][k]),
                boxes=boxes,
                semantic=semantic,
                n_buildings=nb,
                object_category=(semantic[nb:].astype(np.int64) - schema.SEMANTIC_OBJECT0),
                open_blocks=arrays["city.open_blocks"][oo[k] : oo[k + 1]],
            )
        )
    return out
