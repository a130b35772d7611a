"""Reading dynfly checkpoints: the resolved config and the ``front_end.*`` / ``head.*`` weights.

A dynfly checkpoint is a Lightning checkpoint whose ``state_dict`` keys are ``front_end.<...>`` and ``head.<...>``
and whose ``dynfly_config`` entry holds the resolved run config as a plain dict. Checkpoints are pickles:
load only files you trust.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from dynfly.errors import ConfigError, MissingFileError


def read_checkpoint(
    path: str | Path, map_location: str | torch.device = "cpu", setting: str = "ckpt_path"
) -> dict:
    """The checkpoint dict at ``path``.

    Raises :class:`~dynfly.errors.MissingFileError` when there is no such file and
    :class:`~dynfly.errors.ConfigError` when it is not a readable Lightning checkpoint; both name ``setting``."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(
            f"{setting}={str(path)!r}: a directory; name the checkpoint file in it (e.g. last.ckpt)"
        )
    if not p.is_file():
        raise MissingFileError(f"{setting}={str(path)!r}: no such checkpoint file")
    try:
        ckpt = torch.load(p, map_location=map_location, weights_only=False)
    except Exception as exc:  # any unpickling failure is reported with the file
        raise ConfigError(f"{setting}={str(path)!r}: not a readable torch checkpoint ({exc})") from exc
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise ConfigError(
            f"{setting}={str(path)!r}: not a dynfly/Lightning checkpoint (no 'state_dict' entry)"
        )
    return ckpt


def read_run_checkpoint(
    path: str | Path, map_location: str | torch.device = "cpu", setting: str = "ckpt_path"
) -> tuple[dict, dict]:
    """``(run config, checkpoint)`` of a checkpoint written by ``dynfly.train``; clear errors name ``setting``."""
    ckpt = read_checkpoint(path, map_location, setting)
    if "dynfly_config" not in ckpt:
        raise ConfigError(f"{setting}={str(path)!r}: no 'dynfly_config' entry (not written by dynfly.train?)")
    return ckpt["dynfly_config"], ckpt


def sub_state_dict(state_dict: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    """The entries under ``prefix`` (e.g. ``"front_end."``) with the prefix removed."""
    return {k[len(prefix) :]: v for k, v in state_dict.items() if k.startswith(prefix)}


def load_prefixed(module: nn.Module, ckpt: dict[str, Any], prefix: str, source: str) -> None:
    """Load the ``prefix`` weights of checkpoint ``ckpt`` into ``module`` (strict); errors name ``source``."""
    state = sub_state_dict(ckpt["state_dict"], prefix)
    if not state and module.state_dict():
        found = sorted({k.split(".", 1)[0] for k in ckpt["state_dict"]})
        raise ConfigError(f"{source}: no '{prefix}*' weights in the checkpoint (top-level keys: {found})")
    check_weights_fit(module, state, source, what=f"the '{prefix}*' weights" if prefix else "the weights")
    module.load_state_dict(state, strict=True)


def check_weights_fit(
    module: nn.Module, state: dict[str, Tensor], source: str, what: str = "the weights"
) -> None:
    """A :class:`~dynfly.errors.ConfigError` naming ``source`` unless ``state`` has exactly ``module``'s keys and
    shapes (what a strict ``load_state_dict`` needs); the message lists the first five of each mismatch."""
    expected = module.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(state) & set(expected) if state[k].shape != expected[k].shape)
    if not (missing or unexpected or wrong):
        return
    details = []
    if missing:
        details.append(f"missing {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    if unexpected:
        details.append(f"unexpected {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
    for k in wrong[:5]:
        details.append(f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}")
    raise ConfigError(
        f"{source}: {what} do not fit this {type(module).__name__} (were the sizes changed?): {'; '.join(details)}"
    )


def load_front_end_weights(module: nn.Module, path: str | Path) -> None:
    """Load the ``front_end.*`` weights of the dynfly checkpoint at ``path`` into ``module``."""
    source = f"front_end.checkpoint={str(path)!r}"
    load_prefixed(module, read_checkpoint(path, setting="front_end.checkpoint"), "front_end.", source)
