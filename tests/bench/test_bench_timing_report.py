"""The timing helper (call counts, calibration) and the report rows (ratio direction, pass / fail, JSON)."""

from __future__ import annotations

import json

import pytest

from dynfly.bench.report import Report, Row, latency_row, skipped, speedup_row
from dynfly.bench.timing import measure, measure_interleaved


def test_measure_calls_warmup_plus_repeats_times_number():
    calls = []
    t = measure(lambda: calls.append(1), repeats=4, warmup=2, number=3)
    assert len(calls) == 2 + 4 * 3
    assert t.number == 3 and len(t.samples) == 4
    assert t.best <= t.seconds and t.seconds > 0 and t.rate == pytest.approx(1 / t.seconds)


def test_measure_interleaved_alternates_the_samples():
    calls: list[str] = []
    a, b = (lambda: calls.append("a")), (lambda: calls.append("b"))
    t_a, t_b = measure_interleaved([a, b], repeats=3, warmup=2)
    assert calls == ["a", "a", "b", "b"] + ["a", "b"] * 3
    assert len(t_a.samples) == len(t_b.samples) == 3 and t_a.number == t_b.number == 1
    assert t_a.best <= t_a.seconds and t_b.best <= t_b.seconds
    with pytest.raises(ValueError, match="repeats"):
        measure_interleaved([a], repeats=0)


def test_measure_calibrates_number_to_the_sample_length():
    t = measure(lambda: sum(range(100)), repeats=1, warmup=1, min_sample_s=0.01)
    assert t.number > 1  # one tiny call is far shorter than 10 ms
    with pytest.raises(ValueError, match="repeats"):
        measure(lambda: None, repeats=0)


def test_latency_row_ratio_is_floor_over_measured():
    row = latency_row("s", "lat", measured_s=0.030, floor_name="floor", floor_s=0.020, target=0.67)
    assert row.value == pytest.approx(30.0) and row.peer_value == pytest.approx(20.0) and row.unit == "ms"
    assert row.ratio == pytest.approx(2 / 3) and row.passed is False  # 0.667 < 0.67
    assert latency_row("s", "lat", 0.025, "floor", 0.020, 0.67).passed is True


def test_speedup_row_and_skipped_rows():
    row = speedup_row("s", "x", ours=500.0, peer_name="peer", peer=20.0, unit="pairs/s", target=10.0)
    assert row.ratio == pytest.approx(25.0) and row.passed is True
    assert speedup_row("s", "x", 1.0, "p", 0.0, "u", 1.0).ratio is None
    gone = skipped("s", "cuda", "ms", "no CUDA device", target=1.0)
    assert gone.status == "skipped" and gone.passed is None and gone.value is None
    with pytest.raises(ValueError, match="status"):
        Row("s", "bad", 1.0, "u", status="maybe")


def test_report_json_round_trip_and_table(tmp_path, capsys):
    from rich.console import Console

    rows = [
        speedup_row("s", "fast", 4.0, "slow", 2.0, "it/s", 1.5),
        skipped("s", "gpu", "ms", "no CUDA device"),
    ]
    report = Report(rows, {"mode": "smoke"})
    path = report.write_json(tmp_path / "out" / "bench.json")
    data = json.loads(path.read_text())
    assert data["meta"]["mode"] == "smoke"
    assert data["rows"][0]["ratio"] == 2.0 and data["rows"][0]["passed"] is True
    assert data["rows"][1]["status"] == "skipped" and data["rows"][1]["passed"] is None
    report.print_table(Console(width=200, force_terminal=False))
    out = capsys.readouterr().out
    assert "fast" in out and "skipped: no CUDA device" in out


def test_skipped_bf16_sampling_rows_keep_their_units():
    """A CPU without native bf16 lists the bf16 rows it skips in the units the measured rows have."""
    from dynfly.bench.sampling import bf16_skipped
    from dynfly.bench.settings import BenchSettings

    rows = {r.name: r for r in bf16_skipped(BenchSettings.smoke_run())}
    assert {name: r.unit for name, r in rows.items()} == {
        "batch-1 latency bf16": "ms",
        "batch-16 throughput bf16": "traj/s",
    }
    assert all(
        r.status == "skipped" and r.note.startswith("the CPU has no native bf16") for r in rows.values()
    )
