"""Section 2: training steps/s of the default ``MotionModule`` under the Lightning Trainer vs a plain PyTorch loop.

Both loops run the same module (``build_module(cfg)``, copied from one initialisation), the same optimizer from
``configure_optimizers``, gradient clipping as ``cfg.trainer`` sets it, and the same batches, materialised once from
the config's datamodule so data loading costs nothing in either. The Trainer runs without logger, checkpointing,
progress bar, model summary or validation. Steps after ``train_warmup_steps`` are timed (a callback reads the clock
at the first timed batch start and the last batch end). Target: Lightning >= 0.9x the plain loop.
"""

from __future__ import annotations

import copy
import logging
import statistics
import time
import warnings
from typing import Any

import torch

from dynfly.bench.report import Row, speedup_row
from dynfly.bench.settings import BenchSettings
from dynfly.errors import ConfigError

SECTION = "2 training"
TARGET = 0.9


def materialise_batches(cfg, count: int) -> list[dict[str, Any]]:
    """``count`` training batches of the config's datamodule (cycling through its loader), kept in memory."""
    from dynfly.build import build_datamodule

    datamodule = build_datamodule(cfg)
    datamodule.setup("fit")
    batches: list[dict[str, Any]] = []
    while len(batches) < count:
        for batch in datamodule.train_dataloader():
            batches.append(batch)
            if len(batches) == count:
                break
    return batches


class _ListDataset(torch.utils.data.Dataset):
    def __init__(self, items: list) -> None:
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int):
        return self.items[i]


def _first_optimizer(configured: Any) -> torch.optim.Optimizer:
    if isinstance(configured, torch.optim.Optimizer):
        return configured
    if isinstance(configured, dict):
        return configured["optimizer"]
    if isinstance(configured, (list, tuple)):
        return _first_optimizer(configured[0])
    raise TypeError(f"configure_optimizers returned {type(configured).__name__}; cannot find the optimizer")


class PlainSteps:
    """Optimizer steps of ``module`` outside Lightning, each as the Trainer takes one: ``training_step`` ->
    zero_grad -> backward -> (clip) -> step, on the optimizer of ``configure_optimizers``; the clipping is the
    Trainer's ``gradient_clip_algorithm`` (``norm`` or ``value``) at ``clip`` (None: none). The caller silences
    the warnings of ``self.log`` without a Trainer (around its loop, not per step)."""

    def __init__(self, module, clip: float | None = None, algorithm: str = "norm") -> None:
        if algorithm not in ("norm", "value"):
            raise ConfigError(f"trainer.gradient_clip_algorithm must be 'norm' or 'value', got {algorithm!r}")
        self.module, self.clip = module, clip
        self.clip_grads = (
            torch.nn.utils.clip_grad_norm_ if algorithm == "norm" else torch.nn.utils.clip_grad_value_
        )
        self.optimizer = _first_optimizer(module.configure_optimizers())
        self.params = [p for g in self.optimizer.param_groups for p in g["params"]]

    @classmethod
    def of_config(cls, module, trainer_cfg: Any) -> PlainSteps:
        """The steps ``cfg.trainer`` would take (its ``gradient_clip_val`` / ``gradient_clip_algorithm``)."""
        algorithm = str(trainer_cfg.get("gradient_clip_algorithm") or "norm")
        return cls(module, trainer_cfg.get("gradient_clip_val"), algorithm)

    def step(self, batch: dict, index: int) -> None:
        loss = self.module.training_step(batch, index)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.clip:
            self.clip_grads(self.params, self.clip)
        self.optimizer.step()


def plain_loop_seconds(
    module, batches: list, warmup: int, clip: float | None, algorithm: str = "norm"
) -> float:
    """Seconds of the :class:`PlainSteps` (``clip``, ``algorithm``) over ``batches`` after ``warmup``."""
    steps = PlainSteps(module, clip, algorithm)
    module.train()
    start = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # self.log without a Trainer warns and does nothing
        for i, batch in enumerate(batches):
            if i == warmup:
                start = time.perf_counter()
            steps.step(batch, i)
    return time.perf_counter() - start


def lightning_seconds(module, batches: list, warmup: int, trainer_cfg) -> float:
    """Seconds of the Trainer's steps after ``warmup`` (same batches, ``max_steps = len(batches)``)."""
    import lightning.pytorch as pl

    clock: dict[str, float] = {}

    class _Clock(pl.Callback):
        def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
            if batch_idx == warmup:
                clock["start"] = time.perf_counter()

        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
            clock["end"] = time.perf_counter()

    lightning_log = logging.getLogger("lightning.pytorch")
    level = lightning_log.level
    lightning_log.setLevel(logging.WARNING)  # its start-up notes would interleave with the report
    try:
        trainer = pl.Trainer(
            accelerator="cpu",
            devices=1,
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            max_steps=len(batches),
            max_epochs=-1,
            limit_val_batches=0,
            num_sanity_val_steps=0,
            precision=trainer_cfg.get("precision", "32-true"),
            gradient_clip_val=trainer_cfg.get("gradient_clip_val"),
            gradient_clip_algorithm=trainer_cfg.get("gradient_clip_algorithm", "norm"),
            callbacks=[_Clock()],
        )
        loader = torch.utils.data.DataLoader(_ListDataset(batches), batch_size=None, shuffle=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            trainer.fit(module, train_dataloaders=loader)
    finally:
        lightning_log.setLevel(level)
    return clock["end"] - clock["start"]


def run(s: BenchSettings) -> list[Row]:
    from dynfly.bench.config import compose_train
    from dynfly.build import build_module

    cfg = compose_train(["trainer=cpu", "trainer.precision=32-true", *s.train_overrides])
    batches = materialise_batches(cfg, s.train_warmup_steps + s.train_steps)
    torch.manual_seed(0)
    initial = build_module(cfg)
    clip = cfg.trainer.get("gradient_clip_val")
    algorithm = str(cfg.trainer.get("gradient_clip_algorithm") or "norm")
    plain, light = [], []
    for _ in range(s.train_rounds):
        torch.manual_seed(0)
        plain.append(
            s.train_steps
            / plain_loop_seconds(copy.deepcopy(initial), batches, s.train_warmup_steps, clip, algorithm)
        )
        torch.manual_seed(0)
        light.append(
            s.train_steps
            / lightning_seconds(copy.deepcopy(initial), batches, s.train_warmup_steps, cfg.trainer)
        )
    head = cfg.head.get("_target_", "?").rsplit(".", 1)[-1]
    return [
        speedup_row(
            SECTION,
            f"Lightning Trainer ({head}, batch {cfg.data.batch_size})",
            statistics.median(light),
            "plain PyTorch loop",
            statistics.median(plain),
            "steps/s",
            TARGET,
            details={
                "rounds_lightning": light,
                "rounds_plain": plain,
                "timed_steps": s.train_steps,
                "warmup_steps": s.train_warmup_steps,
                "parameters": sum(p.numel() for p in initial.parameters() if p.requires_grad),
                "gradient_clip_val": clip,
                "gradient_clip_algorithm": algorithm,
            },
        )
    ]
