"""Every conf/front_end option and the SpatialFly experiments compose and build."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from dynfly.build import build_front_end
from dynfly.front_ends.longfly import LongFlyFrontEnd
from dynfly.front_ends.oracle import OracleFrontEnd
from dynfly.front_ends.precomputed import PrecomputedFrontEnd
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd

CONF = Path(__file__).resolve().parents[2] / "conf"
BASE = ["data=features", "data.source.path=unused", "scale=cpu"]


def _compose(overrides):
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            return compose(config_name="train", overrides=[*BASE, *overrides])
    finally:
        GlobalHydra.instance().clear()


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("oracle", OracleFrontEnd),
        ("longfly", LongFlyFrontEnd),
        ("spatialfly", SpatialFlyFrontEnd),
        ("precomputed", PrecomputedFrontEnd),
    ],
)
def test_front_end_options_build(name, cls):
    cfg = _compose([f"front_end={name}"])
    fe = build_front_end(cfg)
    assert type(fe) is cls and fe.context_dim == cfg.size.context_dim
    assert fe.detach_target is True and cfg.front_end.detach_target is True


def test_spatialfly_experiments_differ_only_in_the_motion_layer():
    base, dyn = _compose(["+experiment=spatialfly"]), _compose(["+experiment=spatialfly_dyn"])
    assert base.task_name == "spatialfly" and dyn.task_name == "spatialfly_dyn"
    assert base.front_end == dyn.front_end and base.front_end._target_.endswith("SpatialFlyFrontEnd")
    assert base.optim == dyn.optim and base.trainer == dyn.trainer and base.data == dyn.data
    assert base.head._target_.endswith("MLPHead") and dyn.head._target_.endswith("SplineDiTHead")
    assert base.loss.vel == 0.0 and dyn.loss.vel > 0.0
