"""Finding plugins: folders under the plugin roots and installed packages (standard library only, no torch).

A plugin is a folder that holds Python code and ``conf/<group>/<option>.yaml`` files (``group`` is ``head``,
``front_end`` or any other config group, e.g. ``experiment``). Plugins come from, in this order of precedence:

1. ``<cwd>/plugins`` when that folder exists (``source = "plugins folder"``);
2. every entry of ``DYNFLY_PLUGIN_PATH`` (``os.pathsep``-separated folders of plugin folders,
   ``source = "DYNFLY_PLUGIN_PATH"``);
3. installed distributions that declare an entry point in the group ``dynfly.plugins`` whose value names a
   package (or a module) with a ``conf/`` folder beside its code (``source = "installed package"``).

A folder plugin that is itself a package (``<root>/<name>/__init__.py``) is imported as ``<name>``: its root goes
on ``sys.path``. Otherwise the plugin folder goes on ``sys.path`` and its modules are imported by their own names.
Entries are appended to ``sys.path``, never prepended, so a plugin cannot shadow an installed module.
"""

from __future__ import annotations

import importlib.machinery
import importlib.metadata
import importlib.util
import os
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

ENV_VAR = "DYNFLY_PLUGIN_PATH"
ENTRY_POINT_GROUP = "dynfly.plugins"
FOLDER_NAME = "plugins"

SOURCE_BUILTIN = "built-in"
SOURCE_FOLDER = "plugins folder"
SOURCE_ENV = ENV_VAR
SOURCE_PACKAGE = "installed package"

#: sub-folders of a plugin folder that never hold importable plugin code.
_NOT_CODE = frozenset({"conf", "tests", "test", "docs", "__pycache__"})


@dataclass(frozen=True)
class Plugin:
    """One discovered plugin.

    name:        the folder name (folder plugins) or the entry-point name (installed packages).
    source:      ``"plugins folder"``, ``"DYNFLY_PLUGIN_PATH"`` or ``"installed package"``.
    folder:      the plugin's folder (for an installed package: the directory of the named module).
    import_root: the folder appended to ``sys.path`` for its code (``None``: already importable).
    modules:     top-level module names the plugin provides (for collision checks).
    problem:     why the plugin cannot be used (``None`` when it can).
    """

    name: str
    source: str
    folder: Path
    import_root: Path | None = None
    modules: tuple[str, ...] = ()
    problem: str | None = None

    @property
    def conf_dir(self) -> Path:
        """``<folder>/conf``: the config dir put on Hydra's search path."""
        return self.folder / "conf"

    @property
    def usable(self) -> bool:
        return self.problem is None

    def describe(self) -> str:
        """``plugin 'NAME' (SOURCE: FOLDER)``, the prefix of every message about this plugin."""
        return f"plugin {self.name!r} ({self.source}: {self.folder})"


@dataclass(frozen=True)
class ConfigOption:
    """One option of a config group: ``conf/<group>/<name>.yaml``.

    plugin: the plugin that provides it (``None`` for dynfly's built-in options).
    """

    group: str
    name: str
    file: Path
    source: str
    plugin: Plugin | None = None


@dataclass
class Discovery:
    """Every plugin found, plus problems with the roots themselves (e.g. a missing ``DYNFLY_PLUGIN_PATH`` entry)."""

    plugins: list[Plugin] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def usable(self) -> list[Plugin]:
        return [p for p in self.plugins if p.usable]


def plugin_roots(cwd: Path | None = None, environ: Mapping[str, str] | None = None) -> list[tuple[Path, str]]:
    """``(root, source)`` of every folder of plugin folders, in precedence order.

    ``<cwd>/plugins`` is included only when it exists; ``DYNFLY_PLUGIN_PATH`` entries are included as given
    (relative entries are taken relative to ``cwd``), existing or not, so that a wrong entry can be reported.
    """
    cwd = Path.cwd() if cwd is None else Path(cwd)
    environ = os.environ if environ is None else environ
    roots: list[tuple[Path, str]] = []
    local = cwd / FOLDER_NAME
    if local.is_dir():
        roots.append((local, SOURCE_FOLDER))
    for entry in environ.get(ENV_VAR, "").split(os.pathsep):
        entry = entry.strip()
        if entry:
            path = Path(entry).expanduser()
            roots.append((path if path.is_absolute() else cwd / path, SOURCE_ENV))
    return roots


def discover(cwd: Path | None = None, environ: Mapping[str, str] | None = None) -> Discovery:
    """All plugins from the roots and the installed entry points; a folder reached twice counts once."""
    found = Discovery()
    seen: set[Path] = set()
    for root, source in plugin_roots(cwd, environ):
        if not root.is_dir():
            found.problems.append(f"{source} entry {str(root)!r} is not a folder")
            continue
        if is_plugin_folder(root):
            found.problems.append(
                f"{source} entry {str(root)!r} is itself a plugin folder (it holds conf/ and Python code), not a "
                f"folder of plugin folders: list its parent {str(root.parent)!r} instead"
            )
            continue
        for plugin in folder_plugins(root, source):
            key = plugin.folder.resolve()
            if key not in seen:
                seen.add(key)
                found.plugins.append(plugin)
    for plugin in installed_plugins():
        key = plugin.folder.resolve()
        if key not in seen:
            seen.add(key)
            found.plugins.append(plugin)
    return found


