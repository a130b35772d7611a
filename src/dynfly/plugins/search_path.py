"""Putting plugins on Hydra's config search path (called by the ``hydra_plugins.dynfly_searchpath`` hook)."""

from __future__ import annotations

import warnings
from typing import Any

from dynfly.plugins.catalog import catalog, discovery_problems
from dynfly.plugins.discovery import Discovery, Plugin, activate, discover

#: provider name of the search-path entries dynfly adds (``hydra.searchpath`` listings show it).
PROVIDER_PREFIX = "dynfly-plugin"


class PluginWarning(UserWarning):
    """A plugin that is skipped or an option name that is provided twice."""


_reported: set[str] = set()


def conf_entry(plugin: Plugin) -> str:
    """The ``file://`` search-path entry of a plugin's ``conf/`` folder."""
    return f"file://{plugin.conf_dir.resolve()}"


def extend_search_path(search_path: Any, discovery: Discovery | None = None) -> list[Plugin]:
    """Append every usable plugin's ``conf/`` to ``search_path`` (a Hydra ``ConfigSearchPath``) after dynfly's
    own entries, and its code folder to ``sys.path``. Problems are reported once per process as warnings.

    Returns the plugins added. Built-in options keep precedence over plugin options of the same name whenever
    dynfly's conf is the primary config dir; every such collision is warned about.
    """
    discovery = discover() if discovery is None else discovery
    present = {element.path for element in search_path.get_path()}
    added = []
    for plugin in discovery.usable:
        entry = conf_entry(plugin)
        if entry not in present:
            search_path.append(provider=f"{PROVIDER_PREFIX}:{plugin.name}", path=entry)
            present.add(entry)
            added.append(plugin)
    activate(discovery.usable)
    report_problems(discovery)
    return added


def report_problems(discovery: Discovery) -> None:
    """Warn (once per message and process) about skipped plugins, yaml syntax errors, plugins providing no
    option and colliding option or module names."""
    for message in discovery_problems(discovery, catalog(discovery)):
        if message not in _reported:
            _reported.add(message)
            warnings.warn(f"dynfly plugins: {message}", PluginWarning, stacklevel=2)
