"""Hydra config source for dynfly's apps: config files read as Hydra reads them, a YAML syntax error reported in
one line, ``FILE:LINE:COLUMN: YAML syntax error: PROBLEM``, where Hydra prints PyYAML's traceback.

The search-path hook (:mod:`hydra_plugins.dynfly_searchpath`) moves the ``file://`` entries of a dynfly app (its
config tree and its plugins' ``conf/`` folders) to this source's ``dynfly-file://`` scheme, and puts the folder a
dynfly entry point was given with ``-cd`` / ``--config-dir`` (the sweeps) there too: Hydra adds that folder as its
own ``file://`` entry only after the hook has run, so the hook adds it first, where Hydra will (last before the
structured configs), and Hydra's later copy of it is never reached. Hydra registers the
class itself, as it does every config source under ``hydra_plugins``; like the hook, this module imports only the
standard library and Hydra, and reaches for dynfly only to word an error.
"""

from __future__ import annotations

import os
import sys

from hydra._internal.core_plugins.file_config_source import FileConfigSource
from hydra.errors import ConfigCompositionException
from hydra.plugins.config_source import ConfigResult

SCHEME = "dynfly-file"


class DynflyFileConfigSource(FileConfigSource):
    """Hydra's file config source, but a file that is not valid YAML is a ``ConfigCompositionException`` (which
    Hydra prints as its message alone) naming the file, line and column."""

    @staticmethod
    def scheme() -> str:
        return SCHEME

    def load_config(self, config_path: str) -> ConfigResult:
        import yaml

        try:
            return super().load_config(config_path)
        except yaml.YAMLError as error:
            from dynfly.yaml_errors import describe_yaml_error

            file = os.path.realpath(os.path.join(self.path, self._normalize_file_name(config_path)))
            raise ConfigCompositionException(describe_yaml_error(file, error)) from error


def read_files_through_dynfly(elements: list) -> None:
    """Move every file search-path element (a Hydra ``SearchPathElement`` whose path is ``file://...`` or, as
    Hydra spells the primary config folder, a path with no scheme) to the ``dynfly-file://`` scheme, in place;
    ``pkg://`` and other schemes are left as they are."""
    for element in elements:
        path = element.path or ""
        if path.startswith("file://") or (path and "://" not in path):
            element.path = f"{SCHEME}://{path.removeprefix('file://')}"


def command_line_config_dir(argv: list[str] | None = None) -> str | None:
    """The absolute ``-cd`` / ``--config-dir`` folder of ``argv`` (default: this process's arguments), read by
    Hydra's own argument parser; None when none is given or it is not a folder (Hydra then says so itself)."""
    from hydra._internal.utils import get_args_parser

    try:
        args, _ = get_args_parser().parse_known_args(sys.argv[1:] if argv is None else argv)
    except (SystemExit, Exception):  # not a Hydra command line: nothing to add
        return None
    if args.config_dir is None:
        return None
    folder = os.path.abspath(args.config_dir)
    return folder if os.path.isdir(folder) else None
