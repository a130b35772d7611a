"""Checks of a resume checkpoint (``python -m dynfly.train ckpt_path=...``) against the run, before the fit.

Lightning restores the weights, the optimizer and scheduler state (learning rate included) and the loop counters
from the checkpoint, so a resume that cannot work, or would silently not do what the command line says, is a
:class:`~dynfly.errors.ConfigError` naming ``ckpt_path`` here rather than a traceback from inside Lightning or a
run that trains nothing: a missing or unreadable file, weights of other sizes, optimizer or scheduler settings other
than the checkpoint's run had, and a checkpoint that has already trained as far as ``trainer.max_epochs`` /
``max_steps`` go.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from dynfly.errors import ConfigError

#: ``ckpt_path`` values that Lightning resolves itself (``last``: the newest checkpoint of this run's folder)
LIGHTNING_CKPT_PATHS = ("last", "hpc")
#: the config groups whose state a resume restores from the checkpoint instead of building it from the config
RESTORED_GROUPS = ("optim", "scheduler")


def check_resume_checkpoint(ckpt_path: str | None, module, cfg: DictConfig | None = None) -> None:
    """Check a resume ``ckpt_path`` against ``module`` (its weights must fit) and, given the run's ``cfg``, against
    its ``optim`` / ``scheduler`` settings and training length. Lightning's own values (``last``, ``hpc``,
    ``registry...``) are left to Lightning."""
    from dynfly.front_ends.checkpoint import check_weights_fit, read_checkpoint

    if ckpt_path in (None, "") or ckpt_path in LIGHTNING_CKPT_PATHS or str(ckpt_path).startswith("registry"):
        return
    checkpoint = read_checkpoint(ckpt_path, setting="ckpt_path")
    source = f"ckpt_path={str(ckpt_path)!r}"
    check_weights_fit(module, checkpoint["state_dict"], source)
    if cfg is None:
        return
    _check_restored_groups(checkpoint, cfg, source)
    _check_something_left(checkpoint, cfg, source)


def _plain(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def _check_restored_groups(checkpoint: dict, cfg: DictConfig, source: str) -> None:
    stored = checkpoint.get("dynfly_config") or {}
    for group in RESTORED_GROUPS:
        if group not in stored:
            continue
        now, then = _plain(cfg.get(group)) or {}, stored[group] or {}
        if now != then:
            changed = sorted(k for k in set(now) | set(then) if now.get(k) != then.get(k))
            was = ", ".join(f"{group}.{k}={then.get(k)!r} (now {now.get(k)!r})" for k in changed)
            raise ConfigError(
                f"{source}: a resume restores the checkpoint's {group} state, so its settings would not apply: "
                f"the checkpoint's run had {was}; leave {group} as it was, or start a new run without ckpt_path"
            )


def _check_something_left(checkpoint: dict, cfg: DictConfig, source: str) -> None:
    """The checkpoint's finished epochs / steps against ``trainer.max_epochs`` / ``max_steps`` (-1, None: no limit)."""
    progress = checkpoint.get("loops", {}).get("fit_loop", {}).get("epoch_progress", {}).get("current", {})
    epochs, steps = progress.get("processed"), checkpoint.get("global_step")
    max_epochs, max_steps = cfg.trainer.get("max_epochs"), cfg.trainer.get("max_steps")
    if isinstance(epochs, int) and isinstance(max_epochs, int) and max_epochs >= 0 and epochs >= max_epochs:
        raise ConfigError(
            f"{source}: the checkpoint has trained {epochs} epoch(s) and trainer.max_epochs={max_epochs} leaves "
            f"nothing to train; raise trainer.max_epochs (to evaluate it: python -m dynfly.evaluate {source})"
        )
    if isinstance(steps, int) and isinstance(max_steps, int) and max_steps >= 0 and steps >= max_steps:
        raise ConfigError(
            f"{source}: the checkpoint has trained {steps} step(s) and trainer.max_steps={max_steps} leaves "
            "nothing to train; raise trainer.max_steps"
        )
