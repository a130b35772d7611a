"""Every conf/head option composes with the top-level keys it reads and instantiates with the loss config."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from dynfly.heads import BSplineHead, FixedHead, MLPHead, RandomHead, SplineDiTHead, TrajectoryHead
from dynfly.motion.losses import DynamicAwareLoss
from helpers import CONF_DIR

EXPECTED = {
    "mlp": MLPHead,
    "bspline": BSplineHead,
    "spline_dit": SplineDiTHead,
    "fixed": FixedHead,
    "random": RandomHead,
}
TOP_LEVEL = [
    "+horizon=6",
    "+seed=0",
    "+front_end.context_dim=24",
    "+size.hidden_dim=32",
    "+size.depth=1",
    "+size.heads=4",
]


@pytest.mark.parametrize("option", list(EXPECTED))
def test_head_option_instantiates(option: str) -> None:
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        cfg = compose(config_name=None, overrides=[f"+head={option}", "+loss=weak_dyn", *TOP_LEVEL])
    GlobalHydra.instance().clear()
    assert "dyn_loss" not in cfg.head
    head = instantiate(cfg.head, dyn_loss=instantiate(cfg.loss))
    assert isinstance(head, EXPECTED[option]) and isinstance(head, TrajectoryHead)
    assert head.horizon == 6 and head.context_dim == 24
    assert isinstance(head.dyn_loss, DynamicAwareLoss) and head.dyn_loss.vel == 0.1  # passed through as is
    if isinstance(head, SplineDiTHead):
        assert (head.net.hidden_dim, head.net.depth, head.steps, head.solver) == (32, 1, 10, "euler")
        assert head.degree == 3 and head.n_ctrl == 8 and head.net.conditioning == "add"


def test_class_defaults_are_the_papers() -> None:
    head = SplineDiTHead(context_dim=256, horizon=7)
    net = head.net
    assert (net.hidden_dim, net.depth, net.n_ctrl, head.degree, head.steps, head.solver) == (
        512,
        6,
        8,
        3,
        10,
        "euler",
    )
    block = net.blocks[0]
    assert block.heads == 8 and block.qkv.out_features == 3 * 512 and block.fc1.out_features == 4 * 512
    assert head.dyn_loss == DynamicAwareLoss(
        fm=1.0, pos=1.0, vel=0.2, acc=0.05, head=0.05, tar=0.1, alpha=0.1
    )
    encoder_params = sum(p.numel() for p in net.blocks.parameters())
    assert 18.5e6 < encoder_params < 19.5e6  # ~19 M for 6 blocks at d = 512 (12 d^2 + biases per block)
