"""The ``key=value`` arguments of the entry points that are not Hydra apps (``dynfly.export``,
``dynfly.export_features``): read with OmegaConf's command-line grammar, checked against the names each takes."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from omegaconf import DictConfig, OmegaConf

from dynfly.errors import ConfigError

#: the arguments that print a command's usage instead of running it
HELP_FLAGS = ("-h", "--help", "help")


def key_value_arguments(
    argv: Sequence[str] | None,
    usage: str,
    *,
    command: str,
    known: Sequence[str],
    required: Sequence[str] = (),
    groups: Sequence[str] = (),
    hint: str = "",
) -> DictConfig:
    """``argv`` (default: this process's arguments) as ``{key: value}``; ``-h`` / ``--help`` prints ``usage`` and
    exits with status 0.

    A value that is not valid (``x=[1,``), a key that is neither one of ``known`` nor under one of ``groups``
    (``data.source.root=...`` for the group ``data``), and a ``required`` key left out are each a
    :class:`~dynfly.errors.ConfigError` naming it; ``hint`` ends the unknown-key message (why a name is refused).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in HELP_FLAGS for a in argv):
        print(usage)
        raise SystemExit(0)
    try:
        args = OmegaConf.from_cli(argv)
    except Exception as error:  # PyYAML's errors of a value, OmegaConf's of a key
        raise ConfigError(
            f"{' '.join(argv)}: not key=value arguments: {' '.join(str(error).split())}"
        ) from None
    unknown = sorted(str(key) for key in args if key not in known and key not in groups)
    if unknown:
        listed = ", ".join(known) + "".join(f" and {group}.*" for group in groups)
        what = "an argument" if len(unknown) == 1 else "arguments"
        raise ConfigError(
            f"{', '.join(unknown)}: not {what} of {command}; known: {listed}" + (f" ({hint})" if hint else "")
        )
    for key in required:
        if args.get(key) is None:
            raise ConfigError(f"{key}=... is required (--help: usage)")
    return args
