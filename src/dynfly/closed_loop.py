"""Closed-loop evaluation of a policy over the evaluation splits of a source's world, shared by train and evaluate."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig
from torch import Tensor

log = logging.getLogger(__name__)

Policy = Callable[[dict[str, Tensor]], Tensor]


def module_policy(module, steps: int | None = None) -> Policy:
    """A rollout policy from a :class:`~dynfly.module.MotionModule`: batch -> waypoints ``[B, T, 3]`` body frame."""
    module.eval()
    device = next(iter(module.parameters()), torch.zeros(())).device

    @torch.inference_mode()
    def policy(batch: dict[str, Tensor]) -> Tensor:
        batch = {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}
        return module.plan(batch, steps=steps).float().cpu()

    return policy


def fly_splits(
    world, source, policy: Policy, eval_cfg: DictConfig, horizon: int, history: int, progress: bool = True
) -> list:
    """The :class:`~dynfly.types.EpisodeLog` of every episode of ``eval_cfg.splits`` (the first
    ``eval_cfg.max_episodes`` of each, where set) flown by ``policy`` in ``world`` with ``eval_cfg``'s flight
    settings, split by split, in order; a split without episodes is skipped with a warning."""
    logs = []
    for split in eval_cfg.splits:
        episodes = source.episodes(split)
        if eval_cfg.max_episodes is not None:
            episodes = episodes[: int(eval_cfg.max_episodes)]
        if not episodes:
            log.warning("split %s has no episodes; skipped", split)
            continue
        logs += world.rollout(
            policy,
            episodes,
            max_steps=int(eval_cfg.max_steps),
            execute=int(eval_cfg.execute),
            stop_distance=float(eval_cfg.stop_distance),
            batch_size=int(eval_cfg.batch_size),
            history=history,
            horizon=horizon,
            split=split,
            progress=progress,
        )
    return logs


def run_closed_loop(
    source,
    policy: Policy | None,
    eval_cfg: DictConfig,
    horizon: int,
    history: int,
    output_dir: str | Path,
    loggers: Sequence = (),
) -> dict:
    """Roll ``policy`` out on every split of ``eval_cfg.splits``; print and return the paper-shaped report.

    ``policy=None`` flies the world's expert policy (the reference path: the tables' Human row).

    Returns ``{}`` when the source has no world (real data needs its own simulator).
    """
    from dynfly.metrics.report import closed_loop_report, print_report

    world = source.world()
    if world is None:
        log.warning("data source %r has no closed-loop world; skipping the closed-loop test", source.name)
        return {}
    logs = fly_splits(
        world, source, world.expert_policy if policy is None else policy, eval_cfg, horizon, history
    )
    report = closed_loop_report(
        logs, eta=float(eval_cfg.ndtw_eta), success_radius=float(eval_cfg.success_radius)
    )
    print_report(report, where=str(Path(output_dir) / "metrics.json"))
    if int(eval_cfg.plot_episodes) > 0 and logs:
        from dynfly.sim.plots import plot_episodes

        pngs = plot_episodes(
            logs, Path(output_dir) / "plots" / "closed_loop.png", n=int(eval_cfg.plot_episodes)
        )
        _log_images(loggers, pngs)
    return report


def _log_images(loggers: Sequence, pngs: Sequence[Path]) -> None:
    """Send the closed-loop plots to every logger that takes images (wandb, TensorBoard)."""
    for logger in loggers:
        name = type(logger).__name__
        if name == "WandbLogger":
            logger.log_image(key="closed_loop/plots", images=[str(p) for p in pngs])
        elif name == "TensorBoardLogger":
            import matplotlib.image as mpimg

            for p in pngs:
                image = mpimg.imread(str(p))[..., :3]
                logger.experiment.add_image(f"closed_loop/{Path(p).stem}", image, dataformats="HWC")
