"""MotionModule guards: NaN in a batch and NaN loss terms stop training with a message naming step and field."""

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
    with pytest.raises(NonFiniteError, match=r"'depth'.*sample 3.*episode \d+, frame \d+"):
        module.training_step(batch, 0)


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


def test_training_step_returns_the_weighted_sum_with_front_end_terms(module_and_batch) -> None:
    module, batch = module_and_batch
    torch.manual_seed(0)
    terms = module._losses(batch)
    front = sum(v for k, v in terms.items() if k.startswith("front_end/"))
    torch.manual_seed(0)
    intent = module.front_end(batch)
    head_terms = module.head.loss(intent.detached_target(), batch[schema.WAYPOINTS])
    assert torch.allclose(terms["loss"], head_terms["loss"] + front)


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
