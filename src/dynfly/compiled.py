"""Compiled kernels: ``numba.njit`` cached on disk (shared by the ray caster, the closed loop and the DTW backend),
a uint8 lookup table kernel, and :func:`split_over_threads` to spread a kernel's independent items over cores."""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba
import numpy as np
import torch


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


# ------------------------------------------------------------------------------------------------ threads
_pool: tuple[int, ThreadPoolExecutor] | None = None  # (workers, pool)
_pool_lock = threading.Lock()


def _worker_pool(workers: int) -> ThreadPoolExecutor:
    """The process's kernel threads, grown to ``workers`` when more are asked for."""
    global _pool
    with _pool_lock:
        if _pool is None or _pool[0] < workers:
            old, _pool = _pool, (workers, ThreadPoolExecutor(workers, thread_name_prefix="dynfly-kernel"))
            if old is not None:
                old[1].shutdown(wait=False)
        return _pool[1]


def _forget_pool() -> None:
    """In a forked child the pool's threads do not exist: start a new pool when one is needed."""
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool)


def split_over_threads(
    run: Callable[[int, int], None], count: int, min_items: int, threads: int | None = None
) -> None:
    """Calls ``run(start, stop)`` on contiguous parts of ``range(count)``, concurrently: for kernels that release
    the GIL (``nogil``) and write disjoint outputs per item. ``threads`` parts at most (default: torch's intra-op
    thread count, ``torch.set_num_threads``), each of at least ``min_items`` items; the last part runs in the
    calling thread. Exceptions of any part are raised here."""
    threads = torch.get_num_threads() if threads is None else threads
    parts = max(1, min(threads, count // max(min_items, 1)))
    if parts == 1:
        run(0, count)
        return
    *others, (start, stop) = itertools.pairwise(count * k // parts for k in range(parts + 1))
    pool = _worker_pool(parts - 1)
    futures = [pool.submit(run, a, b) for a, b in others]
    run(start, stop)
    for future in futures:
        future.result()
