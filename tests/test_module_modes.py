"""evaluating(): a module in eval mode for a block, each submodule's own mode back after, also on an error."""

from __future__ import annotations

import pytest
from torch import nn

from dynfly.module_modes import evaluating


def _model() -> nn.Sequential:
    """A model in train mode holding a frozen part in eval mode (a pretrained front-end, say)."""
    frozen = nn.Sequential(nn.Linear(2, 2), nn.Dropout(0.5))
    model = nn.Sequential(nn.Linear(2, 2), nn.Dropout(0.5), frozen).train()
    frozen.eval()
    return model


def _modes(module: nn.Module) -> list[bool]:
    return [m.training for m in module.modules()]


def test_each_submodule_gets_its_own_mode_back() -> None:
    """Putting back ``module.train(was_training)`` would switch the frozen part to train mode too."""
    model = _model()
    before = _modes(model)
    assert before == [True, True, True, False, False, False]
    with evaluating(model) as inside:
        assert inside is model and not any(_modes(model))
    assert _modes(model) == before


def test_the_modes_come_back_when_the_block_raises_or_switches_them() -> None:
    model = _model()
    before = _modes(model)
    with pytest.raises(RuntimeError), evaluating(model):
        model.train()  # the block may switch modes itself (a contract check runs loss in train mode)
        raise RuntimeError("stop")
    assert _modes(model) == before
