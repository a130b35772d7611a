"""The shared compiled helpers: the uint8 lookup kernel against numpy's fancy indexing."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.compiled import lookup_uint8


def test_lookup_equals_fancy_indexing_for_every_shape_and_code():
    table = (np.arange(256) / 2.55).astype(np.float32)
    codes = np.random.default_rng(0).integers(0, 256, (3, 5, 4, 4), dtype=np.uint8)
    codes[0, 0, 0, :2] = [0, 255]
    out = lookup_uint8(table, codes)
    assert out.dtype == np.float32 and out.shape == codes.shape
    np.testing.assert_array_equal(out, table[codes])
    np.testing.assert_array_equal(lookup_uint8(table, codes[:, ::2]), table[codes[:, ::2]])  # strided input
    assert lookup_uint8(table, np.zeros((0, 3), np.uint8)).shape == (0, 3)


def test_lookup_rejects_other_codes_or_tables():
    with pytest.raises(ValueError, match="uint8"):
        lookup_uint8(np.zeros(256, np.float32), np.zeros(3, np.int64))
    with pytest.raises(ValueError, match=r"\[256\]"):
        lookup_uint8(np.zeros(10, np.float32), np.zeros(3, np.uint8))
