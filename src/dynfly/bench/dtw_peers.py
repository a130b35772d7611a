"""Section 3: dynfly's exact batched DTW against ``fastdtw`` (radius 1) and ``dtaidistance`` (its C paths).

Two workloads: many 8x8 pairs (the shape of open-loop waypoint comparisons) and a few episode-length ragged
pairs (300-500 points, NDTW of a flown path against its reference). Throughput is pairs per second.
``dtaidistance`` returns sqrt(sum of squared distances), a different quantity: it is a speed peer only; fastdtw
is approximate (never below the exact value), which the rows record as a check.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dynfly.bench.report import Row, skipped, speedup_row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure

SECTION = "3 DTW"
FASTDTW_TARGET = 10.0
DTAIDISTANCE_TARGET = 1.0


def random_walks(count: int, length: int, rng: np.random.Generator) -> np.ndarray:
    """``[count, length, 3]`` float64 random walks with ~1 m steps (NED metres)."""
    return np.cumsum(rng.normal(size=(count, length, 3)), axis=1)


def _fastdtw_fn():
    try:
        from fastdtw import fastdtw
    except ImportError:
        return None
    return lambda a, b: fastdtw(a, b, radius=1, dist=2)[0]


def _dtai():
    try:
        from dtaidistance import dtw, dtw_ndim
    except ImportError:
        return None
    return dtw_ndim if dtw.try_import_c(verbose=False) else None


def run(s: BenchSettings) -> list[Row]:
    rng = np.random.default_rng(0)
    fast, dtai = _fastdtw_fn(), _dtai()
    return [*_short_pair_rows(s, rng, fast, dtai), *_long_pair_rows(s, rng, fast, dtai)]


def _peer_row(
    figure: str,
    ours: float,
    peer_name: str,
    calls: Callable[[], object],
    pairs: int,
    target: float,
    repeats: int,
    warmup: int,
    details: dict,
) -> Row:
    """``ours`` (pairs/s) against the peer's ``pairs`` / the median seconds of ``calls()``."""
    peer = pairs / measure(calls, repeats=repeats, warmup=warmup).seconds
    return speedup_row(SECTION, figure, ours, peer_name, peer, "pairs/s", target, details=details)


def _short_pair_rows(s: BenchSettings, rng: np.random.Generator, fast, dtai) -> list[Row]:
    """Many 8x8 pairs against fastdtw, dtaidistance per pair, and dtaidistance's bulk OpenMP path."""
    from dynfly.metrics.dtw import dtw_batch

    n, reps = s.dtw_short_pairs, s.repeats
    a, b = random_walks(n, 8, rng), random_walks(n, 8, rng)
    dtw_batch(a[:2], b[:2])  # compiles / loads the kernel outside the timing
    ours = n / measure(lambda: dtw_batch(a, b), repeats=reps, warmup=1).seconds
    exact = dtw_batch(a, b)
    k = min(s.dtw_short_peer_pairs, n)
    rows: list[Row] = []
    if fast is None:
        rows.append(
            skipped(SECTION, "8x8 pairs vs fastdtw", "pairs/s", "fastdtw is not installed", FASTDTW_TARGET)
        )
    else:
        approx = np.array([fast(a[i], b[i]) for i in range(k)])
        details = {"pairs": n, "peer_pairs": k, "fastdtw_min_excess": float(np.min(approx - exact[:k]))}
        rows.append(
            _peer_row(
                "8x8 pairs vs fastdtw r=1",
                ours,
                "fastdtw (per pair)",
                lambda: [fast(a[i], b[i]) for i in range(k)],
                k,
                FASTDTW_TARGET,
                reps,
                0,
                details,
            )
        )
    if dtai is None:
        rows.append(
            skipped(SECTION, "8x8 pairs vs dtaidistance", "pairs/s", "dtaidistance C library missing")
        )
        return rows
    rows.append(
        _peer_row(
            "8x8 pairs vs dtaidistance",
            ours,
            "dtw_ndim.distance_fast (per pair)",
            lambda: [dtai.distance_fast(a[i], b[i]) for i in range(k)],
            k,
            DTAIDISTANCE_TARGET,
            reps,
            1,
            {"pairs": n, "peer_pairs": k},
        )
    )
    # dtaidistance's bulk C path: every pair among m series (m (m-1) / 2 DTWs), OpenMP-parallel
    m = max(8, int(np.sqrt(2 * n)))
    series = random_walks(m, 8, rng)
    pairs = m * (m - 1) // 2
    rows.append(
        _peer_row(
            "8x8 pairs vs dtaidistance bulk",
            ours,
            "dtw_ndim.distance_matrix_fast",
            lambda: dtai.distance_matrix_fast(series, compact=True),
            pairs,
            DTAIDISTANCE_TARGET,
            reps,
            1,
            {"series": m, "peer_pairs": pairs},
        )
    )
    return rows


def _long_pair_rows(s: BenchSettings, rng: np.random.Generator, fast, dtai) -> list[Row]:
    """A few episode-length ragged pairs against fastdtw (timed once: seconds per call) and dtaidistance."""
    from dynfly.metrics.dtw import dtw_ragged

    lo, hi = s.dtw_long_lengths
    p, reps = s.dtw_long_pairs, s.repeats
    la, lb = rng.integers(lo, hi + 1, size=p), rng.integers(lo, hi + 1, size=p)
    paths_a = [random_walks(1, int(x), rng)[0] for x in la]
    paths_b = [random_walks(1, int(x), rng)[0] for x in lb]
    ours = p / measure(lambda: dtw_ragged(paths_a, paths_b), repeats=reps, warmup=1).seconds
    exact = dtw_ragged(paths_a, paths_b)
    label = f"{lo}-{hi} point paths"
    rows: list[Row] = []
    if fast is None:
        rows.append(
            skipped(SECTION, f"{label} vs fastdtw", "pairs/s", "fastdtw is not installed", FASTDTW_TARGET)
        )
    else:
        approx = np.array([fast(x, y) for x, y in zip(paths_a, paths_b)])
        details = {
            "pairs": p,
            "fastdtw_max_overestimate": float(np.max(approx / exact - 1.0)),
            "fastdtw_min_excess": float(np.min(approx - exact)),
        }
        rows.append(
            _peer_row(
                f"{label} vs fastdtw r=1",
                ours,
                "fastdtw (per pair)",
                lambda: [fast(x, y) for x, y in zip(paths_a, paths_b)],
                p,
                FASTDTW_TARGET,
                1,
                0,
                details,
            )
        )
    if dtai is None:
        rows.append(skipped(SECTION, f"{label} vs dtaidistance", "pairs/s", "dtaidistance C library missing"))
    else:
        rows.append(
            _peer_row(
                f"{label} vs dtaidistance",
                ours,
                "dtw_ndim.distance_fast (per pair)",
                lambda: [dtai.distance_fast(x, y) for x, y in zip(paths_a, paths_b)],
                p,
                DTAIDISTANCE_TARGET,
                reps,
                1,
                {"pairs": p},
            )
        )
    return rows
