"""The single-value setting checks: what passes comes back unchanged, what does not is named with its value."""

from __future__ import annotations

import math

import pytest

from dynfly.checks import count, flag, positive
from dynfly.errors import ConfigError


def test_flag_takes_only_booleans() -> None:
    assert flag("a.b", True) is True and flag("a.b", False) is False
    for value in ("false", "maybe", 1, 0, None):  # bool("false") and bool(1) are True
        with pytest.raises(ConfigError, match=rf"^a\.b={value!r}: expected true or false$"):
            flag("a.b", value)


def test_count_takes_integers_from_least() -> None:
    assert count("data.batch_size", 1, 1) == 1 and count("data.history", 0, 0) == 0
    assert count("eval.steps", None, 1, optional=True) is None
    for value in (0, -3, 2.0, "4", True, None):
        with pytest.raises(ConfigError, match=rf"^data\.batch_size={value!r}: expected an integer >= 1$"):
            count("data.batch_size", value, 1)
    with pytest.raises(ConfigError, match=r"^eval\.steps=0: expected an integer >= 1 \(or null\)$"):
        count("eval.steps", 0, 1, optional=True)


def test_positive_takes_finite_numbers_above_zero() -> None:
    assert positive("eval.success_radius", 20) == 20.0 and positive("eval.ndtw_eta", 0.5) == 0.5
    for value in (0, -1.0, math.inf, math.nan, "3", True, None):
        with pytest.raises(ConfigError, match=rf"^eval\.ndtw_eta={value!r}: expected a finite number > 0$"):
            positive("eval.ndtw_eta", value)
