"""MotionModule values on a hand-built module: the first non-finite sample is the one named, validation measures
the predictions (per epoch), and ``plan`` samples with the eval steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dynfly.data import schema
from dynfly.errors import NonFiniteError
from dynfly.front_ends.base import FrontEnd
from dynfly.heads import FixedHead, SplineDiTHead
from dynfly.metrics.quality import path_quality
from dynfly.module import MotionModule
from dynfly.types import Intent

CONTEXT_DIM, HORIZON = 4, 6


class _PassThrough(FrontEnd):
    """A front-end without parameters: the batch's own context and target."""

    context_dim = CONTEXT_DIM

    def forward(self, batch: dict[str, torch.Tensor]) -> Intent:
        return Intent(batch["context"], batch[schema.TARGET])


def _arc(batch: int, turn: float) -> torch.Tensor:
    """``[B, T, 3]`` waypoints 1 m apart turning by ``turn`` radians per step (a different start per sample)."""
    heading = 0.1 * torch.arange(batch, dtype=torch.float64)[:, None] + turn * torch.arange(HORIZON)
    steps = torch.stack([heading.cos(), heading.sin(), torch.zeros_like(heading)], dim=-1)
    return steps.cumsum(dim=1).float()


def _batch(waypoints: torch.Tensor) -> dict[str, torch.Tensor]:
    size = waypoints.shape[0]
    return {
        "context": torch.randn(size, CONTEXT_DIM, generator=torch.Generator().manual_seed(size)),
        schema.TARGET: waypoints[:, min(4, HORIZON - 1)].clone(),
        schema.WAYPOINTS: waypoints,
        schema.EPISODE: torch.arange(10, 10 + size),
        schema.FRAME: torch.arange(100, 100 + size),
    }


def _recording(module: MotionModule) -> list[dict]:
    logged: list[dict] = []
    module.log_dict = lambda values, **kw: logged.append({k: float(v) for k, v in values.items()})
    return logged


def test_the_first_non_finite_sample_is_named() -> None:
    """With NaN / Inf in several samples the message names the first of them, with its episode and frame."""
    module = MotionModule(_PassThrough(), FixedHead(CONTEXT_DIM, HORIZON))
    batch = _batch(_arc(5, 0.2))
    batch[schema.WAYPOINTS][3, 2, 0] = float("nan")
    batch[schema.WAYPOINTS][1, 4, 1] = float("inf")
    with pytest.raises(
        NonFiniteError, match=r"'waypoints' has NaN/Inf in sample 1 .*\(episode 11, frame 101\)"
    ):
        module.training_step(batch, 0)


def test_validation_quality_is_that_of_the_predictions() -> None:
    """``val/Turn*``, ``val/Smooth*`` measure the planned waypoints (a straight FixedHead plan), not the expert's
    turning waypoints; ``val/ADE`` / ``val/FDE`` the plan against the expert."""
    module = MotionModule(_PassThrough(), FixedHead(CONTEXT_DIM, HORIZON))
    logged = _recording(module)
    expert = _arc(3, 0.3)
    module.validation_step(_batch(expert), 0)
    module.on_validation_epoch_end()
    values = {k: v for d in logged for k, v in d.items()}
    straight = path_quality(np.stack([np.arange(1.0, HORIZON + 1), np.zeros(HORIZON), np.zeros(HORIZON)], 1))
    for name in ("SmoothMean", "SmoothVar", "TurnMean", "TurnVar"):
        assert values[f"val/{name}"] == pytest.approx(straight[name], abs=1e-9), name
    assert values["val/TurnMean"] < 1e-3 < path_quality(expert[0].numpy())["TurnMean"]
    plan = module.plan(_batch(expert)).double()
    error = (plan - expert.double()).norm(dim=-1)
    assert values["val/ADE"] == pytest.approx(float(error.mean()), rel=1e-6)
    assert values["val/FDE"] == pytest.approx(float(error[:, -1].mean()), rel=1e-6)


def test_validation_errors_are_per_epoch() -> None:
    """Each validation epoch reports the ADE / FDE of its own batches: the states are reset after the epoch."""
    module = MotionModule(_PassThrough(), FixedHead(CONTEXT_DIM, HORIZON))
    logged = _recording(module)
    per_epoch = []
    for turn in (0.0, 0.5):
        expert = _arc(4, turn)
        module.validation_step(_batch(expert), 0)
        module.on_validation_epoch_end()
        error = (module.plan(_batch(expert)).double() - expert.double()).norm(dim=-1)
        per_epoch.append((float(error.mean()), float(error[:, -1].mean())))
    ade = [d["val/ADE"] for d in logged if "val/ADE" in d]
    fde = [d["val/FDE"] for d in logged if "val/FDE" in d]
    assert ade == pytest.approx([e[0] for e in per_epoch], rel=1e-6)
    assert fde == pytest.approx([e[1] for e in per_epoch], rel=1e-6)
    assert not math.isclose(ade[0], ade[1], rel_tol=1e-3)


def test_plan_without_steps_samples_with_the_eval_steps() -> None:
    """``plan(batch)`` runs the head's sampler with ``eval_steps`` (not the head's own default) and an explicit
    ``steps`` overrides it."""
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, hidden_dim=32, depth=1, heads=4, steps=10)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in head.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.15)
    head.eval()
    module = MotionModule(_PassThrough(), head, eval_steps=2)
    batch = _batch(_arc(3, 0.2))
    noise = torch.randn(3, head.n_ctrl, 3, generator=gen)
    intent = Intent(batch["context"], batch[schema.TARGET])
    two, ten = head.generate(intent, steps=2, noise=noise), head.generate(intent, steps=10, noise=noise)
    assert (two - ten).abs().max() > 1e-3
    torch.testing.assert_close(module.plan(batch, noise=noise), two)
    torch.testing.assert_close(module.plan(batch, steps=10, noise=noise), ten)
