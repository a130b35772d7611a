"""Compiled kernels: ``numba.njit`` cached on disk (shared by the ray caster, the closed loop and the DTW backend),
a uint8 lookup table kernel, and :func:`split_over_threads` to spread a kernel's independent items over cores."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import itertools
import os
import threading
import types
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch
from numba.core.caching import FunctionCache
from numba.core.dispatcher import Dispatcher


def njit_cached(
    fastmath: bool | set[str] = False, inline: str = "never"
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``numba.njit(nogil=True)`` cached on disk by :class:`KernelCache` (numba's cache, also keyed by what the
    kernel calls and reads from other modules); where numba finds no writable cache directory, compiled per
    process. ``inline="always"`` inlines a helper into the compiled functions that call it (so that the compiler
    sees its callers' constant loop counts)."""

    def wrap(fn: Callable[..., Any]) -> Callable[..., Any]:
        kernel = numba.njit(cache=False, nogil=True, fastmath=fastmath, inline=inline)(fn)
        with contextlib.suppress(RuntimeError):  # RuntimeError: no writable cache location near the source
            kernel._cache = KernelCache(fn)  # what numba.njit(cache=True) sets, with the wider key
        return kernel

    return wrap


class KernelCache(FunctionCache):
    """numba's on-disk cache of one kernel, its key widened by :func:`dependency_digest`.

    numba keys a cached kernel by its own bytecode and checks only its own file's timestamp, while the compiled
    kernels it calls (inlined or linked into it) and the constants it reads from other modules are frozen into
    the cached machine code: an edit to the ray caster's slab test left the renderer's cached kernels computing
    with the old one until the cache was deleted."""

    def _index_key(self, sig: Any, codegen: Any) -> tuple:
        return (*super()._index_key(sig, codegen), dependency_digest(self._py_func))


def dependency_digest(fn: Callable[..., Any]) -> str:
    """SHA-256 over what ``fn``'s code reads through its globals, followed into the compiled kernels it calls: the
    source files of those kernels and of the project's modules it names, and the values of the numbers, strings,
    tuples and arrays it reads (numba freezes them into the machine code)."""
    hasher, seen = hashlib.sha256(), set()

    def visit(code: types.CodeType, namespace: dict) -> None:
        for name in code.co_names:
            value = namespace.get(name)
            if isinstance(value, Dispatcher) and id(value) not in seen:
                seen.add(id(value))
                hasher.update(_file_digest(value.py_func.__code__.co_filename))
                visit(value.py_func.__code__, value.py_func.__globals__)
            elif isinstance(value, types.ModuleType) and value.__name__.split(".")[0] == __package__:
                hasher.update(_file_digest(value.__file__ or ""))
            elif isinstance(value, np.ndarray):
                hasher.update(f"{name}={value.dtype}{value.shape}".encode() + value.tobytes())
            elif _plain(value):
                hasher.update(f"{name}={value!r}".encode())
        for const in code.co_consts:
            if isinstance(const, types.CodeType):  # nested functions and comprehensions
                visit(const, namespace)

    visit(fn.__code__, fn.__globals__)
    return hasher.hexdigest()


def _plain(value: object) -> bool:
    """A number, string or tuple of them: a value whose ``repr`` is the same in every process."""
    if isinstance(value, tuple):
        return all(_plain(v) for v in value)
    return isinstance(value, (bool, int, float, complex, str, bytes, np.generic))


@functools.cache
def _file_digest(path: str) -> bytes:
    """SHA-256 of a source file's bytes (empty where it cannot be read: a kernel defined outside a file)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).digest()
    except OSError:
        return b""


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
