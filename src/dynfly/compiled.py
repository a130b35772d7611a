"""Compiled kernels: ``numba.njit`` cached on disk, shared by the ray caster and the DTW backend."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba


def njit_cached(fastmath: bool | set[str] = False) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.njit(cache=True, nogil=True)``; where numba finds no writable cache directory, compiled per process."""

    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        try:
            return numba.njit(cache=True, nogil=True, fastmath=fastmath)(fn)
        except RuntimeError:  # no writable cache location next to the source
            return numba.njit(cache=False, nogil=True, fastmath=fastmath)(fn)

    return wrap
