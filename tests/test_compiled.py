"""The shared compiled helpers: the uint8 lookup kernel against numpy's fancy indexing, and the split of a
kernel's items over threads."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from dynfly.compiled import lookup_uint8, split_over_threads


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


@pytest.mark.parametrize(
    ("count", "threads", "parts"), [(100, 3, 3), (100, 1, 1), (20, 4, 2), (7, 4, 1), (0, 2, 1)]
)
def test_split_covers_every_item_once_in_parts_of_the_minimum_size(count, threads, parts):
    seen = []
    lock = threading.Lock()

    def run(start: int, stop: int) -> None:
        with lock:
            seen.append((start, stop, threading.get_ident()))

    split_over_threads(run, count, min_items=8, threads=threads)
    assert len(seen) == parts
    assert sorted(i for a, b, _ in seen for i in range(a, b)) == list(range(count))
    assert all(b - a >= min(8, count) for a, b, _ in seen)
    # the last part runs in the calling thread, the others in the pool's
    mine = [(a, b) for a, b, who in seen if who == threading.get_ident()]
    assert mine == [(count * (parts - 1) // parts, count)]


def test_split_raises_what_a_part_raised():
    def run(start: int, stop: int) -> None:
        if start == 0:
            raise RuntimeError(f"part {start}-{stop} failed")

    with pytest.raises(RuntimeError, match="part 0-50 failed"):
        split_over_threads(run, 100, min_items=8, threads=2)


@pytest.mark.parametrize("dtype", [np.float64, np.uint8, np.int32])
def test_lookup_returns_the_tables_dtype_and_exact_values(dtype: type) -> None:
    """``lookup_uint8(table, codes)`` is ``table[codes]`` exactly, in the table's dtype (not rounded through
    float32: ``1 + 2^-40`` survives in float64, large int32 values stay integers)."""
    if dtype is np.float64:
        table = 1.0 + np.arange(256) * 2.0**-40
    elif dtype is np.uint8:
        table = (255 - np.arange(256)).astype(np.uint8)
    else:
        table = (np.arange(256) * 16_777_259 - 2**31 + 7).astype(np.int64).clip(-(2**31), 2**31 - 1)
    table = table.astype(dtype)
    codes = np.random.default_rng(0).integers(0, 256, (4, 3, 5), dtype=np.uint8)
    codes.flat[:2] = [0, 255]
    out = lookup_uint8(table, codes)
    assert out.dtype == table.dtype and out.shape == codes.shape
    np.testing.assert_array_equal(out, table[codes])
