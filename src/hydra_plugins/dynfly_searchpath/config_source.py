"""Hydra config source for dynfly's apps: config files read as Hydra reads them, a YAML syntax error reported in
one line, ``FILE:LINE:COLUMN: YAML syntax error: PROBLEM``, where Hydra prints PyYAML's traceback.

The search-path hook (:mod:`hydra_plugins.dynfly_searchpath`) moves the ``file://`` entries of a dynfly app (its
config tree and its plugins' ``conf/`` folders) to this source's ``dynfly-file://`` scheme. Hydra registers the
class itself, as it does every config source under ``hydra_plugins``; like the hook, this module imports only the
standard library and Hydra, and reaches for dynfly only to word an error.
"""

from __future__ import annotations

import os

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
