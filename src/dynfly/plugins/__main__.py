"""``python -m dynfly.plugins``: every head and front-end option (built-in, plugin folder, installed package),
where it comes from, and what collides.

``--all`` lists every config group; ``--check`` also imports each plugin option's ``_target_`` and reports the
failures. The exit status is 1 when ``--check`` finds a problem (a skipped plugin, a yaml that does not parse, a
plugin that provides no option, a collision, an import error).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from rich.markup import escape
from rich.table import Table

from dynfly.console import wide_console
from dynfly.plugins.catalog import MODEL_GROUPS, Row, catalog, discovery_problems, rows
from dynfly.plugins.discovery import Discovery, discover, plugin_roots
from dynfly.plugins.errors import PluginError
from dynfly.plugins.validation import describe_config, resolve_target


def short_path(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it, else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def options_table(listing: list[Row]) -> Table:
    """The rich table of options: group, option, source, plugin, target, file, note."""
    table = Table(title="dynfly config options", show_lines=False)
    for column in ("group", "option", "source", "plugin", "_target_", "file", "note"):
        table.add_column(column, overflow="fold")
    for row in listing:
        option = row.option
        cells = (
            option.group,
            option.name,
            option.source,
            option.plugin.name if option.plugin else "",
            row.target or "",
            short_path(option.file),
        )
        table.add_row(*map(escape, cells), f"[red]{escape(row.note)}[/red]" if row.note else "")
    return table


def problems(discovery: Discovery, listing: list[Row], check: bool) -> list[str]:
    """Every problem to print below the table: roots, skipped plugins, yaml syntax errors, plugins providing no
    option, module clashes, option clashes in every group (not the listed ones alone: a plugin's
    ``experiment/base_dyn.yaml`` is shadowed by the built-in one) and (``check``) the listed options' imports."""
    found = discovery_problems(discovery, catalog(discovery))
    if check:
        for row in listing:
            if row.option.plugin is None or row.target is None:
                continue
            try:
                resolve_target(row.target, describe_config(row.option.group, row.target, row.option.name))
            except PluginError as exc:
                found.append(str(exc))
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dynfly.plugins", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--all", action="store_true", help="list every config group, not only head and front_end"
    )
    parser.add_argument("--check", action="store_true", help="import every plugin option's _target_")
    args = parser.parse_args(argv)

    discovery = discover()
    listing = rows(discovery, None if args.all else MODEL_GROUPS)
    console = wide_console()
    console.print(options_table(listing))
    roots = ", ".join(f"{root} ({source})" for root, source in plugin_roots()) or "none"
    # messages hold paths: soft wrap keeps them whole for copying
    console.print(
        escape(f"plugin roots: {roots}; installed plugins: entry-point group 'dynfly.plugins'"),
        soft_wrap=True,
    )
    found = problems(discovery, listing, args.check)
    for message in found:
        console.print(f"[red]problem:[/red] {escape(message)}", highlight=False, soft_wrap=True)
    if args.check and not found:
        console.print(escape(check_passed(discovery, listing)), highlight=False, soft_wrap=True)
    return 1 if args.check and found else 0


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def check_passed(discovery: Discovery, listing: list[Row]) -> str:
    """The line ``--check`` ends with when it finds nothing: what was imported and how many options were compared."""
    checked = [row for row in listing if row.option.plugin is not None and row.target is not None]
    plugins = _plural(len(discovery.usable), "plugin")
    return (
        f"check passed: every plugin imported ({plugins}; {_plural(len(checked), 'plugin option')} whose _target_ "
        f"resolves) and no option collides ({_plural(len(listing), 'option')} listed)"
    )


if __name__ == "__main__":
    sys.exit(main())
