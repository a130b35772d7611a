"""Drop-in plugins: heads, front-ends and other config options from ``plugins/`` folders and installed packages.

A plugin is a folder with Python code and ``conf/<group>/<option>.yaml`` (see ``plugins/README.md``). Importing
this package appends every plugin's code folder to ``sys.path`` (so that ``_target_`` paths resolve in every
process, joblib workers included); the Hydra hook ``hydra_plugins.dynfly_searchpath`` puts the plugins'
``conf/`` folders on the search path of dynfly's apps. ``python -m dynfly.plugins`` lists every option.
Nothing here imports torch at import time.
"""

from __future__ import annotations

import warnings

from dynfly.plugins.catalog import MODEL_GROUPS, catalog, collisions, option_file
from dynfly.plugins.discovery import (
    ENTRY_POINT_GROUP,
    ENV_VAR,
    SOURCE_BUILTIN,
    SOURCE_ENV,
    SOURCE_FOLDER,
    SOURCE_PACKAGE,
    ConfigOption,
    Discovery,
    Plugin,
    activate,
    builtin_conf_dir,
    discover,
    plugin_roots,
)
from dynfly.plugins.errors import PluginError
from dynfly.plugins.search_path import PluginWarning, extend_search_path
from dynfly.plugins.validation import (
    check_front_end,
    check_head,
    instantiate_front_end,
    instantiate_head,
    origin_of,
    resolve_target,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "ENV_VAR",
    "MODEL_GROUPS",
    "SOURCE_BUILTIN",
    "SOURCE_ENV",
    "SOURCE_FOLDER",
    "SOURCE_PACKAGE",
    "ConfigOption",
    "Discovery",
    "Plugin",
    "PluginError",
    "PluginWarning",
    "activate",
    "builtin_conf_dir",
    "catalog",
    "check_front_end",
    "check_head",
    "collisions",
    "discover",
    "extend_search_path",
    "instantiate_front_end",
    "instantiate_head",
    "option_file",
    "origin_of",
    "plugin_roots",
    "resolve_target",
]


def _activate_on_import() -> None:
    try:
        activate(discover().usable)
    except Exception as exc:  # discovery must never break `import dynfly...`
        warnings.warn(
            f"dynfly plugins: not activated: {type(exc).__name__}: {exc}", PluginWarning, stacklevel=2
        )


_activate_on_import()
