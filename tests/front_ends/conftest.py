"""Fixtures of the front-end tests."""

from __future__ import annotations

import pytest
import torch

from synthetic_batch import make_batch


@pytest.fixture(scope="session")
def batch() -> dict[str, torch.Tensor]:
    torch.set_num_threads(1)
    return make_batch()
