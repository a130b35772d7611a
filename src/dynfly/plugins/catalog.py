"""Every config option, built-in or from a plugin, with where it comes from and what collides.

Hydra resolves ``head=NAME`` to the first ``head/NAME.yaml`` on its search path; two providers of the same
option name therefore shadow each other silently. :func:`collisions` finds them so that they can be flagged.
"""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from dynfly.plugins.discovery import (
    SOURCE_BUILTIN,
    ConfigOption,
    Discovery,
    Plugin,
    builtin_conf_dir,
    discover,
    is_within,
    locate_module,
    scan_options,
)
from dynfly.yaml_errors import describe_yaml_error

#: the groups whose options ``python -m dynfly.plugins`` lists by default.
MODEL_GROUPS: tuple[str, ...] = ("head", "front_end")

_TARGET_LINE = re.compile(r"^_target_:\s*['\"]?([\w.]+)['\"]?\s*(?:#.*)?$", re.MULTILINE)


def catalog(discovery: Discovery | None = None, groups: tuple[str, ...] | None = None) -> list[ConfigOption]:
    """Built-in options first, then every usable plugin's in precedence order; ``groups=None`` keeps all groups."""
    discovery = discover() if discovery is None else discovery
    options: list[ConfigOption] = []
    builtin = builtin_conf_dir()
    if builtin is not None:
        options += scan_options(builtin, SOURCE_BUILTIN)
    for plugin in discovery.usable:
        options += scan_options(plugin.conf_dir, plugin.source, plugin)
    if groups is not None:
        options = [o for o in options if o.group in groups]
    return options


def collisions(options: list[ConfigOption]) -> dict[tuple[str, str], list[ConfigOption]]:
    """``(group, name)`` -> every provider, for each option name provided more than once."""
    by_key: dict[tuple[str, str], list[ConfigOption]] = defaultdict(list)
    for option in options:
        by_key[(option.group, option.name)].append(option)
    return {key: found for key, found in by_key.items() if len(found) > 1}


def provider(option: ConfigOption) -> str:
    """``built-in (FILE)`` or ``plugin 'NAME' (SOURCE: FILE)``."""
    if option.plugin is None:
        return f"built-in ({option.file})"
    return f"plugin {option.plugin.name!r} ({option.source}: {option.file})"


def collision_message(group: str, name: str, found: list[ConfigOption]) -> str:
    """One sentence naming every provider of ``group=name``."""
    providers = "; ".join(provider(o) for o in found)
    return (
        f"{group} option {name!r} is provided {len(found)} times: {providers}. Hydra uses the first on its "
        f"search path and silently ignores the others: rename the plugin's yaml."
    )


def module_collisions(discovery: Discovery) -> list[str]:
    """Messages for top-level module names that two plugins provide, or that an installed module shadows."""
    messages = []
    owners: dict[str, list[Plugin]] = defaultdict(list)
    for plugin in discovery.usable:
        for module in plugin.modules:
            owners[module].append(plugin)
    for module, plugins in sorted(owners.items()):
        if len(plugins) > 1:
            names = ", ".join(p.describe() for p in plugins)
            messages.append(
                f"module {module!r} is provided by several plugins ({names}): only the first is imported"
            )
        folder_plugin = plugins[0]
        if folder_plugin.import_root is None:
            continue
        location = locate_module(module)
        if location is not None and not is_within(location, folder_plugin.import_root):
            messages.append(
                f"{folder_plugin.describe()}: its module {module!r} is shadowed by {location} "
                f"(plugin folders are appended to sys.path): rename the module"
            )
    return messages


