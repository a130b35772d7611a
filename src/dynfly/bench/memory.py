"""Section 7: peak memory of the default training step and of batch-1 and large-batch sampling.

Each job runs in a fresh subprocess (``python -m dynfly.bench.memory JOB SETTINGS_JSON``) so its peak is its own:
``peak_rss`` is the process's maximum resident set (``VmHWM``), ``delta`` the peak during the measured call minus
the RSS just before it (imports, model and inputs already built; the peak is restarted there where Linux allows),
and ``cuda_peak`` ``torch.cuda.max_memory_allocated`` where the job runs on a CUDA device (the sampling jobs on a
CUDA machine; the training step runs on the CPU, as the training section's). With ``memory_subprocess=False`` the
jobs run in-process and only the deltas are meaningful (the report says which).
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import torch

from dynfly.bench.report import Row
from dynfly.bench.settings import BenchSettings

SECTION = "7 peak memory"
JOBS: tuple[str, ...] = ("train_step", "sample_batch1", "sample_large")


def rss_bytes() -> int:
    import psutil

    return int(psutil.Process().memory_info().rss)


def peak_rss_bytes() -> int:
    """The process's peak resident set: ``VmHWM`` of ``/proc/self/status`` where it exists (it restarts at exec,
    whereas ``getrusage``'s ``ru_maxrss`` keeps the forking parent's peak on Linux), else ``getrusage``."""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def reset_peak_rss() -> bool:
    """Restart the process's peak resident set at the current one (Linux: ``5`` written to
    ``/proc/self/clear_refs``); False where that cannot be done, the peak then keeping earlier highs."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def _prepare(job: str, s: BenchSettings) -> tuple[Callable[[], object], torch.device]:
    """Everything a job needs built up front; returns the measured call and the device it runs on."""
    if job == "train_step":
        from dynfly.bench.config import compose_train
        from dynfly.bench.training import PlainSteps, materialise_batches
        from dynfly.build import build_module

        cfg = compose_train(["trainer=cpu", *s.train_overrides])
        batch = materialise_batches(cfg, 1)[0]
        steps = PlainSteps.of_config(build_module(cfg).train(), cfg.trainer)

        def step() -> None:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                steps.step(batch, 0)

        return step, torch.device("cpu")
    if job in ("sample_batch1", "sample_large"):
        from dynfly.bench.sampling import paper_head, sampler_inputs

        batch = 1 if job == "sample_batch1" else s.large_batch
        device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        head = paper_head(s).to(device)
        intent, noise = sampler_inputs(s, batch, device)
        return lambda: head.generate(intent, steps=s.sampler_steps, noise=noise), device
    raise ValueError(f"memory job must be one of {JOBS}, got {job!r}")


#: the fields of a job's result that are bytes (None: not measured)
BYTE_FIELDS: tuple[str, ...] = ("peak_rss", "before_rss", "delta", "cuda_peak")


def measure_job(job: str, s: BenchSettings) -> dict[str, float | bool | None]:
    """Build the job, then run it once and read the peaks (:data:`BYTE_FIELDS`, bytes);
    ``delta_is_the_calls_own`` says whether ``delta`` is the call's own (the process's peak could be restarted
    before it)."""
    fn, device = _prepare(job, s)
    on_cuda = device.type == "cuda"
    if on_cuda:
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
    built_peak = peak_rss_bytes()  # imports, model and inputs
    delta_is_the_calls_own = reset_peak_rss()
    before = rss_bytes()
    fn()
    cuda_peak = None
    if on_cuda:
        torch.cuda.synchronize(device)
        cuda_peak = float(torch.cuda.max_memory_allocated(device))
    call_peak = max(peak_rss_bytes(), rss_bytes())  # VmHWM is sampled: it may lag the current RSS
    return {
        "peak_rss": float(max(built_peak, call_peak)),
        "before_rss": float(before),
        "delta": float(call_peak - before),
        "cuda_peak": cuda_peak,
        "delta_is_the_calls_own": delta_is_the_calls_own,
    }


def settings_json(s: BenchSettings) -> str:
    return json.dumps(dataclasses.asdict(s))


def settings_from_json(text: str) -> BenchSettings:
    raw = json.loads(text)
    fields = {f.name: f for f in dataclasses.fields(BenchSettings)}
    unknown = set(raw) - set(fields)
    if unknown:
        raise ValueError(f"memory job settings: unknown fields {sorted(unknown)}")
    return BenchSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})


def run_job_subprocess(job: str, s: BenchSettings, timeout: float = 600.0) -> dict[str, float | bool | None]:
    """Run :func:`measure_job` in a fresh interpreter; its last stdout line is the JSON result."""
    env = dict(os.environ)
    src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    proc = subprocess.run(
        [sys.executable, "-m", "dynfly.bench.memory", job, settings_json(s)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"memory job {job!r} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(s: BenchSettings) -> list[Row]:
    rows = []
    how = "fresh subprocess" if s.memory_subprocess else "in-process (delta only)"
    labels = {
        "train_step": "default training step",
        "sample_batch1": "sampling batch 1",
        "sample_large": f"sampling batch {s.large_batch}",
    }
    for job in JOBS:
        result = run_job_subprocess(job, s) if s.memory_subprocess else measure_job(job, s)
        value = result["peak_rss"] if s.memory_subprocess else result["delta"]
        details: dict = {f"{k}_mb": None if result[k] is None else result[k] / 1e6 for k in BYTE_FIELDS}
        own = bool(result["delta_is_the_calls_own"])
        details["measured_in"], details["delta_is_the_calls_own"] = how, own
        note = f"delta over pre-call RSS {details['delta_mb']:.1f} MB ({how})"
        if not own:
            note += "; the process's peak could not be restarted: the delta may hold earlier highs"
        rows.append(
            Row(
                SECTION,
                f"{labels[job]} peak RSS" if s.memory_subprocess else f"{labels[job]} RSS delta",
                value / 1e6,
                "MB",
                note=note,
                details=details,
            )
        )
        if result["cuda_peak"] is not None:
            rows.append(
                Row(SECTION, f"{labels[job]} CUDA peak", result["cuda_peak"] / 1e6, "MB", details=details)
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        raise SystemExit(f"usage: python -m dynfly.bench.memory {{{','.join(JOBS)}}} SETTINGS_JSON")
    print(json.dumps(measure_job(argv[0], settings_from_json(argv[1]))))


if __name__ == "__main__":
    main()
