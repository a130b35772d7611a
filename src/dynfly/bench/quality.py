"""``--quality``: sampler steps vs quality, so a real-time setting can be chosen with evidence.

For one model (``--ckpt PATH``, rebuilt from the config stored in the checkpoint; without it a tiny model of the
default config is trained for ``quality_train_seconds`` first, and the rows say so) and every solver x steps:
open-loop ADE on the val split (fixed noise), closed-loop SR / OSR / NE on the closed-loop test's episodes (by
default the three test splits at the config's ``eval.max_steps``, as ``train`` and ``evaluate`` fly them: SR over
their 120 embedded episodes, and per split in the details), and the batch-1 latency of ``plan``. Heads without a
sampler (no ``solver`` attribute) get one row.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import torch
from omegaconf import OmegaConf

from dynfly.bench.report import Row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure

SECTION = "quality"


def load_checkpoint(path: str):
    """``(module, cfg)`` rebuilt from a dynfly checkpoint's stored config and weights."""
    from dynfly.build import build_module
    from dynfly.evaluate import load_run_config

    cfg, ckpt = load_run_config(path)
    module = build_module(cfg)
    module.load_state_dict(ckpt["state_dict"])
    return module, cfg


def train_tiny(s: BenchSettings):
    """``(module, cfg, steps)``: the default config (smoke sizes in ``--smoke``) trained for
    ``quality_train_seconds``, and the optimizer steps that took."""
    from dynfly.bench.config import compose_train
    from dynfly.bench.training import PlainSteps
    from dynfly.build import build_datamodule, build_module

    cfg = compose_train(["trainer=cpu", *s.train_overrides])
    torch.manual_seed(0)
    module = build_module(cfg).train()
    datamodule = build_datamodule(cfg)
    datamodule.setup("fit")
    plain = PlainSteps.of_config(module, cfg.trainer)
    deadline = time.perf_counter() + s.quality_train_seconds
    steps = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while time.perf_counter() < deadline:
            for batch in datamodule.train_dataloader():
                plain.step(batch, steps)
                steps += 1
                if time.perf_counter() >= deadline:
                    break
    return module, cfg, steps


def run(s: BenchSettings) -> list[Row]:
    from dynfly.build import build_datamodule
    from dynfly.closed_loop import fly_splits, module_policy
    from dynfly.data import schema
    from dynfly.metrics.navigation import navigation_values
    from dynfly.metrics.open_loop import OpenLoopError

    if s.ckpt:
        module, cfg = load_checkpoint(s.ckpt)
        origin = f"checkpoint {s.ckpt}"
    else:
        module, cfg, steps = train_tiny(s)
        origin = f"no --ckpt: a tiny model trained {s.quality_train_seconds:g} s ({steps} steps)"
    module.eval()
    datamodule = build_datamodule(cfg)
    dataset = datamodule.dataset("val")
    first = torch.utils.data.Subset(dataset, range(min(s.quality_val_samples, len(dataset))))
    val = list(torch.utils.data.DataLoader(first, batch_size=64))
    source = datamodule.source
    world = source.world()
    max_steps = int(cfg.eval.max_steps) if s.quality_max_steps is None else s.quality_max_steps
    # the closed-loop test as train / evaluate fly it, on the bench's splits, episodes and step limit
    test = OmegaConf.merge(
        cfg.eval,
        {"splits": list(s.quality_splits), "max_episodes": s.quality_episodes, "max_steps": max_steps},
    )
    head = module.head
    solvers = s.quality_solvers if hasattr(head, "solver") else (None,)
    steps_list = s.quality_steps if hasattr(head, "solver") else (None,)
    original = getattr(head, "solver", None)
    rows = []
    for solver in solvers:
        if solver is not None:
            head.solver = solver
        for steps in steps_list:
            metric = OpenLoopError()
            torch.manual_seed(0)
            with torch.no_grad():
                for batch in val:
                    metric.update(module.plan(batch, steps=steps), batch[schema.WAYPOINTS])
            ade = float(metric.compute()["ADE"])
            one = {k: v[:1] for k, v in val[0].items()}
            with torch.no_grad():
                latency = measure(
                    lambda one=one, steps=steps: module.plan(one, steps=steps), repeats=s.repeats
                ).seconds
            details = {
                "ADE_m": ade,
                "val_samples": len(first),
                "batch1_latency_ms": latency * 1e3,
                "origin": origin,
            }
            note = f"batch-1 {latency * 1e3:.2f} ms"
            if world is not None:
                torch.manual_seed(0)
                logs = fly_splits(
                    world,
                    source,
                    module_policy(module, steps),
                    test,
                    int(cfg.horizon),
                    int(datamodule.history),
                    progress=False,
                )
                nav = {
                    split: navigation_values(
                        [log for log in logs if log.split == split],
                        float(test.ndtw_eta),
                        float(test.success_radius),
                    )
                    for split in dict.fromkeys(log.split for log in logs)
                }
                every = {k: np.concatenate([v[k] for v in nav.values()]) for k in ("SR", "OSR", "NE")}
                episodes = int(every["SR"].size)
                details.update(
                    {
                        "SR": float(every["SR"].mean()),
                        "OSR": float(every["OSR"].mean()),
                        "NE_m": float(every["NE"].mean()),
                        "SR_by_split": {split: float(v["SR"].mean()) for split, v in nav.items()},
                        "episodes": episodes,
                        "max_steps": max_steps,
                    }
                )
                note += f", SR {details['SR']:.1f}%, OSR {details['OSR']:.1f}% ({episodes} episodes)"
            label = "head default" if solver is None else f"{solver} {steps} steps"
            rows.append(Row(SECTION, label, ade, "m ADE", note=note, details=details))
    if original is not None:
        head.solver = original
    rows[0].note = f"{rows[0].note}; model: {origin}"
    return rows
