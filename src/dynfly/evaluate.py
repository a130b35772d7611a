"""``python -m dynfly.evaluate ckpt_path=PATH [eval.*=...] [inference.*=...]``: the closed-loop test of any dynfly
checkpoint.

The front-end, head and data source are rebuilt from the resolved config stored inside the checkpoint
(``data=...`` on the command line replaces the stored data config; ``inference.dtype`` / ``cuda_graph`` /
``torch_compile`` set the head's sampler fast paths for this evaluation). Results go to ``metrics.json`` in the run
dir, with the inference settings applied.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)
warnings.filterwarnings("ignore", message=".*LeafSpec.*", category=FutureWarning)


def load_run_config(ckpt_path: str | Path) -> tuple[DictConfig, dict]:
    """The stored run config and the raw checkpoint of ``ckpt_path`` (clear errors for non-dynfly files)."""
    from dynfly.front_ends.checkpoint import read_run_checkpoint

    config, checkpoint = read_run_checkpoint(ckpt_path)
    return OmegaConf.create(config), checkpoint


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    import lightning.pytorch as pl

    from dynfly.build import build_datamodule, build_module
    from dynfly.closed_loop import module_policy, run_closed_loop
    from dynfly.heads.inference import apply_inference_settings
    from dynfly.run_info import git_revision, write_metrics
    from dynfly.train import output_dir

    run_cfg, checkpoint = load_run_config(cfg.ckpt_path)
    if cfg.get("data") is not None:
        run_cfg.data = cfg.data
    module = build_module(run_cfg)
    module.load_state_dict(checkpoint["state_dict"])
    inference = apply_inference_settings(module.head, cfg.get("inference"))
    if inference:
        log.info("inference settings for this evaluation: %s", inference)
    datamodule = build_datamodule(run_cfg)
    out = output_dir(cfg)
    pl.seed_everything(int(cfg.seed), workers=True)
    policy = None if cfg.policy == "expert" else module_policy(module, cfg.eval.get("steps"))
    closed = run_closed_loop(
        datamodule.source, policy, cfg.eval, int(run_cfg.horizon), int(datamodule.history), out
    )
    metrics = {
        "status": "ok",
        "task_name": cfg.task_name,
        "seed": int(cfg.seed),
        "ckpt_path": str(cfg.ckpt_path),
        "global_step": int(checkpoint.get("global_step", 0)),
        "options": OmegaConf.to_container(run_cfg.options) if run_cfg.get("options") else {},
        "inference": inference,
        "git_revision": git_revision(),
        "closed_loop": closed,
    }
    write_metrics(out / "metrics.json", **metrics)
    log.info("metrics written to %s", out / "metrics.json")
    return metrics


@hydra.main(version_base="1.3", config_path="conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    from dynfly.train import route_lightning_logs_through_hydra

    route_lightning_logs_through_hydra()
    evaluate(cfg)


if __name__ == "__main__":
    main()
