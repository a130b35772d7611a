"""Section 3: dynfly's exact batched DTW against ``fastdtw`` (radius 1) and ``dtaidistance`` (its C paths).

Two workloads: many 8x8 pairs (the shape of open-loop waypoint comparisons) and a few episode-length ragged
pairs (300-500 points, NDTW of a flown path against its reference). Throughput is pairs per second.
``dtaidistance`` returns sqrt(sum of squared distances), a different quantity: it is a speed peer only; fastdtw
is approximate (never below the exact value), which the rows record as a check.
"""

from __future__ import annotations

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
    from dynfly.metrics.dtw import dtw_batch, dtw_ragged

    rng = np.random.default_rng(0)
    rows: list[Row] = []
    fast = _fastdtw_fn()
    dtai = _dtai()
    reps = s.repeats

    # ---- many 8x8 pairs
    n = s.dtw_short_pairs
    a, b = random_walks(n, 8, rng), random_walks(n, 8, rng)
    dtw_batch(a[:2], b[:2])  # compiles / loads the kernel outside the timing
    ours = n / measure(lambda: dtw_batch(a, b), repeats=reps, warmup=1).seconds
    exact = dtw_batch(a, b)
    k = min(s.dtw_short_peer_pairs, n)
    if fast is None:
        rows.append(
            skipped(SECTION, "8x8 pairs vs fastdtw", "pairs/s", "fastdtw is not installed", FASTDTW_TARGET)
        )
    else:
        approx = np.array([fast(a[i], b[i]) for i in range(k)])
        peer = k / measure(lambda: [fast(a[i], b[i]) for i in range(k)], repeats=reps, warmup=0).seconds
        rows.append(
            speedup_row(
                SECTION,
                "8x8 pairs vs fastdtw r=1",
                ours,
                "fastdtw (per pair)",
                peer,
                "pairs/s",
                FASTDTW_TARGET,
                details={
                    "pairs": n,
                    "peer_pairs": k,
                    "fastdtw_min_excess": float(np.min(approx - exact[:k])),
                },
            )
        )
    if dtai is None:
        rows.append(
            skipped(SECTION, "8x8 pairs vs dtaidistance", "pairs/s", "dtaidistance C library missing")
        )
    else:
        peer = (
            k
            / measure(
                lambda: [dtai.distance_fast(a[i], b[i]) for i in range(k)], repeats=reps, warmup=1
            ).seconds
        )
        rows.append(
            speedup_row(
                SECTION,
                "8x8 pairs vs dtaidistance",
                ours,
                "dtw_ndim.distance_fast (per pair)",
                peer,
                "pairs/s",
                DTAIDISTANCE_TARGET,
                details={"pairs": n, "peer_pairs": k},
            )
        )
        # dtaidistance's bulk C path: every pair among m series (m (m-1) / 2 DTWs), OpenMP-parallel
        m = max(8, int(np.sqrt(2 * n)))
        series = random_walks(m, 8, rng)
        pairs = m * (m - 1) // 2
        peer_bulk = (
            pairs
            / measure(lambda: dtai.distance_matrix_fast(series, compact=True), repeats=reps, warmup=1).seconds
        )
        rows.append(
            speedup_row(
                SECTION,
                "8x8 pairs vs dtaidistance bulk",
                ours,
                "dtw_ndim.distance_matrix_fast",
                peer_bulk,
                "pairs/s",
                DTAIDISTANCE_TARGET,
                details={"series": m, "peer_pairs": pairs},
            )
        )

    # ---- episode-length ragged pairs
    lo, hi = s.dtw_long_lengths
    p = s.dtw_long_pairs
    la, lb = rng.integers(lo, hi + 1, size=p), rng.integers(lo, hi + 1, size=p)
    paths_a = [random_walks(1, int(x), rng)[0] for x in la]
    paths_b = [random_walks(1, int(x), rng)[0] for x in lb]
    ours_long = p / measure(lambda: dtw_ragged(paths_a, paths_b), repeats=reps, warmup=1).seconds
    exact_long = dtw_ragged(paths_a, paths_b)
    label = f"{lo}-{hi} point paths"
    if fast is None:
        rows.append(
            skipped(SECTION, f"{label} vs fastdtw", "pairs/s", "fastdtw is not installed", FASTDTW_TARGET)
        )
    else:
        approx = np.array([fast(x, y) for x, y in zip(paths_a, paths_b)])
        peer = (
            p / measure(lambda: [fast(x, y) for x, y in zip(paths_a, paths_b)], repeats=1, warmup=0).seconds
        )
        rows.append(
            speedup_row(
                SECTION,
                f"{label} vs fastdtw r=1",
                ours_long,
                "fastdtw (per pair)",
                peer,
                "pairs/s",
                FASTDTW_TARGET,
                details={
                    "pairs": p,
                    "fastdtw_max_overestimate": float(np.max(approx / exact_long - 1.0)),
                    "fastdtw_min_excess": float(np.min(approx - exact_long)),
                },
            )
        )
    if dtai is None:
        rows.append(skipped(SECTION, f"{label} vs dtaidistance", "pairs/s", "dtaidistance C library missing"))
    else:
        peer = (
            p
            / measure(
                lambda: [dtai.distance_fast(x, y) for x, y in zip(paths_a, paths_b)], repeats=reps, warmup=1
            ).seconds
        )
        rows.append(
            speedup_row(
                SECTION,
                f"{label} vs dtaidistance",
                ours_long,
                "dtw_ndim.distance_fast (per pair)",
                peer,
                "pairs/s",
                DTAIDISTANCE_TARGET,
                details={"pairs": p},
            )
        )
    return rows
