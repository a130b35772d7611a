"""History depth travels as uint8 codes: the conversion to metres and the LongFly memory that reads them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfly.data import schema
from dynfly.front_ends.encoders import SlotMemory, depth_code_metres


def test_codes_convert_to_the_correctly_rounded_metres():
    codes = torch.arange(256, dtype=torch.uint8)
    metres = depth_code_metres(codes)
    expected = (np.arange(256, dtype=np.float64) / schema.DEPTH_UINT8_SCALE).astype(np.float32)
    assert metres.dtype == torch.float32
    np.testing.assert_array_equal(metres.numpy(), expected)
    assert float(metres[255]) == pytest.approx(schema.DEPTH_MAX)
    # any shape; the codes' own values, not their positions
    grid = torch.tensor([[0, 51], [255, 102]], dtype=torch.uint8)
    np.testing.assert_array_equal(depth_code_metres(grid).numpy(), expected[[[0, 51], [255, 102]]])


def test_metres_are_refused_as_codes():
    with pytest.raises(TypeError, match=r"uint8 depth codes, got torch\.float32"):
        depth_code_metres(torch.zeros(3))


def test_batches_carry_history_depth_as_codes(batch):
    history = batch[schema.HISTORY_DEPTH]
    assert history.dtype == torch.uint8
    assert int(history.max()) > 0 and history.shape[1] == batch[schema.HISTORY_MASK].shape[1]


def test_memory_reads_codes_as_their_metres(batch):
    torch.manual_seed(0)
    memory = SlotMemory(dim=32, history=batch[schema.HISTORY_DEPTH].shape[1]).eval()
    codes, mask = batch[schema.HISTORY_DEPTH], batch[schema.HISTORY_MASK].bool()
    with torch.no_grad():
        from_codes = memory(codes, mask)
        from_metres = memory(depth_code_metres(codes), mask)
    torch.testing.assert_close(from_codes, from_metres, rtol=0, atol=0)
    # the conversion matters: the raw codes read as metres would give other slots
    with torch.no_grad():
        assert not torch.allclose(memory(codes.float(), mask), from_codes)
