"""``--quality``: sampler steps vs quality, so a real-time setting can be chosen with evidence.

For one model (``--ckpt PATH``, rebuilt from the config stored in the checkpoint; without it a tiny model of the
default config is trained for ``quality_train_seconds`` first, and the rows say so) and every solver x steps:
open-loop ADE on the val split (fixed noise), closed-loop SR / OSR on ``test_seen`` episodes, and the batch-1
latency of ``plan``. Heads without a sampler (no ``solver`` attribute) get one row.
"""

from __future__ import annotations

import time
import warnings

import torch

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
    from dynfly.bench.training import _first_optimizer
    from dynfly.build import build_datamodule, build_module

    cfg = compose_train(["trainer=cpu", *s.train_overrides])
    torch.manual_seed(0)
    module = build_module(cfg).train()
    datamodule = build_datamodule(cfg)
    datamodule.setup("fit")
    optimizer = _first_optimizer(module.configure_optimizers())
    deadline = time.perf_counter() + s.quality_train_seconds
    steps = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while time.perf_counter() < deadline:
            for batch in datamodule.train_dataloader():
                loss = module.training_step(batch, steps)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                steps += 1
                if time.perf_counter() >= deadline:
                    break
    return module, cfg, steps


def run(s: BenchSettings) -> list[Row]:
    from dynfly.build import build_datamodule
    from dynfly.closed_loop import module_policy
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
    val = []
    for batch in torch.utils.data.DataLoader(datamodule.dataset("val"), batch_size=64):
        val.append(batch)
        if sum(b[schema.TARGET].shape[0] for b in val) >= s.quality_val_samples:
            break
    source = datamodule.source
    world = source.world()
    episodes = source.episodes("test_seen")[: s.quality_episodes] if world is not None else []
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
            details = {"ADE_m": ade, "batch1_latency_ms": latency * 1e3, "origin": origin}
            note = f"batch-1 {latency * 1e3:.2f} ms"
            if episodes:
                torch.manual_seed(0)
                logs = world.rollout(
                    module_policy(module, steps),
                    episodes,
                    max_steps=s.quality_max_steps,
                    execute=int(cfg.eval.execute),
                    stop_distance=float(cfg.eval.stop_distance),
                    batch_size=len(episodes),
                    history=int(datamodule.history),
                    horizon=int(cfg.horizon),
                    split="test_seen",
                    progress=False,
                )
                nav = navigation_values(logs, float(cfg.eval.ndtw_eta), float(cfg.eval.success_radius))
                details.update(
                    {
                        "SR": float(nav["SR"].mean()),
                        "OSR": float(nav["OSR"].mean()),
                        "NE_m": float(nav["NE"].mean()),
                        "episodes": len(logs),
                        "max_steps": s.quality_max_steps,
                    }
                )
                note += f", SR {details['SR']:.1f}%, OSR {details['OSR']:.1f}% ({len(logs)} episodes)"
            label = "head default" if solver is None else f"{solver} {steps} steps"
            rows.append(Row(SECTION, label, ade, "m ADE", note=note, details=details))
    if original is not None:
        head.solver = original
    rows[0].note = f"{rows[0].note}; model: {origin}"
    return rows
