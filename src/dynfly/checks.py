"""Checks of single setting values, each a :class:`~dynfly.errors.ConfigError` naming the setting and its value.

``setting`` is the name the user writes (``data.batch_size``, ``eval.success_radius``); booleans are rejected where
a number is asked for (``True`` is an ``int`` to Python).
"""

from __future__ import annotations

import math
from typing import Any

from dynfly.errors import ConfigError


def flag(setting: str, value: Any) -> bool:
    """The value of a true / false setting; anything else (``maybe``, ``1``, ``"false"``) is an error, where
    ``bool()`` would have made it True."""
    if not isinstance(value, bool):
        raise ConfigError(f"{setting}={value!r}: expected true or false")
    return value


def count(setting: str, value: Any, least: int, optional: bool = False) -> int | None:
    """An integer >= ``least`` (or None where ``optional``)."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(
            f"{setting}={value!r}: expected an integer >= {least}{' (or null)' if optional else ''}"
        )
    return value


def positive(setting: str, value: Any) -> float:
    """A finite number > 0."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (value > 0 and math.isfinite(value))
    ):
        raise ConfigError(f"{setting}={value!r}: expected a finite number > 0")
    return float(value)


def choice(setting: str, value: Any, known: tuple[str, ...]) -> str:
    """One of ``known``."""
    if value not in known:
        raise ConfigError(f"{setting}={value!r}: unknown; known: {', '.join(known)}")
    return value
