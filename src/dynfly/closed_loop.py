"""Closed-loop evaluation of a policy over the evaluation splits of a source's world, shared by train and evaluate."""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig
from torch import Tensor

from dynfly.checks import count, positive
from dynfly.errors import ConfigError
from dynfly.types import Policy

log = logging.getLogger(__name__)

#: the values ``eval.device`` takes
DEVICE_CHOICES = "auto, cpu, cuda, cuda:N"


def closed_loop_device(setting: str | None = "auto") -> torch.device:
    """The device of ``eval.device``: ``auto`` (None too) is CUDA when available, else the CPU; ``cpu``, ``cuda``,
    ``cuda:N``. CUDA asked for where there is none (or ``cuda:N`` past the last GPU) is a :class:`ConfigError`."""
    value = "auto" if setting is None else str(setting).strip().lower()
    if value == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if value == "cpu":
        return torch.device("cpu")
    if value != "cuda" and not re.fullmatch(r"cuda:\d+", value):
        raise ConfigError(f"eval.device={setting!r}: unknown; known: {DEVICE_CHOICES}")
    if not torch.cuda.is_available():
        raise ConfigError(
            f"eval.device={setting!r}: CUDA is not available on this machine (torch.cuda.is_available() is "
            "False); use eval.device=auto or eval.device=cpu"
        )
    device = torch.device(value)
    n_gpus = torch.cuda.device_count()
    if device.index is not None and device.index >= n_gpus:
        raise ConfigError(
            f"eval.device={setting!r}: this machine has {n_gpus} CUDA device(s): cuda:0..cuda:{n_gpus - 1}"
        )
    return device


#: ``(setting, least value, may be null)`` of the integer ``eval`` settings
EVAL_COUNTS: tuple[tuple[str, int, bool], ...] = (
    ("max_episodes", 1, True),
    ("batch_size", 1, False),
    ("max_steps", 1, False),
    ("execute", 1, False),
    ("steps", 1, True),
    ("plot_episodes", 0, False),
)
#: the ``eval`` settings that are distances in metres (or, for ``ndtw_eta``, a positive normaliser)
EVAL_DISTANCES: tuple[str, ...] = ("stop_distance", "success_radius", "ndtw_eta")


#: every ``eval`` setting (conf/rollout/default.yaml); another key is a misspelling that would be ignored
EVAL_SETTINGS: tuple[str, ...] = ("splits", *(c[0] for c in EVAL_COUNTS), *EVAL_DISTANCES, "device")


def check_eval_settings(eval_cfg: DictConfig, horizon: int | None = None) -> torch.device:
    """Check every ``eval`` setting before anything is trained or flown (a :class:`ConfigError` names the first bad
    one): no unknown key, known splits, counts, distances, ``execute`` at most the ``horizon`` (it flies that many
    of the plan's waypoints), the device; returns the device of ``eval.device``."""
    from dynfly.data.source import check_splits

    unknown_keys = sorted(set(eval_cfg) - set(EVAL_SETTINGS))
    if unknown_keys:
        raise ConfigError(f"eval: unknown setting(s) {unknown_keys}; known: {', '.join(EVAL_SETTINGS)}")
    splits = eval_cfg.get("splits")
    if isinstance(splits, str) or not isinstance(splits, Sequence) or not splits:
        raise ConfigError(f"eval.splits={splits!r}: expected a non-empty list of splits, e.g. [test_seen]")
    check_splits("eval.splits", splits)
    for name, least, optional in EVAL_COUNTS:
        count(f"eval.{name}", eval_cfg.get(name), least, optional)
    for name in EVAL_DISTANCES:
        positive(f"eval.{name}", eval_cfg.get(name))
    if horizon is not None and eval_cfg.execute > horizon:
        raise ConfigError(
            f"eval.execute={eval_cfg.execute}: at most horizon={horizon}, the waypoints of one plan (it flies that "
            "many before planning again)"
        )
    return closed_loop_device(eval_cfg.get("device"))


def cuda_graph_unused(module, device: torch.device) -> str | None:
    """The warning for a head asked to replay its sampler as a CUDA graph while the closed loop runs off CUDA."""
    if not getattr(getattr(module, "head", None), "cuda_graph", False) or device.type == "cuda":
        return None
    return (
        f"inference.cuda_graph=true has no effect: the closed loop runs on the {device.type} "
        "(eval.device=cuda or auto on a CUDA machine uses it); the sampler runs without a CUDA graph"
    )


def steps_unused(module, steps: int | None) -> str | None:
    """The warning for ``eval.steps`` given to a head without a sampler (a regression head plans in one pass)."""
    head = getattr(module, "head", None)
    if steps is None or getattr(head, "steps", None) is not None:
        return None
    return (
        f"eval.steps={steps} has no effect: the {type(head).__name__} has no sampler (it plans in one pass)"
    )


def closed_loop_policy(module, eval_cfg: DictConfig, device: torch.device) -> tuple[Policy, list[str]]:
    """:func:`module_policy` on ``device`` with ``eval_cfg.steps``, and the warnings logged on the way (a CUDA-graph
    request that cannot apply on ``device``, sampler steps for a head without a sampler)."""
    found = [cuda_graph_unused(module, device), steps_unused(module, eval_cfg.get("steps"))]
    warnings = [w for w in found if w]
    for warning in warnings:
        log.warning(warning)
    return module_policy(module, eval_cfg.get("steps"), device), warnings


def success_summary(report: dict) -> str:
    """``"SR test_seen 45.0, unseen_map 62.5, ..."``: the Full-group success rate of each split of ``report``."""
    rates = [f"{split} {groups['full']['SR']:.1f}" for split, groups in report.items() if "full" in groups]
    return "SR " + ", ".join(rates)


def module_policy(module, steps: int | None = None, device: torch.device | str | None = None) -> Policy:
    """A rollout policy from a :class:`~dynfly.module.MotionModule`: batch -> waypoints ``[B, T, 3]`` body frame.

    ``device``: where the module runs (moved there); None keeps it where it is."""
    module.eval()
    if device is not None:
        device = torch.device(device)
        module.to(device)
    else:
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
    from dynfly.cli_errors import in_multirun
    from dynfly.metrics.report import closed_loop_report, print_report

    world = source.world()
    if world is None:
        log.warning(
            "data source %r has no closed-loop world: no closed-loop test (the open-loop test of eval.splits runs "
            "instead)",
            source.name,
        )
        return {}
    logs = fly_splits(
        world, source, world.expert_policy if policy is None else policy, eval_cfg, horizon, history
    )
    report = closed_loop_report(
        logs, eta=float(eval_cfg.ndtw_eta), success_radius=float(eval_cfg.success_radius)
    )
    where = str(Path(output_dir) / "metrics.json")
    if in_multirun():  # one line per job: the sweep prints its own tables at the end
        log.info("closed loop: %s (every metric in %s)", success_summary(report), where)
    else:
        print_report(report, where=where)
    if int(eval_cfg.plot_episodes) > 0 and logs:
        from dynfly.sim.plots import plot_episodes

        pngs = plot_episodes(
            logs,
            Path(output_dir) / "plots" / "closed_loop.png",
            n=int(eval_cfg.plot_episodes),
            success_radius=float(eval_cfg.success_radius),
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
