"""The LightningModule: a front-end and a trajectory head trained together (or the head alone on a frozen front-end).

Batches are dicts of :mod:`dynfly.data.schema`; waypoints are ``[B, T, 3]`` in the current body frame, metres.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import lightning.pytorch as pl
import torch
from torch import Tensor

from dynfly.data import schema
from dynfly.errors import ConfigError, NonFiniteError
from dynfly.front_ends.base import FrontEnd
from dynfly.heads.base import TrajectoryHead
from dynfly.metrics.open_loop import OpenLoopError
from dynfly.metrics.quality import TrajectoryQuality
from dynfly.types import Intent


class MotionModule(pl.LightningModule):
    """front_end (observations -> Intent) + head (Intent -> waypoints), optimised with ``optimizer``.

    optimizer: a partial ``torch.optim`` constructor taking the parameters; scheduler: an optional partial
    ``lr_scheduler`` constructor, stepped every ``step`` or ``epoch`` (``scheduler_interval``); its ``T_max=None``
    is filled with the number of times it steps in the run (the total optimizer steps, or ``trainer.max_epochs``).
    ``detach_target``: the head is conditioned on the front-end's target without gradients flowing back into the
    front-end. ``config``: the resolved run config, stored in every checkpoint.
    """

    def __init__(
        self,
        front_end: FrontEnd,
        head: TrajectoryHead,
        optimizer: Callable[..., torch.optim.Optimizer] | None = None,
        scheduler: Callable[..., Any] | None = None,
        scheduler_interval: str = "step",
        detach_target: bool = True,
        eval_steps: int | None = None,
        config: dict | None = None,
    ) -> None:
        super().__init__()
        self.front_end, self.head = front_end, head
        self.front_end.apply_freeze()
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.scheduler_interval = scheduler_interval
        self.detach_target, self.eval_steps = detach_target, eval_steps
        self.config = config or {}
        self.val_error = OpenLoopError()
        self.val_quality = TrajectoryQuality()

    # ----------------------------------------------------------------------------------------------- inference
    def intent(self, batch: dict[str, Tensor]) -> Intent:
        return self.front_end(batch)

    @torch.no_grad()
    def plan(self, batch: dict[str, Tensor], steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Waypoints ``[B, T, 3]`` (body frame) for an observation batch: front-end, then the head's sampler
        (``steps``, default ``eval_steps``, else the head's own), with no autograd graph."""
        intent = self.front_end(batch)
        return self.head.generate(intent, steps=self.eval_steps if steps is None else steps, noise=noise)

    # ------------------------------------------------------------------------------------------------ training
    def _check_batch(self, batch: dict[str, Tensor], during: str | None = None) -> None:
        """A :class:`NonFiniteError` naming the field, sample, episode and frame of the first NaN / Inf in a float
        field of ``batch``; ``during`` says where in the run (default: the training step)."""
        during = during or f"step {self.global_step}"
        for key, value in batch.items():
            if torch.is_tensor(value) and value.is_floating_point() and not torch.isfinite(value).all():
                flags = torch.atleast_1d(~torch.isfinite(value))
                bad = flags.reshape(len(flags), -1).any(1).nonzero().flatten()
                i = int(bad[0])
                where = ""
                if schema.EPISODE in batch and schema.FRAME in batch:
                    where = f" (episode {int(batch[schema.EPISODE][i])}, frame {int(batch[schema.FRAME][i])})"
                raise NonFiniteError(
                    f"{during}: batch field {key!r} has NaN/Inf in sample {i} of the batch{where}"
                )

    def _losses(self, batch: dict[str, Tensor], intent: Intent | None = None) -> dict[str, Tensor]:
        """Named loss terms of the batch; ``intent``: the front-end's output when the caller already has it."""
        intent = self.front_end(batch) if intent is None else intent
        front_terms = {f"front_end/{k}": v for k, v in self.front_end.loss(intent, batch).items()}
        head_intent = intent.detached_target() if self.detach_target else intent
        terms = dict(self.head.loss(head_intent, batch[schema.WAYPOINTS]))
        terms.update(front_terms)
        terms["loss"] = terms["loss"] + sum(
            front_terms.values(), torch.zeros((), device=terms["loss"].device)
        )
        return terms

    def _check_terms(self, terms: dict[str, Tensor]) -> None:
        finite = torch.stack([torch.isfinite(v.detach()).all() for v in terms.values()])
        if not bool(finite.all()):
            bad = [k for k, ok in zip(terms, finite.tolist()) if not ok]
            values = ", ".join(f"{k}={float(terms[k].detach()):.4g}" for k in bad)
            raise NonFiniteError(
                f"step {self.global_step}: non-finite loss term(s) {values}; training stopped"
            )

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        self._check_batch(batch)
        terms = self._losses(batch)
        self._check_terms(terms)
        size = batch[schema.TARGET].shape[0]
        self.log("train/loss", terms["loss"].detach(), prog_bar=True, batch_size=size)
        if self._logger_writes_this_step():
            self.log_dict(
                {f"train/{k}": v.detach() for k, v in terms.items() if k != "loss"}, batch_size=size
            )
        return terms["loss"]

    def _logger_writes_this_step(self) -> bool:
        """Whether the Trainer writes this step's logged values (every ``trainer.log_every_n_steps`` steps, or once
        it is stopping). The loss terms are per-step values, so on other steps they would be overwritten unseen,
        and each ``self.log`` call costs Lightning 0.3-0.7 ms: the six terms on every step were 5-7% of a default
        training step. True without a Trainer."""
        connector = getattr(self._trainer, "_logger_connector", None)
        return bool(getattr(connector, "should_update_logs", True))

    def validation_step(self, batch: dict[str, Tensor], batch_idx: int) -> None:
        # a NaN here would make val/* NaN and the checkpoint choice arbitrary, with the run reported as fine
        self._check_batch(batch, during=f"validation batch {batch_idx}")
        size = batch[schema.TARGET].shape[0]
        intent = self.front_end(batch)
        if self.head.trainable:
            terms = self._losses(batch, intent)
            self.log_dict({f"val/{k}": v for k, v in terms.items()}, batch_size=size)
        pred = self.head.generate(intent, steps=self.eval_steps)
        self.val_error.update(pred, batch[schema.WAYPOINTS])
        self.val_quality.update(pred)

    def on_validation_epoch_end(self) -> None:
        self.log_dict({f"val/{k}": v for k, v in self.val_error.compute().items()}, prog_bar=True)
        self.log_dict({f"val/{k}": v for k, v in self.val_quality.compute().items()})
        self.val_error.reset()
        self.val_quality.reset()

    def configure_optimizers(self) -> Any:
        params = [p for p in self.parameters() if p.requires_grad]
        if not params:
            raise ConfigError("nothing to train: the head has no parameters and the front-end is frozen")
        if self.optimizer_factory is None:
            raise ConfigError(
                "MotionModule(optimizer=None) cannot train: pass a partial torch.optim constructor taking the "
                "parameters, e.g. functools.partial(torch.optim.AdamW, lr=1e-4) (the `optim` config group)"
            )
        optimizer = _built("optim", self.optimizer_factory, params)
        if self.scheduler_factory is None:
            return optimizer
        kwargs = {}
        keywords = getattr(self.scheduler_factory, "keywords", {})
        if "T_max" in keywords and keywords["T_max"] is None:
            kwargs["T_max"] = self._scheduler_steps()
        scheduler = _built("scheduler", self.scheduler_factory, optimizer, **kwargs)
        return {
            "optimizer": optimizer,
            "lr_scheduler": {"scheduler": scheduler, "interval": self.scheduler_interval},
        }

    def _scheduler_steps(self) -> int:
        """How often the scheduler steps in this run: every optimizer step, or once per epoch."""
        if self.scheduler_interval == "epoch":
            epochs = self.trainer.max_epochs
            if epochs is None or epochs < 1:
                raise ConfigError(
                    f"scheduler.T_max=null with scheduler.interval=epoch needs trainer.max_epochs >= 1, got "
                    f"{epochs!r}: set trainer.max_epochs or scheduler.T_max"
                )
            return int(epochs)
        return max(1, int(self.trainer.estimated_stepping_batches))

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["dynfly_config"] = self.config


def _built(group: str, factory: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``factory(*args, **kwargs)``; torch's argument checks (``lr='abc'``, ``lr=-1``) become a
    :class:`ConfigError` naming the config ``group`` and the partial's settings."""
    try:
        return factory(*args, **kwargs)
    except (TypeError, ValueError) as exc:
        name = getattr(getattr(factory, "func", factory), "__name__", repr(factory))
        settings = getattr(factory, "keywords", {})
        raise ConfigError(f"{group}: cannot build {name} with {settings}: {exc}") from exc
