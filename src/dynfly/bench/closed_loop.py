"""Section 5: closed-loop evaluation throughput, lockstep batching vs one episode at a time (episode-steps/s).

Both runs fly the same policy in the same small generated world through ``ClosedLoopWorld.rollout``; the lockstep
run takes ``lockstep_episodes`` episodes (the world's episodes repeated to reach that count) at
``batch_size=lockstep_episodes``, the single run a few of them at ``batch_size=1``. The policy runs the model that
``make train`` evaluates (``+experiment=base_dyn`` at ``scale=cpu``: LongFly-style front-end + Spline-DiT, 10 Euler
steps; the tiny ``debug=fast`` sizes under ``--smoke``) on every batch, as a real evaluation does, and flies the
expert's waypoints nudged by 1% of its output, so every episode lasts as long as a competent policy's whatever the
(untrained) weights. A second row flies the expert policy alone, which measures the loop itself (rendering,
observation assembly, flight, bookkeeping) without the model; where the CPU multiplies bf16 natively, a third
flies the model with bf16 inference weights (``inference.dtype=bfloat16``; informative, no target). Rates
are medians over repeated rollouts after a warm-up one (the loop alone :data:`LOOP_REPEATS_FACTOR` times as
many), the two sides' rollouts interleaved. Target: lockstep >= 20x per episode-step. Beside each model row, the
model's policy call alone at the lockstep batch against one episode's (observations recorded from the same world,
calls interleaved): the model's own speedup from batching. A row with the model lies between that and the loop's
ratio, weighted by their shares of a step, so it can pass 20x only if the model itself batches about that well.
"""

from __future__ import annotations

import torch

from dynfly.bench.report import Row, speedup_row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure_interleaved

SECTION = "5 closed loop"
TARGET = 20.0
#: the loop alone takes a tenth of a second per pair of rollouts: it gets this many times the samples of the other
#: sections (a steadier median; one slow single-episode sample moved its ratio by a fifth on a shared machine)
LOOP_REPEATS_FACTOR = 3
#: batch-1 policy calls per sample of the model-alone row, back to back
SINGLE_CALLS = 8


class NudgedExpertPolicy:
    """``policy(batch) -> [B, T, 3]``: the expert's waypoints + 0.01 x the model's plan (body frame, m)."""

    def __init__(self, smoke: bool, inference_dtype: str = "float32") -> None:
        from dynfly.bench.config import compose_train
        from dynfly.build import build_module

        overrides = ["+experiment=base_dyn", f"inference.dtype={inference_dtype}"]
        self.module = build_module(compose_train(overrides + (["debug=fast"] if smoke else []))).eval()
        self.calls = 0

    @torch.inference_mode()
    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        from dynfly.data import schema

        self.calls += 1
        return batch[schema.WAYPOINTS].float() + 0.01 * self.module.plan(batch).float()


def _rollout_fn(world, policy, episodes, batch_size: int, s: BenchSettings, steps: dict[str, int], key: str):
    """A call that flies ``episodes`` ``batch_size`` at a time and records their episode-steps in ``steps[key]``."""

    def fly() -> None:
        logs = world.rollout(
            policy,
            episodes,
            max_steps=s.rollout_max_steps,
            batch_size=batch_size,
            horizon=s.horizon,
            progress=False,
        )
        steps[key] = int(sum(log.steps for log in logs))

    return fly


