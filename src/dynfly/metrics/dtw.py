"""Exact dynamic time warping: the SUM of Euclidean point distances along the optimal warping path.

This is the DTW of NDTW / SDTW (AerialVLN, VLN-CE, the DynFly paper), not the square root of a sum of squared
distances that ``dtaidistance`` and ``tslearn`` return. The recursion is the exact O(N*M) dynamic programme

    D[0, 0] = 0,  D[i, 0] = D[0, j] = inf,
    D[i, j] = |a[i-1] - b[j-1]|_2 + min(D[i-1, j-1], D[i-1, j], D[i, j-1]),   DTW(a, b) = D[N, M].

Two interchangeable backends compute it:

- ``numba``: a compiled row-by-row kernel (cached on disk after the first call), the default;
- ``numpy``: an anti-diagonal wavefront vectorised over the diagonal and over the batch.

Shapes: a path is ``[N, D]`` (D = 3 for NED positions in metres); a batch is ``[B, N, D]`` with optional lengths
``[B]`` for paths padded at the end. numpy arrays and torch tensors are both accepted; results are float64.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dynfly.compiled import njit_cached

BACKENDS: tuple[str, ...] = ("numba", "numpy")
DEFAULT_BACKEND: str = "numba"


def _as_array(x: Any, name: str) -> np.ndarray:
    """A float64 numpy view of a numpy array or torch tensor."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    arr = np.ascontiguousarray(x, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"dtw: {name} contains NaN or Inf")
    return arr


def _check_backend(backend: str | None) -> str:
    backend = DEFAULT_BACKEND if backend is None else backend
    if backend not in BACKENDS:
        raise ValueError(f"dtw backend must be one of {BACKENDS}, got {backend!r}")
    return backend


# ----------------------------------------------------------------------------------------------- numba backend
# finite-math flags without "nnan"/"ninf": the table relies on inf borders
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit_cached(fastmath=_FAST)
def _dtw_core_numba(a, b, n, m, prev, cur, cost):  # pragma: no cover - compiled
    """D[n, m] for a[:n] vs b[:m]; ``prev``, ``cur`` [>= m+1] and ``cost`` [>= m] are scratch rows."""
    dim = a.shape[1]
    prev[0] = 0.0
    for j in range(1, m + 1):
        prev[j] = np.inf
    for i in range(n):
        # distances of a[i] to every b[j]: no loop-carried dependency, so this loop vectorises
        if dim == 3:
            x, y, z = a[i, 0], a[i, 1], a[i, 2]
            for j in range(m):
                dx, dy, dz = x - b[j, 0], y - b[j, 1], z - b[j, 2]
                cost[j] = np.sqrt(dx * dx + dy * dy + dz * dz)
        else:
            for j in range(m):
                s = 0.0
                for k in range(dim):
                    d = a[i, k] - b[j, k]
                    s += d * d
                cost[j] = np.sqrt(s)
        cur[0] = np.inf
        left = np.inf
        for j in range(m):
            left = cost[j] + min(min(prev[j], prev[j + 1]), left)
            cur[j + 1] = left
        prev, cur = cur, prev
    return prev[m]


@njit_cached()
def _dtw_pair_numba(a, b):  # pragma: no cover - compiled
    m = b.shape[0]
    return _dtw_core_numba(a, b, a.shape[0], m, np.empty(m + 1), np.empty(m + 1), np.empty(m))


@njit_cached()
def _dtw_batch_numba(a, b, len_a, len_b):  # pragma: no cover - compiled
    m = b.shape[1]
    prev, cur, cost = np.empty(m + 1), np.empty(m + 1), np.empty(m)
    out = np.empty(a.shape[0])
    for p in range(a.shape[0]):
        out[p] = _dtw_core_numba(a[p], b[p], len_a[p], len_b[p], prev, cur, cost)
    return out


# ----------------------------------------------------------------------------------------------- numpy backend
def _dtw_batch_numpy(a: np.ndarray, b: np.ndarray, len_a: np.ndarray, len_b: np.ndarray) -> np.ndarray:
    """Anti-diagonal wavefront: cells with i + j = k depend only on diagonals k-1 and k-2.

    ``a`` [B, N, D], ``b`` [B, M, D]; padded cells beyond a pair's lengths are computed but never read back.
    """
    bsz, n, _ = a.shape
    m = b.shape[1]
    cost = np.sqrt(((a[:, :, None, :] - b[:, None, :, :]) ** 2).sum(-1))  # [B, N, M]
    # acc[:, i, j] holds D[i, j] of the padded (N+1) x (M+1) table
    acc = np.full((bsz, n + 1, m + 1), np.inf)
    acc[:, 0, 0] = 0.0
    for k in range(2, n + m + 1):
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        j = k - i
        best = np.minimum(np.minimum(acc[:, i - 1, j - 1], acc[:, i - 1, j]), acc[:, i, j - 1])
        acc[:, i, j] = cost[:, i - 1, j - 1] + best
    return acc[np.arange(bsz), len_a, len_b]


