"""The memory section's figures: which measure each row reports, the delta over the pre-call RSS taken from the
peak, and the settings handed to the job subprocess surviving their JSON round trip."""

from __future__ import annotations

import pytest
import torch

from dynfly.bench import memory
from dynfly.bench.settings import BenchSettings

RESULT = {
    "peak_rss": 300e6,
    "before_rss": 100e6,
    "delta": 200e6,
    "cuda_peak": None,
    "delta_is_the_calls_own": True,
}


@pytest.mark.parametrize("subprocess", [True, False])
def test_rows_report_the_peak_in_a_subprocess_and_the_delta_in_process(monkeypatch, subprocess: bool) -> None:
    """Peak 300 MB over 100 MB before the call: a fresh process reports the peak, in-process the 200 MB delta."""
    monkeypatch.setattr(memory, "run_job_subprocess", lambda job, s: dict(RESULT))
    monkeypatch.setattr(memory, "measure_job", lambda job, s: dict(RESULT))
    rows = memory.run(BenchSettings.smoke_run(memory_subprocess=subprocess))
    assert len(rows) == len(memory.JOBS)
    for row in rows:
        assert row.unit == "MB" and row.value == pytest.approx(300.0 if subprocess else 200.0)
        assert row.name.endswith("peak RSS" if subprocess else "RSS delta")
        assert row.details["peak_rss_mb"] == pytest.approx(300.0)
        assert row.details["delta_mb"] == pytest.approx(200.0) and row.details["cuda_peak_mb"] is None
        assert "200.0 MB" in row.note
    assert rows[2].name.startswith("sampling batch 16 ")


def _measured(monkeypatch, device: str, rss: list[float], peaks: list[float], resets: bool) -> dict:
    """:func:`memory.measure_job` of a job on ``device`` whose RSS and peak reads return ``rss`` and ``peaks`` in
    turn, on a machine that can (``resets``) or cannot restart the process's peak."""
    rss_reads, peak_reads = iter(rss), iter(peaks)
    monkeypatch.setattr(memory, "_prepare", lambda job, s: (lambda: None, torch.device(device)))
    monkeypatch.setattr(memory, "rss_bytes", lambda: next(rss_reads))
    monkeypatch.setattr(memory, "peak_rss_bytes", lambda: next(peak_reads))
    monkeypatch.setattr(memory, "reset_peak_rss", lambda: resets)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # a CUDA machine: the device decides
    return memory.measure_job("sample_batch1", BenchSettings.smoke_run())


def test_measure_job_delta_is_the_calls_peak_over_the_pre_call_rss(monkeypatch) -> None:
    """A process that peaked at 500 MB while building, 100 MB just before the call, a 400 MB peak during it and
    150 MB after: delta 300 MB (the call's own), peak RSS 500 MB (the process's)."""
    result = _measured(monkeypatch, "cpu", rss=[100e6, 150e6], peaks=[500e6, 400e6], resets=True)
    assert result == {
        "peak_rss": 500e6,
        "before_rss": 100e6,
        "delta": 300e6,
        "cuda_peak": None,  # a CPU job on a CUDA machine has no CUDA peak
        "delta_is_the_calls_own": True,
    }


def test_measure_job_peaks_never_fall_below_the_rss_after_the_call(monkeypatch) -> None:
    """``VmHWM`` lags the live RSS: a peak read of 140 MB after the call with 150 MB resident counts 150 MB."""
    result = _measured(monkeypatch, "cpu", rss=[100e6, 150e6], peaks=[120e6, 140e6], resets=True)
    assert (result["peak_rss"], result["delta"]) == (150e6, 50e6)


def test_an_unreset_peak_is_said_to_hold_earlier_highs(monkeypatch) -> None:
    monkeypatch.setattr(
        memory, "measure_job", lambda job, s: {**RESULT, "delta_is_the_calls_own": False}
    )  # a peak that could not be restarted
    rows = memory.run(BenchSettings.smoke_run(memory_subprocess=False))
    assert all(
        "may hold earlier highs" in r.note and r.details["delta_is_the_calls_own"] is False for r in rows
    )


def test_the_in_process_delta_is_not_an_earlier_peak() -> None:
    """A 400 MB array made and freed before the job raises the process's peak; the in-process delta of a batch-1
    sample stays far below it where the peak can be restarted (Linux)."""
    if not memory.reset_peak_rss():
        pytest.skip("this system cannot restart a process's peak RSS")
    block = bytearray(400 << 20)
    block[:: 1 << 12] = b"x" * len(block[:: 1 << 12])  # touch every page: resident
    del block
    result = memory.measure_job("sample_batch1", BenchSettings.smoke_run())
    assert (
        result["delta_is_the_calls_own"] is True and result["delta"] < 100e6 and result["peak_rss"] >= 400e6
    )


def test_peak_rss_is_in_bytes() -> None:
    """``VmHWM`` is in kB: the peak is of the order of the current resident set (it may lag it a little)."""
    current = memory.rss_bytes()
    assert current > 1 << 20 and memory.peak_rss_bytes() > current / 2


def test_settings_survive_the_json_round_trip() -> None:
    s = BenchSettings.smoke_run(quality_steps=(1, 3), dtw_long_lengths=(10, 20))
    assert memory.settings_from_json(memory.settings_json(s)) == s
    with pytest.raises(ValueError, match="unknown fields"):
        memory.settings_from_json('{"no_such_field": 1}')