def yaml_problems(plugin: Plugin) -> list[str]:
    """``FILE:LINE:COLUMN: YAML syntax error ...`` for every yaml under ``plugin``'s ``conf/`` that does not parse
    (Hydra would fail on it with a long traceback only once the option is selected)."""
    import yaml

    messages = []
    for file in sorted(plugin.conf_dir.rglob("*.yaml")) if plugin.conf_dir.is_dir() else []:
        try:
            yaml.safe_load(file.read_text(encoding="utf-8"))
        except OSError as exc:
            messages.append(f"{plugin.describe()}: cannot read {file}: {exc.strerror or exc}")
        except yaml.YAMLError as exc:
            messages.append(f"{plugin.describe()}: {describe_yaml_error(file, exc)}")
    return messages


def empty_plugin_problem(plugin: Plugin) -> str | None:
    """Why a usable ``plugin`` provides nothing selectable (no ``conf/<group>/<option>.yaml``), or ``None``."""
    if scan_options(plugin.conf_dir, plugin.source, plugin):
        return None
    loose = sorted(f.name for f in plugin.conf_dir.glob("*.yaml")) if plugin.conf_dir.is_dir() else []
    message = (
        f"{plugin.describe()} provides no config option: no conf/<group>/<option>.yaml in {plugin.conf_dir}"
    )
    if loose:
        message += (
            f"; {', '.join(loose)} {'is' if len(loose) == 1 else 'are'} directly under conf/, where no group "
            f"selects it: move each into its group's folder, e.g. conf/head/{loose[0]} for head={Path(loose[0]).stem}"
        )
    return message


def plugin_problems(discovery: Discovery) -> list[str]:
    """Problems of the usable plugins' config files: yaml syntax errors and plugins that provide no option."""
    messages = []
    for plugin in discovery.usable:
        empty = empty_plugin_problem(plugin)
        messages += [empty] if empty else []
        messages += yaml_problems(plugin)
    return messages


def discovery_problems(discovery: Discovery, options: list[ConfigOption]) -> list[str]:
    """What is wrong with the plugins found, short of importing them: bad roots, skipped plugins, yaml syntax
    errors, plugins providing no option, clashing module names and, among ``options``, clashing option names (the
    start-up warnings and ``python -m dynfly.plugins``' problem lines)."""
    found = list(discovery.problems)
    found += [f"{p.describe()} is skipped: {p.problem}" for p in discovery.plugins if not p.usable]
    found += plugin_problems(discovery)
    found += module_collisions(discovery)
    clashes = collisions(options)
    return found + [collision_message(group, name, providers) for (group, name), providers in clashes.items()]


def target_of(file: Path) -> str | None:
    """The top-level ``_target_`` of a yaml file (read as text, no composition), or ``None``."""
    try:
        match = _TARGET_LINE.search(file.read_text(encoding="utf-8"))
    except OSError:
        return None
    return match.group(1) if match else None


def option_file(group: str, option: str | None = None, target: str | None = None) -> ConfigOption | None:
    """The option that defines ``group=option`` (first provider wins), or else the plugin option of ``group``
    whose yaml has ``_target_: target``; ``None`` when neither is found."""
    options = catalog(groups=(group,))
    if option is not None:
        for found in options:
            if found.name == option:
                return found
    if target is not None:
        for found in options:
            if found.plugin is not None and target_of(found.file) == target:
                return found
    return None


@dataclass(frozen=True)
class Row:
    """One line of the listing: an option, its ``_target_`` and any flag raised on it."""

    option: ConfigOption
    target: str | None
    note: str


def rows(discovery: Discovery | None = None, groups: tuple[str, ...] | None = MODEL_GROUPS) -> list[Row]:
    """The listing of ``python -m dynfly.plugins``: one row per option, collisions noted on every provider."""
    discovery = discover() if discovery is None else discovery
    options = catalog(discovery, groups)
    clashes = collisions(options)
    out = []
    for option in options:
        note = ""
        found = clashes.get((option.group, option.name))
        if found:
            others = [o for o in found if o is not option]
            note = "COLLIDES with " + "; ".join(
                "built-in" if o.plugin is None else f"plugin {o.plugin.name!r}" for o in others
            )
        out.append(Row(option, target_of(option.file), note))
    return out
