"""MotionModule: NaN in a batch and NaN loss terms stop training with a message naming step and field; the loss
adds the front-end's terms and cuts the head's gradient into its target; a scheduler's T_max fits its interval."""

from __future__ import annotations

import pytest
import torch

from dynfly.build import build_module
from dynfly.data import schema
from dynfly.errors import NonFiniteError
from helpers import composed


def _batch(module, tmp_path) -> dict:
    from dynfly.build import build_datamodule

    with composed(["debug=fast"], output_dir=tmp_path) as cfg:
        dm = build_datamodule(cfg)
    return next(iter(dm.train_dataloader()))


@pytest.fixture()
def module_and_batch(tmp_path):
    with composed(["debug=fast"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
    return module, _batch(module, tmp_path)


def test_nan_in_a_batch_names_the_field_episode_and_frame(module_and_batch) -> None:
    module, batch = module_and_batch
    batch[schema.DEPTH][3, 0, 0, 0] = float("nan")
    with pytest.raises(
        NonFiniteError, match=r"^step 0: batch field 'depth'.*sample 3.*episode \d+, frame \d+"
    ):
        module.training_step(batch, 0)


def test_nan_in_a_validation_batch_is_named_too(module_and_batch) -> None:
    """Unchecked, it made every val/* NaN and the best-checkpoint choice arbitrary in a run reported as fine."""
    module, batch = module_and_batch
    batch[schema.WAYPOINTS][5, -1, 2] = float("inf")
    with pytest.raises(NonFiniteError, match=r"^validation batch 7: batch field 'waypoints'.*sample 5"):
        module.validation_step(batch, 7)


def test_nan_loss_term_names_the_term(module_and_batch, monkeypatch) -> None:
    module, batch = module_and_batch
    original = module.head.loss

    def broken(intent, expert):
        terms = original(intent, expert)
        terms["vel"] = terms["vel"] * float("inf")
        return terms

    monkeypatch.setattr(module.head, "loss", broken)
    with pytest.raises(NonFiniteError, match=r"step 0: non-finite loss term\(s\) vel=inf"):
        module.training_step(batch, 0)


def test_loss_terms_are_logged_on_the_steps_the_logger_writes(module_and_batch, tmp_path) -> None:
    """The per-step loss terms go through ``self.log`` only on the steps the Trainer writes (every
    ``log_every_n_steps``): the written metrics still hold every term at every written step."""
    import csv

    import lightning.pytorch as pl
    from lightning.pytorch.loggers import CSVLogger

    module, batch = module_and_batch
    calls = []
    log_dict = module.log_dict
    module.log_dict = lambda values, **kw: calls.append(sorted(values)) or log_dict(values, **kw)
    loader = torch.utils.data.DataLoader([batch] * 7, batch_size=None)
    trainer = pl.Trainer(
        accelerator="cpu",
        max_steps=7,
        log_every_n_steps=3,
        logger=CSVLogger(tmp_path, name="log"),
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
    )
    trainer.fit(module, train_dataloaders=loader)
    with open(next(tmp_path.rglob("metrics.csv"))) as f:
        rows = [row for row in csv.DictReader(f) if row.get("train/loss")]
    assert [int(row["step"]) for row in rows] == [2, 5]  # steps 3 and 6 of 7 (0-based 2, 5)
    terms = [key for key in rows[0] if key.startswith("train/") and key != "train/loss"]
    assert terms and all(row[key] for row in rows for key in terms)
    assert len(calls) == len(rows)  # logged exactly where written
    assert module._logger_writes_this_step()  # without a running Trainer every step logs


@pytest.fixture()
def longfly_module_and_batch(tmp_path):
    """A module over the LongFly front-end, whose intent loss is a front-end term (the oracle has none)."""
    with composed(["debug=fast", "front_end=longfly"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
    return module, _batch(module, tmp_path)


def test_front_end_terms_enter_the_loss_and_detach_target_cuts_the_head_gradient(
    longfly_module_and_batch,
) -> None:
    module, batch = longfly_module_and_batch
    torch.manual_seed(0)
    terms = module._losses(batch)
    assert float(terms["front_end/intent"].detach()) > 0
    torch.manual_seed(0)
    intent = module.front_end(batch)
    head = module.head.loss(intent.detached_target(), batch[schema.WAYPOINTS])["loss"]
    torch.testing.assert_close(terms["loss"], head + terms["front_end/intent"])

    def head_gradient_reaches_the_target_head(detach: bool) -> bool:
        module.zero_grad(set_to_none=True)
        module.detach_target = detach
        torch.manual_seed(0)
        terms = module._losses(batch)
        (terms["loss"] - terms["front_end/intent"]).backward()
        grads = [p.grad for p in module.front_end.target_head.parameters()]
        return any(g is not None and bool(g.abs().sum() > 0) for g in grads)

    assert not head_gradient_reaches_the_target_head(detach=True)
    assert head_gradient_reaches_the_target_head(detach=False)


@pytest.mark.parametrize(("interval", "expected"), [("step", 30), ("epoch", 3)])
def test_cosine_t_max_is_the_number_of_scheduler_steps(interval, expected) -> None:
    """``T_max=None`` is filled with how often the scheduler steps: every optimizer step or once per epoch."""
    import functools
    from types import SimpleNamespace

    from dynfly.front_ends.precomputed import PrecomputedFrontEnd
    from dynfly.heads import MLPHead
    from dynfly.module import MotionModule

    module = MotionModule(
        PrecomputedFrontEnd(8),
        MLPHead(8, 7, hidden_dim=8),
        optimizer=functools.partial(torch.optim.SGD, lr=1.0),
        scheduler=functools.partial(torch.optim.lr_scheduler.CosineAnnealingLR, T_max=None),
        scheduler_interval=interval,
    )
    module._trainer = SimpleNamespace(max_epochs=3, estimated_stepping_batches=30)
    config = module.configure_optimizers()
    assert config["lr_scheduler"]["scheduler"].T_max == expected
    if interval == "epoch":
        module._trainer = SimpleNamespace(max_epochs=-1, estimated_stepping_batches=30)
        with pytest.raises(
            ValueError, match=r"scheduler\.interval=epoch needs trainer\.max_epochs >= 1, got -1"
        ):
            module.configure_optimizers()


def test_nan_in_a_one_dimensional_field_is_named(module_and_batch) -> None:
    module, batch = module_and_batch
    batch["weight"] = torch.ones(batch[schema.TARGET].shape[0])
    batch["weight"][2] = float("nan")
    with pytest.raises(NonFiniteError, match=r"'weight'.*sample 2"):
        module.training_step(batch, 0)


def test_a_module_without_an_optimizer_or_parameters_says_why_it_cannot_train() -> None:
    from dynfly.errors import ConfigError
    from dynfly.front_ends.precomputed import PrecomputedFrontEnd
    from dynfly.heads import MLPHead
    from dynfly.heads.baselines import FixedHead
    from dynfly.module import MotionModule

    with pytest.raises(ConfigError, match=r"MotionModule\(optimizer=None\) cannot train.*functools\.partial"):
        MotionModule(PrecomputedFrontEnd(8), MLPHead(8, 7, hidden_dim=8)).configure_optimizers()
    with pytest.raises(ConfigError, match="nothing to train"):
        MotionModule(PrecomputedFrontEnd(8, freeze=True), FixedHead(8, 7)).configure_optimizers()


def test_plan_builds_no_graph_and_names_zero_steps(module_and_batch) -> None:
    """``steps=0`` fell back to the default steps (``steps or eval_steps``); the plan carried an autograd graph."""
    from dynfly.errors import ConfigError

    module, batch = module_and_batch
    noise = torch.randn(batch[schema.TARGET].shape[0], module.head.n_ctrl, 3)
    plan = module.plan(batch, steps=2, noise=noise)
    assert plan.shape == batch[schema.WAYPOINTS].shape and not plan.requires_grad
    with pytest.raises(ConfigError, match=r"steps=0"):
        module.plan(batch, steps=0, noise=noise)


@pytest.mark.parametrize(("option", "interval"), [("step", "epoch"), ("cosine", "step")])
def test_the_scheduler_steps_at_its_configured_interval(option: str, interval: str, tmp_path) -> None:
    """``scheduler=step`` (TravelUAV's StepLR(5, 0.1), meant per epoch) was handed to Lightning with
    ``interval="step"``: the learning rate fell tenfold every 5 optimizer steps instead of every 5 epochs."""
    from types import SimpleNamespace

    with composed(["debug=fast", f"scheduler={option}"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
    assert module.scheduler_interval == interval
    module._trainer = SimpleNamespace(max_epochs=3, estimated_stepping_batches=30)
    config = module.configure_optimizers()
    assert config["lr_scheduler"]["interval"] == interval
    if option == "step":
        scheduler = config["lr_scheduler"]["scheduler"]
        assert isinstance(scheduler, torch.optim.lr_scheduler.StepLR)
        assert (scheduler.step_size, scheduler.gamma) == (5, 0.1)


@pytest.mark.filterwarnings("ignore:You are trying to `self.log\\(\\)`")
def test_validation_samples_with_the_eval_steps(module_and_batch, monkeypatch) -> None:
    """validation_step called ``head.generate(intent)`` without ``steps=eval_steps``: val/ADE (and the best
    checkpoint chosen on it) came from the head's default sampler steps, not the ``eval.steps`` asked for."""
    module, batch = module_and_batch
    module.eval_steps = 2
    seen: list[int | None] = []
    generate = module.head.generate

    def recording(intent, steps: int | None = None, noise=None):
        seen.append(steps)
        return generate(intent, steps=steps, noise=noise)

    monkeypatch.setattr(module.head, "generate", recording)
    assert module.head.steps != 2  # the head's own default differs, so the spy can tell them apart
    with torch.no_grad():
        module.validation_step(batch, 0)
    assert seen == [2]
    assert module.val_error.compute()["ADE"] > 0


@pytest.mark.parametrize(("override", "expected"), [("eval.steps=3", 3), ("eval.steps=null", None)])
def test_build_module_takes_the_eval_steps(override: str, expected: int | None, tmp_path) -> None:
    """build_module dropped ``eval.steps``: validation and ``plan`` sampled with the head's default steps."""
    with composed(["debug=fast", override], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
    assert module.eval_steps == expected
