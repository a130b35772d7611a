"""Compiled kernels: ``numba.njit`` cached on disk (shared by the ray caster, the closed loop and the DTW backend),
and a uint8 lookup table kernel."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np


def njit_cached(
    fastmath: bool | set[str] = False, inline: str = "never"
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.njit(cache=True, nogil=True)``; where numba finds no writable cache directory, compiled per process.
    ``inline="always"`` inlines a helper into the compiled functions that call it (so that the compiler sees its
    callers' constant loop counts)."""

    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        options = {"nogil": True, "fastmath": fastmath, "inline": inline}
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:  # no writable cache location next to the source
            return numba.njit(cache=False, **options)(fn)

    return wrap


@njit_cached()
def _lookup_kernel(table, codes, out):  # pragma: no cover - compiled
    for i in range(codes.shape[0]):
        out[i] = table[codes[i]]


def lookup_uint8(table: np.ndarray, codes: np.ndarray) -> np.ndarray:
    """``table[codes]`` for uint8 ``codes`` of any shape and a 256-entry ``table`` (a memory-speed ``np.take``,
    which converts uint8 indices to intp first)."""
    if codes.dtype != np.uint8 or table.shape != (256,):
        raise ValueError(f"lookup_uint8: uint8 codes and a [256] table, got {codes.dtype} and {table.shape}")
    flat = np.ascontiguousarray(codes).reshape(-1)
    out = np.empty(flat.shape, table.dtype)
    _lookup_kernel(table, flat, out)
    return out.reshape(codes.shape)
