"""The timing helper's figures on a fake clock: the median of per-call sample times, the fastest sample, and
the call count calibrated from the last warm-up call (no real time is measured or asserted)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from types import SimpleNamespace

import pytest

from dynfly.bench import timing
from dynfly.bench.timing import measure, measure_interleaved


class FakeClock:
    """``perf_counter`` that moves only when a timed call advances it."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def call(self, durations: Iterable[float]) -> Callable[[], None]:
        """A function whose successive calls each take the next of ``durations`` seconds."""
        it = iter(durations)

        def fn() -> None:
            self.now += next(it)

        return fn


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(timing, "time", SimpleNamespace(perf_counter=fake))
    return fake


def test_measure_reports_the_median_and_fastest_per_call_sample(clock: FakeClock) -> None:
    """Samples of 2 calls each at 1, 3, 2, 10, 4 s per call: median 3 (mean would be 4), fastest 1."""
    per_call = [1.0, 3.0, 2.0, 10.0, 4.0]
    fn = clock.call([100.0] + [d for d in per_call for _ in range(2)])  # one slow warm-up call, not timed
    t = measure(fn, repeats=5, warmup=1, number=2)
    assert t.samples == pytest.approx(tuple(per_call))
    assert t.seconds == pytest.approx(3.0) and t.best == pytest.approx(1.0) and t.number == 2
    assert t.rate == pytest.approx(1 / 3)


def test_measure_calibrates_number_from_the_last_warmup_call(clock: FakeClock) -> None:
    """Warm-ups of 1 s then 0.125 s and a 0.25 s minimum sample: two calls per sample."""
    fn = clock.call([1.0, 0.125] + [0.125] * 6)
    t = measure(fn, repeats=3, warmup=2, min_sample_s=0.25)
    assert t.number == 2 and t.seconds == pytest.approx(0.125)


def test_measure_interleaved_takes_each_functions_median(clock: FakeClock) -> None:
    """a's samples 1, 5, 2 and b's 4, 4, 7 (after a warm-up each): medians 2 and 4, fastest 1 and 4."""
    a = clock.call([50.0, 1.0, 5.0, 2.0])
    b = clock.call([60.0, 4.0, 4.0, 7.0])
    t_a, t_b = measure_interleaved([a, b], repeats=3, warmup=1)
    assert t_a.samples == pytest.approx((1.0, 5.0, 2.0)) and t_b.samples == pytest.approx((4.0, 4.0, 7.0))
    assert (t_a.seconds, t_a.best) == pytest.approx((2.0, 1.0))
    assert (t_b.seconds, t_b.best) == pytest.approx((4.0, 4.0))
