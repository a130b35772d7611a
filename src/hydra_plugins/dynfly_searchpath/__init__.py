"""Hydra hook: put dynfly's plugins (``plugins/`` folders, ``DYNFLY_PLUGIN_PATH``, installed packages) on the
config search path of dynfly's apps, and leave every other Hydra app alone.

Hydra imports every module under ``hydra_plugins`` at start-up in every app of the environment, so this module
imports only the standard library and Hydra's base class; ``dynfly.plugins`` is imported only once the search
path being built is known to be dynfly's.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import warnings
from pathlib import Path

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

from hydra_plugins.dynfly_searchpath.config_source import (
    SCHEME,
    command_line_config_dir,
    read_files_through_dynfly,
)

#: search-path entries that name dynfly's config package.
DYNFLY_PACKAGES = frozenset({"pkg://dynfly.conf", "pkg://dynfly/conf", "pkg://dynfly.conf/"})


def dynfly_conf_dirs() -> set[str]:
    """Real paths of dynfly's config tree and of the ``sweeps/`` folder beside it, located without importing."""
    try:
        spec = importlib.util.find_spec("dynfly")
    except (ImportError, ValueError):
        return set()
    dirs = set()
    for location in (spec.submodule_search_locations or []) if spec else []:
        conf = Path(location) / "conf"
        if conf.is_dir():
            real = Path(os.path.realpath(conf))
            dirs.update({str(real), str(real.parent / "sweeps")})
    return dirs


def runs_a_dynfly_entry_point() -> bool:
    """The running program is a dynfly entry point: ``python -m dynfly.<name>`` or a ``dynfly-<name>`` script."""
    main = sys.modules.get("__main__")
    main_name = getattr(getattr(main, "__spec__", None), "name", None) or ""
    return main_name.startswith("dynfly.") or Path(sys.argv[0] if sys.argv else "").name.startswith("dynfly-")


def belongs_to_dynfly(search_path: ConfigSearchPath) -> bool:
    """True when the search path is dynfly's: it holds ``pkg://dynfly.conf``, a ``.../dynfly/conf`` folder, dynfly's
    conf (or sweeps) folder under any name, or the running program is a dynfly entry point
    (``python -m dynfly.<name>``, ``dynfly-<name>``), which covers ``-cd sweeps`` runs."""
    if runs_a_dynfly_entry_point():
        return True
    own = None
    for element in search_path.get_path():
        path = element.path or ""
        if path in DYNFLY_PACKAGES:
            return True
        if path.startswith("pkg://"):
            continue
        folder = path.removeprefix("file://").removeprefix(f"{SCHEME}://").rstrip("/\\")
        if Path(folder).parts[-2:] == ("dynfly", "conf"):
            return True
        own = dynfly_conf_dirs() if own is None else own
        if folder and os.path.realpath(folder) in own:
            return True
    return False


class DynflySearchPathPlugin(SearchPathPlugin):
    """Appends every usable dynfly plugin's ``conf/`` folder to the search path of dynfly's apps, and has their
    config folders read by :class:`~hydra_plugins.dynfly_searchpath.config_source.DynflyFileConfigSource`."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        try:
            if not belongs_to_dynfly(search_path):
                return
            from dynfly.plugins.search_path import extend_search_path

            extend_search_path(search_path)
            config_dir = command_line_config_dir() if runs_a_dynfly_entry_point() else None
            if config_dir is not None:  # the -cd folder, where Hydra puts it once this hook has run
                search_path.append(provider="command-line", path=f"file://{config_dir}")
            read_files_through_dynfly(search_path.get_path())
        except Exception as exc:  # a broken plugin must never stop Hydra from starting
            warnings.warn(
                f"dynfly plugins: search path not extended: {type(exc).__name__}: {exc}",
                UserWarning,
                stacklevel=2,
            )
