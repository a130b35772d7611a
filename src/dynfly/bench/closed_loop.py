"""Section 5: closed-loop evaluation throughput, lockstep batching vs one episode at a time (episode-steps/s).

Both runs fly the same policy in the same small generated world through ``ClosedLoopWorld.rollout``; the lockstep
run takes ``lockstep_episodes`` episodes (the world's episodes repeated to reach that count) at
``batch_size=lockstep_episodes``, the single run a few of them at ``batch_size=1``. The policy calls a tiny
Spline-DiT sampler on every batch (so model calls are batched as in a real evaluation) and flies the expert's
waypoints nudged by 1% of its output, so episodes last as long as a competent policy's and the comparison measures
the loop, not the model. Target: lockstep >= 20x per episode-step.
"""

from __future__ import annotations

import time

import torch

from dynfly.bench.report import Row, speedup_row
from dynfly.bench.settings import BenchSettings

SECTION = "5 closed loop"
TARGET = 20.0


class NudgedExpertPolicy:
    """``policy(batch) -> [B, T, 3]``: the expert's waypoints + 0.01 x a tiny Spline-DiT's sample (body frame, m)."""

    def __init__(self, horizon: int, steps: int = 4) -> None:
        from dynfly.heads.spline_dit import SplineDiTHead

        self.head = SplineDiTHead(
            context_dim=8, horizon=horizon, hidden_dim=32, depth=1, heads=2, steps=steps
        ).eval()
        self.calls = 0

    @torch.no_grad()
    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        from dynfly.data import schema
        from dynfly.types import Intent

        self.calls += 1
        target = batch[schema.TARGET].float()
        context = torch.zeros(target.shape[0], 8)
        sample = self.head.generate(Intent(context, target))
        return batch[schema.WAYPOINTS].float() + 0.01 * sample


def _episode_steps_per_s(world, policy, episodes, batch_size: int, s: BenchSettings) -> tuple[float, int]:
    start = time.perf_counter()
    logs = world.rollout(
        policy,
        episodes,
        max_steps=s.rollout_max_steps,
        batch_size=batch_size,
        horizon=s.horizon,
        progress=False,
    )
    seconds = time.perf_counter() - start
    steps = int(sum(log.steps for log in logs))
    return steps / seconds, steps


def run(s: BenchSettings) -> list[Row]:
    from dynfly.bench.world import small_world
    from dynfly.sim.rollout import ClosedLoopWorld

    cities, splits, _ = small_world(s.world_episodes)
    world = ClosedLoopWorld({c.name: c for c in cities})
    pool = [e for eps in splits.values() for e in eps]
    lockstep = [pool[i % len(pool)] for i in range(s.lockstep_episodes)]
    single = pool[: s.single_episodes]
    policy = NudgedExpertPolicy(s.horizon)
    _episode_steps_per_s(world, policy, single[:1], 1, s)  # warm-up (caches, allocator)
    rate_single, steps_single = _episode_steps_per_s(world, policy, single, 1, s)
    rate_lock, steps_lock = _episode_steps_per_s(world, policy, lockstep, s.lockstep_episodes, s)
    return [
        speedup_row(
            SECTION,
            f"lockstep batch {s.lockstep_episodes}",
            rate_lock,
            "one episode at a time",
            rate_single,
            "ep-steps/s",
            TARGET,
            details={
                "lockstep_episode_steps": steps_lock,
                "single_episodes": len(single),
                "single_episode_steps": steps_single,
                "max_steps": s.rollout_max_steps,
                "distinct_episodes": len(pool),
            },
        )
    ]