# ----------------------------------------------------------------------------------------------- public API
def dtw(a: Any, b: Any, *, backend: str | None = None) -> float:
    """Exact DTW between two paths ``a`` [N, D] and ``b`` [M, D]: the summed Euclidean cost of the best alignment.

    Identical paths give 0; the result is symmetric in ``a`` and ``b``; units are those of the inputs (metres).
    """
    a_arr, b_arr = _as_array(a, "a"), _as_array(b, "b")
    if a_arr.ndim != 2 or b_arr.ndim != 2 or a_arr.shape[1] != b_arr.shape[1]:
        raise ValueError(f"dtw expects paths [N, D] and [M, D], got shapes {a_arr.shape} and {b_arr.shape}")
    if len(a_arr) == 0 or len(b_arr) == 0:
        raise ValueError(f"dtw needs non-empty paths, got lengths {len(a_arr)} and {len(b_arr)}")
    if _check_backend(backend) == "numba":
        return float(_dtw_pair_numba(a_arr, b_arr))
    lengths_a = np.array([len(a_arr)])
    lengths_b = np.array([len(b_arr)])
    return float(_dtw_batch_numpy(a_arr[None], b_arr[None], lengths_a, lengths_b)[0])


def dtw_batch(
    a: Any, b: Any, len_a: Any = None, len_b: Any = None, *, backend: str | None = None
) -> np.ndarray:
    """Exact DTW of B aligned pairs: ``a`` [B, N, D] against ``b`` [B, M, D] -> ``[B]`` float64.

    ``len_a`` / ``len_b`` ([B] ints) give each pair's true lengths when paths are padded at the end
    (default: the full N and M). Only ``a[p, :len_a[p]]`` and ``b[p, :len_b[p]]`` are read.
    """
    a_arr, b_arr = _as_array(a, "a"), _as_array(b, "b")
    if (
        a_arr.ndim != 3
        or b_arr.ndim != 3
        or a_arr.shape[0] != b_arr.shape[0]
        or a_arr.shape[2] != b_arr.shape[2]
    ):
        raise ValueError(
            f"dtw_batch expects [B, N, D] and [B, M, D], got shapes {a_arr.shape} and {b_arr.shape}"
        )
    bsz, n, m = a_arr.shape[0], a_arr.shape[1], b_arr.shape[1]
    la = _lengths(len_a, bsz, n, "len_a")
    lb = _lengths(len_b, bsz, m, "len_b")
    if bsz == 0:
        return np.zeros(0)
    if _check_backend(backend) == "numba":
        return _dtw_batch_numba(a_arr, b_arr, la, lb)
    return _dtw_batch_numpy(a_arr, b_arr, la, lb)


def dtw_ragged(paths_a: list[Any], paths_b: list[Any], *, backend: str | None = None) -> np.ndarray:
    """Exact DTW of pairs of different lengths: ``paths_a[p]`` [N_p, D] against ``paths_b[p]`` [M_p, D] -> [P]."""
    if len(paths_a) != len(paths_b):
        raise ValueError(
            f"dtw_ragged needs as many paths on each side, got {len(paths_a)} and {len(paths_b)}"
        )
    a_list = [_as_array(p, f"paths_a[{i}]") for i, p in enumerate(paths_a)]
    b_list = [_as_array(p, f"paths_b[{i}]") for i, p in enumerate(paths_b)]
    if not a_list:
        return np.zeros(0)
    a_pad, la = _pad(a_list, "paths_a")
    b_pad, lb = _pad(b_list, "paths_b")
    return dtw_batch(a_pad, b_pad, la, lb, backend=backend)


def _lengths(lengths: Any, bsz: int, full: int, name: str) -> np.ndarray:
    if lengths is None:
        return np.full(bsz, full, dtype=np.int64)
    if hasattr(lengths, "detach"):
        lengths = lengths.detach().cpu().numpy()
    arr = np.asarray(lengths, dtype=np.int64).reshape(-1)
    if arr.shape[0] != bsz:
        raise ValueError(f"dtw_batch: {name} has {arr.shape[0]} entries for a batch of {bsz}")
    if np.any(arr < 1) or np.any(arr > full):
        raise ValueError(f"dtw_batch: {name} must lie in [1, {full}], got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def _pad(paths: list[np.ndarray], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``[N_p, D]`` paths into ``[P, max N, D]`` (zero padded) and their lengths ``[P]``."""
    dims = {p.shape[1] if p.ndim == 2 else -1 for p in paths}
    if len(dims) != 1 or -1 in dims:
        raise ValueError(
            f"dtw_ragged: every entry of {name} must be [N, D] with one D, got dims {sorted(dims)}"
        )
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    if np.any(lengths == 0):
        raise ValueError(f"dtw_ragged: {name} holds an empty path (index {int(np.argmin(lengths))})")
    out = np.zeros((len(paths), int(lengths.max()), dims.pop()))
    for i, p in enumerate(paths):
        out[i, : len(p)] = p
    return out, lengths
