"""Exact DTW against a plain-Python dynamic programme, hand cases, both backends and the batch/ragged forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dynfly.metrics import dtw as dtw_module
from dynfly.metrics.dtw import dtw, dtw_batch, dtw_ragged

BACKENDS = list(dtw_module.BACKENDS)


def brute_force_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """The textbook recursion with Python loops: summed Euclidean cost of the best warping path."""
    n, m = len(a), len(b)
    table = [[math.inf] * (m + 1) for _ in range(n + 1)]
    table[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost = math.dist(a[i - 1], b[j - 1])
            table[i][j] = cost + min(table[i - 1][j - 1], table[i - 1][j], table[i][j - 1])
    return table[n][m]


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_pairs_match_brute_force(backend: str) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.normal(size=(int(rng.integers(1, 15)), 3)) * 5
        b = rng.normal(size=(int(rng.integers(1, 15)), 3)) * 5
        assert dtw(a, b, backend=backend) == pytest.approx(brute_force_dtw(a, b), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hand_cases(backend: str) -> None:
    line = np.stack([np.arange(6.0), np.zeros(6), np.zeros(6)], axis=1)
    assert dtw(line, line, backend=backend) == 0.0
    # a copy shifted 2 m sideways: every point matches its twin at 2 m, 6 pairs -> 12
    assert dtw(line, line + np.array([0.0, 2.0, 0.0]), backend=backend) == pytest.approx(12.0)
    # one point against a path: the distances to every point summed (3-4-5 triangles)
    single = np.array([[0.0, 0.0, 0.0]])
    path = np.array([[3.0, 4.0, 0.0], [0.0, 3.0, 4.0], [0.0, 0.0, 0.0]])
    assert dtw(single, path, backend=backend) == pytest.approx(10.0)
    # different lengths: the same segment sampled at 1 m and 0.5 m, 0.5 m off at every unmatched sample
    coarse = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    fine = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [1.5, 0, 0], [2.0, 0, 0]])
    assert dtw(coarse, fine, backend=backend) == pytest.approx(1.0)
    assert dtw(fine, coarse, backend=backend) == pytest.approx(1.0)


def test_is_a_sum_not_a_root_of_squares() -> None:
    a = np.zeros((2, 3))
    b = np.array([[3.0, 0, 0], [0, 4.0, 0]])
    assert dtw(a, b) == pytest.approx(7.0)  # sqrt(9 + 16) = 5 would be the other convention


@pytest.mark.parametrize("backend", BACKENDS)
def test_padded_batch_matches_pairs(backend: str) -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(6, 10, 3))
    b = rng.normal(size=(6, 8, 3))
    len_a = np.array([10, 1, 5, 7, 3, 10])
    len_b = np.array([8, 8, 1, 2, 6, 4])
    a[1, 1:] = 1e6  # padding must never be read
    got = dtw_batch(a, b, len_a, len_b, backend=backend)
    want = [brute_force_dtw(a[p, : len_a[p]], b[p, : len_b[p]]) for p in range(6)]
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_torch_input_and_ragged() -> None:
    rng = np.random.default_rng(2)
    paths_a = [rng.normal(size=(n, 3)) for n in (4, 9, 1)]
    paths_b = [rng.normal(size=(n, 3)) for n in (7, 2, 5)]
    want = [brute_force_dtw(x, y) for x, y in zip(paths_a, paths_b)]
    np.testing.assert_allclose(dtw_ragged(paths_a, paths_b), want, rtol=1e-12)
    assert dtw(torch.tensor(paths_a[0]), torch.tensor(paths_b[0])) == pytest.approx(want[0])
    np.testing.assert_allclose(
        dtw_batch(torch.tensor(paths_a[0])[None], torch.tensor(paths_b[0])[None]), want[:1], rtol=1e-12
    )


def test_backends_agree_on_long_paths() -> None:
    if "numba" not in BACKENDS:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(3)
    a = np.cumsum(rng.normal(size=(120, 3)), axis=0)
    b = np.cumsum(rng.normal(size=(90, 3)), axis=0)
    assert dtw(a, b, backend="numba") == pytest.approx(dtw(a, b, backend="numpy"), rel=1e-12)


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="shapes"):
        dtw(np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-empty"):
        dtw(np.zeros((0, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="len_b"):
        dtw_batch(np.zeros((2, 3, 3)), np.zeros((2, 3, 3)), None, [3, 4])
    with pytest.raises(ValueError, match="NaN"):
        dtw(np.full((2, 3), np.nan), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="backend"):
        dtw(np.zeros((2, 3)), np.zeros((2, 3)), backend="cuda")


def test_numpy_default_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dtw_module, "DEFAULT_BACKEND", "numpy")

    def not_numba(*args):
        raise AssertionError("the numba kernel ran with the numpy backend the default")

    monkeypatch.setattr(dtw_module, "_dtw_pair_numba", not_numba)
    a, b = np.zeros((3, 3)), np.ones((2, 3))
    assert dtw(a, b) == pytest.approx(brute_force_dtw(a, b))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("side", ["len_a", "len_b"])
def test_a_zero_length_is_refused(backend: str, side: str) -> None:
    """A length check relaxed to ``>= 0`` let a zero-length path through: its DTW came back inf (NDTW 0)
    silently instead of an error naming the lengths."""
    a, b = np.zeros((2, 3, 3)), np.ones((2, 4, 3))
    lengths = {"len_a": None, "len_b": None, side: [0, 2]}
    full = 3 if side == "len_a" else 4
    with pytest.raises(ValueError, match=rf"{side} must lie in \[1, {full}\], got \[0, 2\]"):
        dtw_batch(a, b, lengths["len_a"], lengths["len_b"], backend=backend)
