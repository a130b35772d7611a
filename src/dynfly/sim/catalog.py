"""Target object categories of the embedded world: footprint and height ranges and OpenUAV-like captions.

Sizes are metres: ``length`` / ``width`` are the footprint side ranges, ``height`` the height range. A category's semantic
class id is ``schema.SEMANTIC_OBJECT0 + index`` where ``index`` is its position in :data:`CATEGORIES`.
"""

from __future__ import annotations

from dataclasses import dataclass

from dynfly.data import schema


@dataclass(frozen=True)
class Category:
    name: str
    length: tuple[float, float]  # footprint side along the street / long axis (min, max), metres
    width: tuple[float, float]  # footprint side across it (min, max); equal to ``length``: square footprint
    height: tuple[float, float]  # (min, max), metres
    captions: tuple[str, ...]
    on_street: bool  # placed on streets (vehicles, lamps) rather than in parks and plazas


CATEGORIES: tuple[Category, ...] = (
    Category(
        "car",
        (3.8, 4.6),
        (1.7, 1.9),
        (1.4, 1.8),
        (
            "A red sedan parked by the side of the road.",
            "A small white car standing on the street.",
            "A dark blue hatchback waiting at the curb.",
            "A silver car parked near the sidewalk.",
        ),
        True,
    ),
    Category(
        "bus",
        (10.0, 12.0),
        (2.5, 2.6),
        (3.2, 3.8),
        (
            "A long yellow bus stopped on the road.",
            "A city bus with large windows parked by the kerb.",
            "A green double door bus waiting at a stop.",
        ),
        True,
    ),
    Category(
        "truck",
        (6.0, 9.0),
        (2.4, 2.6),
        (3.0, 4.0),
        (
            "A white delivery truck parked on the street.",
            "A heavy orange truck with a closed cargo box.",
            "A grey pickup truck standing by the road.",
        ),
        True,
    ),
    Category(
        "lamp",
        (0.4, 0.6),
        (0.4, 0.6),
        (5.0, 7.0),
        (
            "A tall black street lamp at the corner.",
            "A metal lamp post beside the road.",
            "A slender street light with a round head.",
        ),
        True,
    ),
    Category(
        "person",
        (0.5, 0.7),
        (0.5, 0.7),
        (1.6, 1.9),
        (
            "A woman in a red coat standing on the ground.",
            "A man with a backpack waiting in the square.",
            "A child in a yellow shirt standing near the path.",
            "An old man in a grey jacket standing still.",
        ),
        False,
    ),
    Category(
        "tree",
        (3.0, 6.0),
        (3.0, 6.0),
        (6.0, 11.0),
        (
            "A large green tree with a wide crown.",
            "A tall oak tree standing alone in the park.",
            "A leafy tree next to a walkway.",
        ),
        False,
    ),
    Category(
        "bench",
        (1.6, 2.2),
        (0.6, 0.8),
        (0.9, 1.1),
        (
            "A wooden bench facing the lawn.",
            "A brown park bench under the open sky.",
            "A long grey bench beside the path.",
        ),
        False,
    ),
    Category(
        "statue",
        (1.5, 3.0),
        (1.5, 3.0),
        (3.0, 6.0),
        (
            "A bronze statue of a rider on a stone base.",
            "A white marble statue in the middle of the square.",
            "A dark statue of a standing figure on a plinth.",
        ),
        False,
    ),
    Category(
        "fountain",
        (4.0, 8.0),
        (4.0, 8.0),
        (1.5, 3.0),
        (
            "A round stone fountain with a small basin.",
            "A fountain spraying water in the plaza.",
            "A wide grey fountain surrounded by paving.",
        ),
        False,
    ),
    Category(
        "tent",
        (3.0, 5.0),
        (2.5, 4.0),
        (2.2, 3.0),
        (
            "A blue camping tent pitched on the grass.",
            "A white market tent with an open front.",
            "A small orange tent standing in the park.",
        ),
        False,
    ),
)

CATEGORY_NAMES: tuple[str, ...] = tuple(c.name for c in CATEGORIES)


def category_index(name: str) -> int:
    """Index of category ``name`` in :data:`CATEGORIES` (raises naming the known ones)."""
    if name not in CATEGORY_NAMES:
        raise ValueError(f"unknown object category {name!r}; known: {', '.join(CATEGORY_NAMES)}")
    return CATEGORY_NAMES.index(name)


def semantic_id(index: int) -> int:
    """The semantic class id of category ``index``."""
    return schema.SEMANTIC_OBJECT0 + index