def is_plugin_folder(folder: Path) -> bool:
    """``folder`` looks like one plugin (a ``conf/`` folder beside Python code), not like a root of plugins."""
    if not (folder / "conf").is_dir():
        return False
    return (folder / "__init__.py").is_file() or bool(_top_level_modules(folder))


def folder_plugins(root: Path, source: str) -> list[Plugin]:
    """The plugin folders directly under ``root`` (sorted by name; hidden and ``_``-prefixed folders skipped)."""
    plugins = []
    for folder in sorted(root.iterdir()):
        if not folder.is_dir() or folder.name.startswith((".", "_")):
            continue
        if (folder / "__init__.py").is_file():
            import_root, modules = root, (folder.name,)
        else:
            import_root, modules = folder, _top_level_modules(folder)
        problem = None
        if not (folder / "conf").is_dir():
            problem = f"no conf/ folder in {folder} (expected conf/<group>/<option>.yaml)"
        plugins.append(Plugin(folder.name, source, folder, import_root, modules, problem))
    return plugins


def installed_plugins() -> list[Plugin]:
    """Plugins declared by installed distributions under the entry-point group ``dynfly.plugins``.

    The entry point's value names a package (its directory holds ``conf/``) or a module (the directory of its
    file holds ``conf/``). Nothing is imported: the module is only located.
    """
    plugins = []
    for ep in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        dist = getattr(ep, "dist", None)
        where = f"entry point {ep.name!r} = {ep.value!r}" + (
            f" of distribution {dist.name!r}" if dist else ""
        )
        module = ep.module
        location = locate_module(module)
        if location is None:
            plugins.append(
                Plugin(
                    ep.name, SOURCE_PACKAGE, Path(module), None, (), f"{where}: module {module!r} not found"
                )
            )
            continue
        folder = location if location.is_dir() else location.parent
        problem = None
        if not (folder / "conf").is_dir():
            problem = f"{where}: no conf/ folder beside {location} (expected {folder / 'conf'})"
        plugins.append(Plugin(ep.name, SOURCE_PACKAGE, folder, None, (module.split(".")[0],), problem))
    return plugins


def locate_module(name: str) -> Path | None:
    """The file of module ``name`` (``.../pkg/__init__.py`` for a package, the directory for a namespace package),
    found without importing it.

    For dotted names the parent packages are walked on disk (not imported); ``None`` when it cannot be found.
    """
    top, *rest = name.split(".")
    try:
        spec = importlib.util.find_spec(top)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    if not rest:
        if spec.origin and spec.origin not in ("built-in", "frozen", "namespace"):
            return Path(spec.origin)
        return _ns_dir(spec)
    dirs = list(spec.submodule_search_locations or [])
    for i, part in enumerate(rest):
        last = i == len(rest) - 1
        next_dirs = []
        for d in dirs:
            package = Path(d) / part
            if (package / "__init__.py").is_file():
                if last:
                    return package / "__init__.py"
                next_dirs = [package]
                break
            if last and (Path(d) / f"{part}.py").is_file():
                return Path(d) / f"{part}.py"
            if package.is_dir():
                next_dirs.append(package)
        if last and next_dirs:
            return next_dirs[0]
        dirs = next_dirs
        if not dirs:
            return None
    return None


def _ns_dir(spec: importlib.machinery.ModuleSpec) -> Path | None:
    """The first directory of a namespace package (it has no ``__init__.py``)."""
    locations = list(spec.submodule_search_locations or [])
    return Path(locations[0]) if locations else None


def _top_level_modules(folder: Path) -> tuple[str, ...]:
    """Names a plain (non-package) plugin folder makes importable: its ``*.py`` files and its packages."""
    names = []
    for item in sorted(folder.iterdir()):
        if item.name.startswith((".", "_")) or item.name in _NOT_CODE:
            continue
        if item.is_file() and item.suffix == ".py" and not item.name.startswith("test_"):
            names.append(item.stem)
        elif item.is_dir() and (item / "__init__.py").is_file():
            names.append(item.name)
    return tuple(names)


def scan_options(conf_dir: Path, source: str, plugin: Plugin | None = None) -> list[ConfigOption]:
    """Every ``<group>/<option>.yaml`` under ``conf_dir`` (nested groups as ``a/b``); top-level yamls skipped."""
    options = []
    if not conf_dir.is_dir():
        return options
    for file in sorted(conf_dir.rglob("*.yaml")):
        rel = file.relative_to(conf_dir)
        if len(rel.parts) < 2:
            continue
        options.append(ConfigOption("/".join(rel.parts[:-1]), file.stem, file, source, plugin))
    return options


def builtin_conf_dir() -> Path | None:
    """dynfly's own config tree (the package resource ``dynfly.conf``), located without importing dynfly."""
    try:
        spec = importlib.util.find_spec("dynfly")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for location in spec.submodule_search_locations:
        conf = Path(location) / "conf"
        if conf.is_dir():
            return conf
    return None


def activate(plugins: Iterable[Plugin]) -> list[str]:
    """Append the import roots of ``plugins`` to ``sys.path`` (each once); returns the entries added."""
    added = []
    present = {os.path.realpath(p) for p in sys.path if isinstance(p, str) and p}
    for plugin in plugins:
        if plugin.import_root is None or not plugin.usable:
            continue
        root = os.path.realpath(plugin.import_root)
        if root not in present:
            sys.path.append(root)
            present.add(root)
            added.append(root)
    if added:
        importlib.invalidate_caches()
    return added


def is_within(path: Path, folder: Path) -> bool:
    """``path`` lies inside ``folder`` (both resolved)."""
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True
