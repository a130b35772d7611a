"""The ``eval`` settings reach what they set: the flight (execute, stop distance, step limit), the metrics (success
radius, NDTW's eta) and the sampler (``eval.steps``)."""

from __future__ import annotations

import json

import torch
from omegaconf import OmegaConf
from test_closed_loop_summary import EVAL as DEFAULT_EVAL

from dynfly.closed_loop import module_policy, run_closed_loop
from dynfly.metrics.report import closed_loop_report

#: the summary tests' settings with every flight and metric setting moved off its default
EVAL = {
    **DEFAULT_EVAL,
    "max_steps": 30,
    "execute": 3,
    "stop_distance": 12.0,
    "success_radius": 5.0,
    "ndtw_eta": 20.0,
}


def _same(a: dict, b: dict) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # NaN cells compare equal


def test_the_flight_and_metric_settings_reach_the_closed_loop(tiny_source, tmp_path):
    report = run_closed_loop(tiny_source, None, OmegaConf.create(EVAL), 7, 4, tmp_path)
    world = tiny_source.world()
    logs = []
    for split in EVAL["splits"]:
        episodes = tiny_source.episodes(split)[:2]
        logs += world.rollout(
            world.expert_policy,
            episodes,
            max_steps=30,
            execute=3,
            stop_distance=12.0,
            history=4,
            horizon=7,
            split=split,
            progress=False,
        )
    assert _same(report, closed_loop_report(logs, eta=20.0, success_radius=5.0))
    assert not _same(
        report, closed_loop_report(logs, eta=3.0, success_radius=20.0)
    )  # the settings matter here
    # every plan is logged whole (7 waypoints per step); 3 of them are flown, ~1 m apart, before the next plan
    for log in logs:
        assert len(log.commanded) == 7 * log.steps
        assert len(log.flown) <= 3 * log.steps + 2


def test_eval_steps_reach_the_sampler(tmp_path):
    from dynfly.build import build_datamodule, build_module
    from helpers import composed

    with composed(["debug=fast", "head=spline_dit"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
        batch = next(iter(build_datamodule(cfg).val_dataloader()))
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in module.head.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=gen))

    def planned(steps: int | None) -> torch.Tensor:
        torch.manual_seed(1)
        return module_policy(module, steps=steps)(batch)

    torch.manual_seed(1)
    with torch.no_grad():
        expected = module.head.generate(module.front_end(batch), steps=2)
    torch.testing.assert_close(planned(2), expected)
    assert not torch.allclose(planned(2), planned(10), atol=1e-4)
