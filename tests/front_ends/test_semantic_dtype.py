"""Observations carry semantic ids as uint8: every front-end that embeds them gives the same outputs for uint8
ids as for the same ids as int64."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from dynfly.build import build_front_end
from dynfly.data import schema

CONF = Path(__file__).resolve().parents[2] / "conf"


def _front_end(name: str) -> torch.nn.Module:
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            cfg = compose(
                config_name="train",
                overrides=["data=features", "data.source.path=unused", "scale=cpu", f"front_end={name}"],
            )
    finally:
        GlobalHydra.instance().clear()
    torch.manual_seed(0)
    return build_front_end(cfg).eval()


@pytest.mark.parametrize("name", ["oracle", "longfly", "spatialfly"])
def test_uint8_semantic_ids_give_the_int64_outputs(name, batch):
    assert batch[schema.SEMANTIC].dtype == torch.uint8  # as the datasets and the closed loop hand them over
    assert int(batch[schema.SEMANTIC].max()) > 0
    wide = {**batch, schema.SEMANTIC: batch[schema.SEMANTIC].long()}
    front_end = _front_end(name)
    with torch.no_grad():
        narrow_out, wide_out = front_end(batch), front_end(wide)
    torch.testing.assert_close(narrow_out.context, wide_out.context, rtol=0, atol=0)
    torch.testing.assert_close(narrow_out.target, wide_out.target, rtol=0, atol=0)
