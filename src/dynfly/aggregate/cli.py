"""``python -m dynfly.aggregate SWEEP_DIR [--out DIR] [--rerun-missing [--run]]``."""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from dynfly.aggregate.run import aggregate, print_aggregate


def main(argv: Sequence[str] | None = None) -> int:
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
        "--entry", default="dynfly.train", help="module the rerun commands run (python -m ENTRY)"
    )
    args = parser.parse_args(argv)
    if args.run and not args.rerun_missing:
        parser.error("--run needs --rerun-missing")
    result = aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry)
    if not args.rerun_missing:
        print_aggregate(result)
        return 0
    if not args.run:
        for command in result.rerun:
            print(shlex.join(command))
        return 0
    worst = 0
    for command in result.rerun:
        print("+ " + shlex.join(command), flush=True)
        worst = max(worst, subprocess.run([sys.executable, *command[1:]], check=False).returncode)
    print_aggregate(aggregate(args.sweep_dir, args.out, figure=not args.no_figure, entry=args.entry))
    return worst
