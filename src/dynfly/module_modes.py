"""Train / eval mode of a torch module for the span of a block, put back as it was, submodule by submodule."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from torch import nn


@contextmanager
def evaluating(module: nn.Module) -> Iterator[nn.Module]:
    """``module`` in eval mode inside the block (dropout and other train-only behaviour off); afterwards every
    submodule is back in its own mode, also where they differed (a frozen front-end in eval mode inside a model
    in train mode), whatever the block raised."""
    modes = [(sub, sub.training) for sub in module.modules()]
    module.eval()
    try:
        yield module
    finally:
        for sub, training in modes:
            sub.training = training
