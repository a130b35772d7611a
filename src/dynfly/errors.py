"""Exceptions dynfly raises for bad input; each message names the setting, file or field and the value."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value that cannot work (names the key, the value and why)."""


class DataError(ValueError):
    """A data file that cannot be used: names the file, the field and the offending value."""


class NonFiniteError(FloatingPointError):
    """A NaN or Inf in a batch or a loss term (names the step, the key or term, and where it came from)."""


class MissingFileError(ConfigError, FileNotFoundError):
    """A file or folder that a setting names does not exist (names the setting and the path).

    A :class:`ConfigError`, so the entry points report it in one line, and a :class:`FileNotFoundError`, which is
    what callers of the Python API expect to catch."""
