"""How the entry points report a bad setting: one line naming it, exit status 1, the reason in the run's log file.

dynfly's own errors (:class:`~dynfly.errors.ConfigError`, :class:`~dynfly.errors.DataError`,
:class:`~dynfly.errors.NonFiniteError`, :class:`~dynfly.plugins.errors.PluginError`) already name the setting or
file, its value and why; a traceback around them only buries the message. :func:`reported_errors` wraps the body
of a Hydra task function:

- single run: the message goes to the job's log file (``train.log``) and to stderr as one line, and the process
  exits with status 1;
- multirun (``-m``): the job still fails the way Hydra and ``dynfly.aggregate`` expect (Hydra marks it failed, the
  other jobs run, no ``metrics.json`` is written, the sweep exits non-zero), with the message logged to the job's
  log and the sweep's last words one line instead of a traceback;
- ``HYDRA_FULL_ERROR=1``: the original exception propagates, full traceback included.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from hydra.errors import CompactHydraException

from dynfly.errors import ConfigError, DataError, NonFiniteError

log = logging.getLogger(__name__)


class JobFailed(CompactHydraException):
    """A multirun job stopped by a dynfly error; Hydra prints its message, without a traceback."""


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions whose message is the whole story (a bad setting, file or value, named in the message)."""
    from dynfly.plugins.errors import PluginError

    return (ConfigError, DataError, NonFiniteError, PluginError)


def full_error() -> bool:
    """``HYDRA_FULL_ERROR=1``: the user asked for every traceback."""
    return os.environ.get("HYDRA_FULL_ERROR", "") not in ("", "0")


def in_multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def log_to_files(logger: logging.Logger, message: str) -> None:
    """``message`` as an ERROR record to the file handlers only (the run's log file), not the console."""
    record = logger.makeRecord(logger.name, logging.ERROR, __file__, 0, message, None, None)
    current: logging.Logger | None = logger
    while current is not None:
        for handler in current.handlers:
            if isinstance(handler, logging.FileHandler) and record.levelno >= handler.level:
                handler.handle(record)
                handler.flush()
        current = current.parent if current.propagate else None


@contextmanager
def reported_errors(prog: str) -> Iterator[None]:
    """Report a dynfly error raised in the block as described in the module doc; ``prog`` names the command."""
    try:
        yield
    except user_errors() as exc:
        if full_error():
            raise
        message = str(exc)
        logger = logging.getLogger(prog)
        if in_multirun():
            logger.error(message)
            raise JobFailed(message) from exc
        log_to_files(logger, message)
        print(f"{prog}: error: {message}", file=sys.stderr, flush=True)
        raise SystemExit(1) from exc


@contextmanager
def plain_errors(prog: str) -> Iterator[None]:
    """The same rule for the entry points that are not Hydra apps (``dynfly.aggregate``, ``dynfly.export``): a
    dynfly error raised in the block leaves as ``SystemExit("<prog>: error: <message>")``, which Python prints to
    stderr as one line with exit status 1 (an in-process caller catches it); ``HYDRA_FULL_ERROR=1`` keeps the
    original exception."""
    try:
        yield
    except user_errors() as exc:
        if full_error():
            raise
        raise SystemExit(f"{prog}: error: {exc}") from exc