class _Recorder:
    """A policy that records the observation batch of its ``at``-th call (a copy) and flies ``policy``."""

    def __init__(self, policy, at: int) -> None:
        self.policy, self.at, self.calls, self.batch = policy, at, 0, None

    def __call__(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        self.calls += 1
        if self.calls == self.at:
            self.batch = {k: v.clone() for k, v in batch.items()}
        return self.policy(batch)


def _model_alone_row(world, policy, episodes, s: BenchSettings, label: str, repeats: int) -> Row:
    """The policy call alone at ``len(episodes)`` observations against one (``policy`` at batch 1): per-episode
    calls per second and their ratio, the lockstep ratio the model would give were the loop free."""
    from dynfly.sim.policies import ExpertPolicy

    recorder = _Recorder(ExpertPolicy(), at=min(3, s.rollout_max_steps))  # a step with history, not the first
    world.rollout(recorder, episodes, max_steps=s.rollout_max_steps, batch_size=len(episodes), progress=False)
    if recorder.batch is None:
        raise RuntimeError("closed-loop bench: the rollout ended before an observation batch was recorded")
    many = recorder.batch
    one = {k: v[:1].clone() for k, v in many.items()}

    def ones() -> None:
        """Back to back, as the one-at-a-time loop calls it (a lone call right after a large one runs cold)."""
        for _ in range(SINGLE_CALLS):
            policy(one)

    t_ones, t_many = measure_interleaved([ones, lambda: policy(many)], repeats=repeats, warmup=2)
    rows, t_one = next(iter(many.values())).shape[0], t_ones.seconds / SINGLE_CALLS
    return speedup_row(
        SECTION,
        f"the policy call alone, batch {rows} vs 1, {label}",
        rows / t_many.seconds,
        "batch 1",
        1.0 / t_one,
        "ep-steps/s",
        None,
        details={"call_ms_batch_1": t_one * 1e3, f"call_ms_batch_{rows}": t_many.seconds * 1e3},
    )


def run(s: BenchSettings) -> list[Row]:
    from dynfly.bench.floors import cpu_bf16_native
    from dynfly.bench.world import small_world
    from dynfly.sim.rollout import ClosedLoopWorld

    cities, splits = small_world(s.world_episodes)
    world = ClosedLoopWorld({c.name: c for c in cities})
    pool = [e for eps in splits.values() for e in eps]
    lockstep = [pool[i % len(pool)] for i in range(s.lockstep_episodes)]
    single = pool[: s.single_episodes]
    from dynfly.sim.policies import ExpertPolicy

    policies = {  # label: (policy, repeats, target)
        "the loop (expert policy)": (ExpertPolicy(), s.repeats * LOOP_REPEATS_FACTOR, TARGET),
        "with the base_dyn model": (NudgedExpertPolicy(s.smoke), s.repeats, TARGET),
    }
    if cpu_bf16_native():  # informative: what bf16 inference weights change for an evaluation
        policies["with the base_dyn model, bf16 weights"] = (
            NudgedExpertPolicy(s.smoke, "bfloat16"),
            s.repeats,
            None,
        )
    rows = []
    for label, (policy, repeats, target) in policies.items():
        steps: dict[str, int] = {}
        # interleaved, one rollout each per sample: a change in the machine's load falls on both sides alike
        t_single, t_lock = measure_interleaved(
            [
                _rollout_fn(world, policy, single, 1, s, steps, "single"),
                _rollout_fn(world, policy, lockstep, s.lockstep_episodes, s, steps, "lockstep"),
            ],
            repeats=repeats,
        )
        rate_single, steps_single = steps["single"] / t_single.seconds, steps["single"]
        rate_lock, steps_lock = steps["lockstep"] / t_lock.seconds, steps["lockstep"]
        rows.append(
            speedup_row(
                SECTION,
                f"lockstep batch {s.lockstep_episodes}, {label}",
                rate_lock,
                "one episode at a time",
                rate_single,
                "ep-steps/s",
                target,
                details={
                    "lockstep_episode_steps": steps_lock,
                    "single_episodes": len(single),
                    "single_episode_steps": steps_single,
                    "max_steps": s.rollout_max_steps,
                    "distinct_episodes": len(pool),
                    "repeats": repeats,
                },
            )
        )
        if isinstance(policy, NudgedExpertPolicy):
            rows.append(_model_alone_row(world, policy, lockstep, s, label, repeats))
    return rows
