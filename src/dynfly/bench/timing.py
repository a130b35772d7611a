"""Wall-clock timing: the median over repeats after warm-up, with the inner call count calibrated per sample."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    """Seconds per call of a timed function.

    ``seconds``: median over ``samples`` (each the mean over ``number`` back-to-back calls); ``best``: the fastest.
    """

    seconds: float
    best: float
    samples: tuple[float, ...]
    number: int

    @property
    def rate(self) -> float:
        """Calls per second at the median."""
        return 1.0 / self.seconds


def measure(
    fn: Callable[[], object],
    *,
    repeats: int = 5,
    warmup: int = 1,
    number: int | None = None,
    min_sample_s: float = 0.02,
    sync: Callable[[], None] | None = None,
) -> Timing:
    """Time ``fn()``: ``warmup`` untimed calls, then ``repeats`` samples of ``number`` calls each.

    ``number=None`` calibrates it from the last warm-up call so that one sample lasts at least ``min_sample_s``.
    ``sync`` (e.g. ``torch.cuda.synchronize``) is called before every clock read, for asynchronous devices.
    """
    if repeats < 1:
        raise ValueError(f"measure: repeats must be >= 1, got {repeats}")
    if warmup < 0:
        raise ValueError(f"measure: warmup must be >= 0, got {warmup}")
    wait = sync or (lambda: None)
    last = 0.0
    for _ in range(warmup):
        wait()
        start = time.perf_counter()
        fn()
        wait()
        last = time.perf_counter() - start
    if number is None:
        number = max(1, math.ceil(min_sample_s / last)) if last > 0 else 1
    if number < 1:
        raise ValueError(f"measure: number must be >= 1, got {number}")
    samples = []
    for _ in range(repeats):
        wait()
        start = time.perf_counter()
        for _ in range(number):
            fn()
        wait()
        samples.append((time.perf_counter() - start) / number)
    return Timing(statistics.median(samples), min(samples), tuple(samples), number)


def measure_interleaved(
    fns: Sequence[Callable[[], object]],
    *,
    repeats: int = 5,
    warmup: int = 1,
    sync: Callable[[], None] | None = None,
) -> list[Timing]:
    """Time several functions side by side, one call per sample, their samples interleaved (``a b a b ...``)
    after ``warmup`` untimed calls of each: a change in the machine's load during the run (another process, a
    compiler's worker pool starting up) falls on all of them alike instead of on whichever ran then."""
    if repeats < 1:
        raise ValueError(f"measure_interleaved: repeats must be >= 1, got {repeats}")
    for fn in fns:
        for _ in range(warmup):
            fn()
    samples: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            samples[i].append(measure(fn, repeats=1, warmup=0, number=1, sync=sync).seconds)
    return [Timing(statistics.median(s), min(s), tuple(s), 1) for s in samples]
