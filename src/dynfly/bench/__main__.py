"""``python -m dynfly.bench [--json PATH] [--smoke] [--only SECTION,...] [--compile] [--quality] [--ckpt PATH]``.

Runs the sections in order, prints one table and writes the JSON report. A section that fails is recorded as an
``error`` row (the others still run) and the exit status is 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import traceback
from collections.abc import Sequence

from dynfly.bench.report import Report, Row, machine_meta
from dynfly.bench.settings import BenchSettings

#: section name -> module of dynfly.bench with ``run(settings) -> list[Row]``, in run order.
SECTIONS: dict[str, str] = {
    "hardware": "hardware",
    "sampling": "sampling",
    "training": "training",
    "dtw": "dtw_peers",
    "fitting": "fitting",
    "closed_loop": "closed_loop",
    "world": "world",
    "memory": "memory",
    "quality": "quality",
}
#: sections that run only when asked for (``--quality`` or ``--only quality``).
OPT_IN: frozenset[str] = frozenset({"quality"})


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m dynfly.bench", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--json", default="bench.json", help="where to write the JSON report (default: bench.json)"
    )
    parser.add_argument(
        "--smoke", action="store_true", help="tiny sizes, 1-2 repeats: every row, in under a minute"
    )
    parser.add_argument("--only", default="", help=f"comma-separated sections: {','.join(SECTIONS)}")
    parser.add_argument("--compile", action="store_true", help="also time the sampler under torch.compile")
    parser.add_argument(
        "--quality", action="store_true", help="steps-vs-quality table (ADE, SR per steps/solver)"
    )
    parser.add_argument("--ckpt", default=None, help="checkpoint for --quality (default: train a tiny model)")
    parser.add_argument(
        "--repeats", type=int, default=None, help="timed repeats per figure (default 5, smoke 2)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch intra-op threads (default: torch's choice); 1 is steadier on a machine shared with other work",
    )
    return parser.parse_args(argv)


def selected_sections(only: str, quality: bool) -> list[str]:
    """Section names to run, in :data:`SECTIONS` order; raises naming unknown ones."""
    if only.strip():
        wanted = [x.strip() for x in only.split(",") if x.strip()]
        unknown = [x for x in wanted if x not in SECTIONS]
        if unknown:
            raise SystemExit(f"--only: unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
        return [name for name in SECTIONS if name in wanted]
    return [name for name in SECTIONS if name not in OPT_IN or (name == "quality" and quality)]


def settings_from_args(args: argparse.Namespace) -> BenchSettings:
    extra = {"compile": args.compile, "quality": args.quality, "ckpt": args.ckpt}
    if args.repeats is not None:
        if args.repeats < 1:
            raise SystemExit(f"--repeats must be >= 1, got {args.repeats}")
        extra["repeats"] = args.repeats
    return BenchSettings.smoke_run(**extra) if args.smoke else BenchSettings.full(**extra)


def run_sections(names: Sequence[str], settings: BenchSettings, log=print) -> list[Row]:
    rows: list[Row] = []
    for name in names:
        start = time.perf_counter()
        try:
            module = importlib.import_module(f"dynfly.bench.{SECTIONS[name]}")
            rows += module.run(settings)
        except Exception as exc:
            rows.append(
                Row(
                    name,
                    f"{name} section",
                    None,
                    "",
                    status="error",
                    note=f"{type(exc).__name__}: {exc}",
                    details={"traceback": traceback.format_exc()},
                )
            )
        log(f"[bench] {name}: {time.perf_counter() - start:.1f} s")
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            raise SystemExit(f"--threads must be >= 1, got {args.threads}")
        import torch

        torch.set_num_threads(args.threads)
    settings = settings_from_args(args)
    names = selected_sections(args.only, args.quality)
    rows = run_sections(names, settings, log=lambda msg: print(msg, file=sys.stderr))
    report = Report(rows, {**machine_meta("smoke" if settings.smoke else "full"), "sections": names})
    report.print_table()
    path = report.write_json(args.json)
    print(f"JSON report: {path}")
    return 1 if any(r.status == "error" for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
