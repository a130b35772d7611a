"""``python -m dynfly.evaluate ckpt_path=PATH [eval.*=...] [inference.*=...]``: the closed-loop test of any dynfly
checkpoint.

The front-end, head and data source are rebuilt from the resolved config stored inside the checkpoint
(``+data=NAME`` on the command line, e.g. ``+data=embedded data.source.seed=1`` for another embedded world, replaces
the stored data config; ``inference.dtype`` / ``cuda_graph`` / ``torch_compile`` set the head's sampler fast paths
for this evaluation). Results go to ``metrics.json`` in the run dir, with the inference settings applied, the
effective ``eval`` settings and the device the closed loop ran on.

``eval.*`` defaults to ``conf/rollout/default.yaml``'s (e.g. ``eval.max_steps=200``), not to the settings the checkpoint's
training run flew its own closed-loop test with; each setting that differs from that run's is logged, so the two
runs' numbers can be told apart. ``eval.device`` (``auto``: CUDA when available, else the CPU; ``cpu``, ``cuda``,
``cuda:N``) is where the policy runs.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from dynfly.errors import ConfigError

log = logging.getLogger(__name__)
warnings.filterwarnings("ignore", message=".*LeafSpec.*", category=FutureWarning)


def load_run_config(ckpt_path: str | Path) -> tuple[DictConfig, dict]:
    """The stored run config and the raw checkpoint of ``ckpt_path`` (clear errors for non-dynfly files)."""
    from dynfly.front_ends.checkpoint import read_run_checkpoint

    config, checkpoint = read_run_checkpoint(ckpt_path)
    return OmegaConf.create(config), checkpoint


def _plain(node: Any) -> dict:
    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else dict(node or {})


def eval_differences(run_eval: Any, this_eval: Any) -> list[str]:
    """One line per ``eval`` setting of this evaluation that differs from the checkpoint's training run's (settings
    the run's config does not have, e.g. added since, are left out)."""
    from dynfly.aggregate.overrides import value_string

    run, this = _plain(run_eval), _plain(this_eval)
    return [
        f"the training run's closed loop used eval.{key}={value_string(run[key])}; this evaluation uses "
        f"{value_string(value)}"
        for key, value in this.items()
        if key in run and run[key] != value
    ]


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    import lightning.pytorch as pl

    from dynfly.build import build_datamodule, build_module
    from dynfly.checks import choice, count
    from dynfly.closed_loop import check_eval_settings, closed_loop_policy, run_closed_loop
    from dynfly.heads.inference import apply_inference_settings
    from dynfly.open_loop_test import open_loop_test_without_world
    from dynfly.run_info import git_revision, write_metrics
    from dynfly.train import POLICIES, output_dir

    if OmegaConf.is_missing(cfg, "ckpt_path") or cfg.get("ckpt_path") in (None, ""):
        raise ConfigError(
            "ckpt_path is required: the checkpoint to evaluate, e.g. "
            "`python -m dynfly.evaluate ckpt_path=logs/<task>/runs/<time>/checkpoints/last.ckpt`"
        )
    choice("policy", cfg.policy, POLICIES)
    count("seed", cfg.seed, 0)
    run_cfg, checkpoint = load_run_config(cfg.ckpt_path)
    device = check_eval_settings(cfg.eval, int(run_cfg.horizon))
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
    for line in eval_differences(run_cfg.get("eval"), cfg.eval):
        log.info(line)
    policy, eval_warnings = None, []
    if cfg.policy != "expert":
        policy, eval_warnings = closed_loop_policy(module, cfg.eval, device)
    closed = run_closed_loop(
        datamodule.source, policy, cfg.eval, int(run_cfg.horizon), int(datamodule.history), out
    )
    open_test = {} if closed else open_loop_test_without_world(policy, datamodule, cfg.eval)
    metrics = {
        "status": "ok",
        "task_name": cfg.task_name,
        "seed": int(cfg.seed),
        "ckpt_path": str(cfg.ckpt_path),
        "global_step": int(checkpoint.get("global_step", 0)),
        "options": OmegaConf.to_container(run_cfg.options) if run_cfg.get("options") else {},
        "inference": inference,
        "eval": OmegaConf.to_container(cfg.eval, resolve=True),
        "git_revision": git_revision(),
        "closed_loop": closed,
    }
    if cfg.policy != "expert":
        metrics["closed_loop_device"] = str(device)
    if open_test:
        metrics["open_loop_test"] = open_test
    if eval_warnings:
        metrics["warnings"] = eval_warnings
    write_metrics(out / "metrics.json", **metrics)
    log.info("metrics written to %s", out / "metrics.json")
    return metrics


@hydra.main(version_base="1.3", config_path="conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    from dynfly.cli_errors import reported_errors
    from dynfly.train import route_lightning_logs_through_hydra

    with reported_errors("dynfly.evaluate"):
        route_lightning_logs_through_hydra()
        evaluate(cfg)


if __name__ == "__main__":
    main()
