"""Builds a small dynfly checkpoint from the real config tree (compose -> build_module -> saved dict)."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from dynfly.build import build_front_end, build_head, check_config, resolved_config
from dynfly.module import MotionModule

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SMALL = ["size.hidden_dim=32", "size.depth=1", "size.heads=2", "size.context_dim=16"]


def compose_config(overrides: list[str]):
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
            return compose(config_name="train", overrides=overrides)
    finally:
        GlobalHydra.instance().clear()


def make_checkpoint(path: Path, overrides: list[str], seed: int = 0) -> tuple[Path, object]:
    """Save ``{"state_dict", "dynfly_config"}`` of a freshly built module (weights perturbed off their zero init)."""
    torch.manual_seed(seed)
    cfg = compose_config([*SMALL, *overrides])
    check_config(cfg)
    module = MotionModule(build_front_end(cfg), build_head(cfg), config=resolved_config(cfg))
    with torch.no_grad():
        for p in module.parameters():
            p.add_(0.05 * torch.randn_like(p))
    torch.save({"state_dict": module.state_dict(), "dynfly_config": resolved_config(cfg)}, path)
    return path, module
