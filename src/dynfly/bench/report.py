"""Benchmark rows, the printed table and the JSON file.

Every row holds one measured figure, the peer or limit it is compared with (measured in the same run), the ratio
oriented so that higher is better (``floor / measured`` for latencies, ``ours / peer`` for speed-ups and
throughputs), and the issue's target as a minimum ratio with its pass / fail.
"""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

#: what a row's ``status`` may be: measured, skipped on this machine, or its section failed (reason in ``note``).
STATUSES: tuple[str, ...] = ("ok", "skipped", "error")


@dataclass
class Row:
    """One benchmark figure.

    value / unit: the figure (e.g. ``ms`` per trajectory, ``traj/s``); peer / peer_value: what it is compared with,
    in the same unit; ratio: higher is better; target: the minimum ratio the issue asks for (None: informative
    row); details: supporting numbers (floors, FLOP counts, sizes).
    """

    section: str
    name: str
    value: float | None
    unit: str
    peer: str = ""
    peer_value: float | None = None
    ratio: float | None = None
    target: float | None = None
    status: str = "ok"
    note: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"Row {self.name!r}: status must be one of {STATUSES}, got {self.status!r}")

    @property
    def passed(self) -> bool | None:
        """Whether the ratio meets the target (None when there is no target or nothing was measured)."""
        if self.target is None or self.ratio is None or self.status != "ok":
            return None
        return bool(self.ratio >= self.target)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["passed"] = self.passed
        return out


def skipped(section: str, name: str, unit: str, reason: str, target: float | None = None) -> Row:
    """A row that could not be measured here (no CUDA, no bf16 hardware, an optional component missing)."""
    return Row(section, name, None, unit, target=target, status="skipped", note=reason)


def speedup_row(
    section: str,
    name: str,
    ours: float,
    peer_name: str,
    peer: float,
    unit: str,
    target: float | None,
    **kw: Any,
) -> Row:
    """A throughput compared with a peer's: ratio = ours / peer (both in ``unit``, higher is faster)."""
    return Row(section, name, ours, unit, peer_name, peer, _safe_ratio(ours, peer), target, **kw)


def latency_row(
    section: str,
    name: str,
    measured_s: float,
    floor_name: str,
    floor_s: float,
    target: float | None,
    **kw: Any,
) -> Row:
    """A latency compared with a floor: values in ms, ratio = floor / measured (1.0 = at the hardware limit)."""
    return Row(
        section,
        name,
        measured_s * 1e3,
        "ms",
        floor_name,
        floor_s * 1e3,
        _safe_ratio(floor_s, measured_s),
        target,
        **kw,
    )


def _safe_ratio(num: float, den: float) -> float | None:
    if den is None or num is None or not den > 0 or not math.isfinite(num) or not math.isfinite(den):
        return None
    return num / den


@dataclass
class Report:
    """All rows of one run and the machine they ran on."""

    rows: list[Row]
    meta: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"meta": self.meta, "rows": [r.to_dict() for r in self.rows]}

    def write_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=_jsonable) + "\n")
        return path

    def print_table(self, console: Any = None) -> None:
        """The rows as a rich table, one group per section."""
        from rich.markup import escape
        from rich.table import Table

        from dynfly.console import wide_console

        console = wide_console(console)
        table = Table(title=f"dynfly.bench ({self.meta.get('mode', 'full')})", show_lines=False)
        for col, justify in [
            ("section", "left"),
            ("figure", "left"),
            ("value", "right"),
            ("peer / limit", "left"),
            ("peer value", "right"),
            ("ratio", "right"),
            ("target", "right"),
            ("pass", "center"),
        ]:
            table.add_column(col, justify=justify)
        last = None
        for r in self.rows:
            section = r.section if r.section != last else ""
            last = r.section
            if r.status != "ok":
                style = "dim" if r.status == "skipped" else "red"
                text = f"[{style}]{r.status}: {escape(r.note[:120])}[/{style}]"
                table.add_row(section, escape(r.name), "-", text, "", "", _fmt_target(r.target), "")
                continue
            mark = {True: "[green]yes[/green]", False: "[red]no[/red]", None: ""}[r.passed]
            table.add_row(
                section,
                escape(r.name),
                f"{_fmt(r.value)} {r.unit}",
                escape(r.peer),
                "" if r.peer_value is None else f"{_fmt(r.peer_value)} {r.unit}",
                "" if r.ratio is None else f"{r.ratio:.3g}",
                _fmt_target(r.target),
                mark,
            )
        console.print(table)
        notes = [f"{r.name}: {r.note}" for r in self.rows if r.note and r.status == "ok"]
        for n in notes:
            console.print(f"[dim]- {escape(n)}[/dim]")


def machine_meta(mode: str) -> dict[str, Any]:
    """torch / CPU facts stored with every run (threads, CPU capability, bf16 support, native kernels, CUDA)."""
    import torch

    from dynfly.bench.floors import cpu_bf16_native, cpu_model_name
    from dynfly.native import small_rows

    meta: dict[str, Any] = {
        "mode": mode,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "cpu": cpu_model_name(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_bf16_native": cpu_bf16_native(),
        "native_kernels": small_rows.status(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
    return meta


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    if x == 0 or 1e-2 <= abs(x) < 1e5:
        return f"{x:.3g}" if abs(x) < 100 else f"{x:,.0f}"
    return f"{x:.3g}"


def _fmt_target(t: float | None) -> str:
    return "" if t is None else f">= {t:g}"


def _jsonable(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return str(x)
