"""``python -m dynfly.aggregate SWEEP_DIR [--out DIR] [--rerun-missing [--run]]``."""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from dynfly.aggregate.run import Aggregate, aggregate, print_aggregate
from dynfly.cli_errors import plain_errors
from dynfly.errors import ConfigError


def main(argv: Sequence[str] | None = None) -> int:
    """The exit status (0, or the worst of the ``--run`` reruns'); a bad sweep folder or table block leaves as
    ``SystemExit`` with one line for stderr and status 1 (a traceback with ``HYDRA_FULL_ERROR=1``)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.run and not args.rerun_missing:
        parser.error("--run needs --rerun-missing")
    with plain_errors(parser.prog):
        problem = _not_a_sweep(args.sweep_dir)
        if problem:
            raise ConfigError(problem)
        return _aggregate_and_report(args)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m dynfly.aggregate", description=__doc__.split("\n")[0])
    parser.add_argument("sweep_dir", type=Path, help="folder of a Hydra multirun (holds multirun.yaml)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default SWEEP_DIR/tables)")
    parser.add_argument("--no-figure", action="store_true", help="skip the sensitivity figure")
    parser.add_argument(
        "--rerun-missing", action="store_true", help="print the commands that complete the sweep"
    )
    parser.add_argument(
        "--run", action="store_true", help="with --rerun-missing: run them, then aggregate again"
    )
    parser.add_argument(
        "--entry",
        default=None,
        help="module the rerun commands run (python -m ENTRY; default: the sweep's own, dynfly.train or "
        "dynfly.evaluate, by its Hydra job name)",
    )
    return parser


def _without_aggregate_callback(command: list[str]) -> list[str]:
    """A rerun command that ``--run`` runs itself, without the sweep's aggregate callback: each rerun printed the
    whole sweep's tables at its end, before the one aggregation ``--run`` ends with."""
    kept = [o for o in command if not o.lstrip("+").startswith("hydra.callbacks.aggregate")]
    return [*kept, "~hydra.callbacks.aggregate"] if len(kept) < len(command) else command


def _aggregate_and_report(args: argparse.Namespace) -> int:
    result = aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry)
    if not args.rerun_missing:
        print_aggregate(result)
        return 0
    if not result.rerun:
        # on stderr: stdout holds only commands, so that it can be piped into a shell
        print(_nothing_to_rerun(result), file=sys.stderr)
    if not args.run:
        for command in result.rerun:
            print(shlex.join(command))
        return 0
    worst = 0
    for command in map(_without_aggregate_callback, result.rerun):
        print("+ " + shlex.join(command), flush=True)
        worst = max(worst, subprocess.run([sys.executable, *command[1:]], check=False).returncode)
    print_aggregate(aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry))
    return worst


def _not_a_sweep(sweep_dir: Path) -> str | None:
    """Why ``sweep_dir`` cannot be aggregated (missing, not a folder, no ``multirun.yaml``), or None."""
    if not sweep_dir.exists():
        return f"{sweep_dir}: no such directory"
    if not sweep_dir.is_dir():
        return f"{sweep_dir}: not a directory (SWEEP_DIR is the folder of a Hydra multirun)"
    if not (sweep_dir / "multirun.yaml").is_file():
        return f"{sweep_dir}: no multirun.yaml in it (SWEEP_DIR is the folder of a Hydra multirun)"
    return None


def _nothing_to_rerun(result: Aggregate) -> str:
    status = result.status
    if status.expected is None:
        return (
            f"no failed job in {result.sweep_dir}: nothing to rerun ({len(status.done)} finished; its sweeper is not "
            "Hydra's BasicSweeper, so jobs that never ran cannot be listed)"
        )
    return f"no job is missing: all {len(status.expected)} expected jobs of {result.sweep_dir} finished; nothing to rerun"
