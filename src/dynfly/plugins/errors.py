"""The one exception every plugin problem is reported with."""

from __future__ import annotations


class PluginError(RuntimeError):
    """A plugin (or a config option) that cannot be used: the message names the plugin, the file and the problem."""
