"""``python -m dynfly.train +experiment=NAME [overrides]``: train a motion layer, then test it closed loop.

Writes into the Hydra run dir: checkpoints (with the resolved config inside), logger files, closed-loop plots and
``metrics.json`` (open- and closed-loop metrics, the chosen options, seed, git revision).
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
import torch
from omegaconf import DictConfig

from dynfly.errors import ConfigError

if TYPE_CHECKING:
    import lightning.pytorch as pl

    from dynfly.data.datamodule import DynflyDataModule
    from dynfly.module import MotionModule

log = logging.getLogger(__name__)
#: what ``policy`` flies: the trained model, or the expert's reference path (the tables' Human row)
POLICIES = ("model", "expert")
warnings.filterwarnings("ignore", message=".*LeafSpec.*", category=FutureWarning)


def output_dir(cfg: DictConfig) -> Path:
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return Path(cfg.paths.output_dir)


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit (unless the head has nothing to learn or the policy is the expert), validate, test closed loop."""
    import lightning.pytorch as pl

    from dynfly.build import build_datamodule, build_module, build_named, build_trainer
    from dynfly.closed_loop import closed_loop_policy, run_closed_loop
    from dynfly.heads.inference import check_fast_paths_asked
    from dynfly.open_loop_test import open_loop_test_without_world
    from dynfly.run_info import git_revision, hydra_choices, write_metrics

    # checked before any data is built or step trained, so a bad setting cannot cost a whole fit
    device = check_run_settings(cfg)
    out = output_dir(cfg)
    pl.seed_everything(int(cfg.seed), workers=True)
    # the data first: the module's initial weights are drawn after it (the seed's meaning)
    datamodule = build_datamodule(cfg)
    module = build_module(cfg)
    check_fast_paths_asked(module.head, cfg.get("inference"))
    fitted = cfg.policy == "model" and module.head.trainable
    check_what_is_trained(cfg, module, fitted)
    loggers = build_named(cfg.get("logger"), "logger")
    callbacks = callbacks_for(loggers, build_named(cfg.get("callbacks"), "callbacks"))
    trainer: pl.Trainer = build_trainer(cfg, logger=loggers or False, callbacks=callbacks)

    checkpoint = _fit(trainer, module, datamodule, cfg.get("ckpt_path")) if fitted else None
    open_loop: dict[str, float] = {}
    if cfg.policy == "model":
        results = trainer.validate(module, datamodule=datamodule, verbose=False)
        open_loop = {k.removeprefix("val/"): float(v) for k, v in (results[0] if results else {}).items()}

    closed: dict = {}
    open_test: dict = {}
    eval_warnings: list[str] = []
    if cfg.closed_loop and trainer.is_global_zero:
        pl.seed_everything(int(cfg.seed), workers=True)
        policy = None
        if cfg.policy == "model":  # Lightning's teardown left the module on the CPU: eval.device places it
            policy, eval_warnings = closed_loop_policy(module, cfg.eval, device)
        closed = run_closed_loop(
            datamodule.source, policy, cfg.eval, int(cfg.horizon), int(datamodule.history), out, loggers
        )
        if not closed:
            open_test = open_loop_test_without_world(policy, datamodule, cfg.eval)
    metrics = {
        "status": "ok",
        "task_name": cfg.task_name,
        "seed": int(cfg.seed),
        "options": hydra_choices(),
        "policy": cfg.policy,
        "trained": fitted and trainer.global_step > 0,
        "global_step": int(trainer.global_step),
        "checkpoint": checkpoint,
        "git_revision": git_revision(),
        "open_loop": open_loop,
        "closed_loop": closed,
    }
    if (closed or open_test) and cfg.policy == "model":
        metrics["closed_loop_device"] = str(device)
    if open_test:
        metrics["open_loop_test"] = open_test
    if eval_warnings:
        metrics["warnings"] = eval_warnings
    if trainer.is_global_zero:
        write_metrics(out / "metrics.json", **metrics)
        log.info("metrics written to %s", out / "metrics.json")
    _finish_wandb(loggers)
    return metrics


def callbacks_for(loggers: list[Any], callbacks: list[Any]) -> list[Any]:
    """``callbacks`` without those that need a logger when there is none (``logger=none``): Lightning refuses
    to start with a ``LearningRateMonitor`` and nothing to write its values to."""
    from lightning.pytorch.callbacks import LearningRateMonitor

    if loggers:
        return callbacks
    kept = [c for c in callbacks if not isinstance(c, LearningRateMonitor)]
    if len(kept) < len(callbacks):
        log.info("no logger: the learning-rate monitor is off")
    return kept


def check_run_settings(cfg: DictConfig) -> torch.device | None:
    """Every setting that can be checked from the config alone (``policy``, ``seed``, the config's pairings, the
    ``eval`` settings); returns the closed loop's device (None without a closed loop)."""
    from dynfly.build import check_config
    from dynfly.checks import choice, count
    from dynfly.closed_loop import check_eval_settings

    choice("policy", cfg.policy, POLICIES)
    count("seed", cfg.seed, 0)
    check_config(cfg)
    if cfg.closed_loop:
        return check_eval_settings(cfg.eval, int(cfg.horizon))
    count("eval.steps", cfg.eval.get("steps"), 1, optional=True)  # validation samples with it all the same
    return None


def check_what_is_trained(cfg: DictConfig, module: MotionModule, fitted: bool) -> None:
    """A fit must have steps to take, and a resume ``ckpt_path`` a fit to resume (and must fit ``module``)."""
    from dynfly.resume import check_resume_checkpoint

    if fitted:
        for key in ("max_epochs", "max_steps"):
            if cfg.trainer.get(key) == 0:
                raise ConfigError(f"trainer.{key}=0 trains nothing (-1 or null: no limit)")
        check_resume_checkpoint(cfg.get("ckpt_path"), module, cfg)
    elif cfg.get("ckpt_path"):
        why = (
            "policy=expert"
            if cfg.policy == "expert"
            else f"the {type(module.head).__name__} has nothing to learn"
        )
        raise ConfigError(
            f"ckpt_path={cfg.ckpt_path!r} resumes training, but this run trains nothing ({why}); to evaluate a "
            f"checkpoint: python -m dynfly.evaluate ckpt_path={cfg.ckpt_path}"
        )


def _fit(
    trainer: pl.Trainer, module: MotionModule, datamodule: DynflyDataModule, ckpt_path: str | None
) -> str | None:
    """Fit (resuming from ``ckpt_path`` when given) and load the best checkpoint's weights back into ``module``
    for the tests; returns that checkpoint's path (None without a checkpoint callback)."""
    trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)
    checkpoint = _best_checkpoint(trainer)
    if checkpoint:
        state = torch.load(checkpoint, map_location="cpu", weights_only=False)["state_dict"]
        module.load_state_dict(state)
        log.info("closed-loop test uses checkpoint %s", checkpoint)
    return checkpoint


def _best_checkpoint(trainer) -> str | None:
    callback = trainer.checkpoint_callback
    if callback is None:
        return None
    return callback.best_model_path or callback.last_model_path or None


def _finish_wandb(loggers: list[Any]) -> None:
    """Close the wandb run so multirun jobs do not merge into one."""
    if any(type(lg).__name__ == "WandbLogger" for lg in loggers):
        import wandb

        wandb.finish()


#: Lightning's loggers that install console handlers of their own on import
LIGHTNING_LOGGERS = ("lightning", "lightning.pytorch", "lightning.fabric")


def _not_an_advert(record: logging.LogRecord) -> bool:
    """False for Lightning's "💡 Tip" lines (it advertises a hosted logger at every ``Trainer`` start)."""
    return not record.getMessage().startswith("💡 Tip")


def route_lightning_logs_through_hydra() -> None:
    """Lightning adds its own console handlers when imported; drop them so each message prints once, in Hydra's
    format, and still reaches the run's log file (Lightning's tips are left out)."""
    import lightning.pytorch  # noqa: F401  (the import installs the handlers removed here)

    for name in LIGHTNING_LOGGERS:
        logger = logging.getLogger(name)
        logger.handlers.clear()
        logger.propagate = True
    logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(_not_an_advert)


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    from dynfly.cli_errors import reported_errors

    with reported_errors("dynfly.train"):
        route_lightning_logs_through_hydra()
        metrics = train(cfg)
    return metrics["open_loop"].get("ADE")


if __name__ == "__main__":
    main()
