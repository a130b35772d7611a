"""The sections' arithmetic with the timings faked: each row's figure and peer figure from the counts and the
median seconds the section measured, at the batch sizes and shapes its name says (no real time is asserted)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from dynfly.bench.floors import GemmFloor
from dynfly.bench.report import skipped
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import Timing


def timing(seconds: float, best: float | None = None) -> Timing:
    """A :class:`Timing` with median ``seconds`` and fastest ``best`` (default: half of it)."""
    best = seconds / 2 if best is None else best
    return Timing(seconds, best, (best, seconds, 2 * seconds), 1)


def test_fitting_rates_are_each_sides_trajectories_over_its_seconds(monkeypatch) -> None:
    """40 trajectories in 0.5 s against 8 scipy fits in 0.25 s: 80 vs 32 traj/s, 1.25 s extrapolated."""
    pytest.importorskip("scipy")
    from dynfly.bench import fitting

    timings = iter([timing(0.5), timing(0.25)])
    monkeypatch.setattr(fitting, "measure", lambda fn, **kw: next(timings))
    (row,) = fitting.run(BenchSettings.smoke_run(fit_trajectories=40, fit_scipy_subset=8))
    assert (row.value, row.peer_value, row.ratio) == pytest.approx((80.0, 32.0, 2.5))
    assert row.details["ours_ms_whole_split"] == pytest.approx(500.0)
    assert row.details["scipy_s_whole_split_extrapolated"] == pytest.approx(1.25)
    assert row.details["scipy_subset"] == 8 and row.details["max_abs_diff_vs_scipy_m"] < 1e-4


def test_dtw_rates_are_pairs_over_the_median_seconds(monkeypatch) -> None:
    """Every timing 0.5 s: 50 short pairs give 100 pairs/s, each peer its own pair count / 0.5 s (the bulk
    path m (m - 1) / 2 pairs among m = 10 series), 2 long pairs 4 pairs/s."""
    pytest.importorskip("fastdtw")
    pytest.importorskip("dtaidistance")
    from dynfly.bench import dtw_peers

    monkeypatch.setattr(dtw_peers, "measure", lambda fn, **kw: timing(0.5))
    s = BenchSettings.smoke_run(
        dtw_short_pairs=50, dtw_short_peer_pairs=10, dtw_long_pairs=2, dtw_long_lengths=(20, 30)
    )
    rows = {r.name: r for r in dtw_peers.run(s) if r.status == "ok"}
    if "8x8 pairs vs dtaidistance" not in rows:
        pytest.skip("dtaidistance C library missing")
    expected = {
        "8x8 pairs vs fastdtw r=1": (100.0, 20.0),
        "8x8 pairs vs dtaidistance": (100.0, 20.0),
        "8x8 pairs vs dtaidistance bulk": (100.0, 90.0),
        "20-30 point paths vs fastdtw r=1": (4.0, 4.0),
        "20-30 point paths vs dtaidistance": (4.0, 4.0),
    }
    assert set(rows) == set(expected)
    for name, (value, peer) in expected.items():
        assert (rows[name].value, rows[name].peer_value) == pytest.approx((value, peer)), name
    assert rows["8x8 pairs vs dtaidistance bulk"].details == {"series": 10, "peer_pairs": 45}
    assert rows["8x8 pairs vs fastdtw r=1"].details["fastdtw_min_excess"] >= -1e-9  # fastdtw never undercuts


def test_hardware_gemm_rows_at_the_samplers_inner_shapes(monkeypatch) -> None:
    """K = hidden, N = 4 hidden, M = n_ctrl and 1024; GFLOP/s = 2 M K N / seconds; copy bandwidth in GB/s."""
    from dynfly.bench import hardware

    shapes = []

    def fake_gemm_time(batch, m, k, n, dtype, repeats):
        shapes.append((batch, m, k, n, dtype))
        return 1e-3

    monkeypatch.setattr(hardware, "copy_bandwidth", lambda nbytes, repeats: 5e9)
    monkeypatch.setattr(hardware, "gemm_time", fake_gemm_time)
    monkeypatch.setattr(hardware, "cpu_bf16_native", lambda: False)
    s = BenchSettings.smoke_run()  # hidden 64, 8 control points, 16 MiB buffer
    rows = hardware.run(s)
    assert rows[0].name == "copy bandwidth (16 MiB buffer)" and rows[0].value == pytest.approx(5.0)
    assert rows[0].details == {"bytes_read_plus_written_per_copy": 2 * (16 << 20)}
    assert shapes == [(1, 8, 64, 256, torch.float32), (1, 1024, 64, 256, torch.float32)]
    gemm = {r.name: r.value for r in rows[1:3]}
    assert gemm == pytest.approx(
        {
            "GEMM rate fp32 M=8 K=64 N=256": 2 * 8 * 64 * 256 / 1e-3 / 1e9,
            "GEMM rate fp32 M=1024 K=64 N=256": 2 * 1024 * 64 * 256 / 1e-3 / 1e9,
        }
    )
    assert rows[3].status == "skipped" and rows[3].name == "GEMM rate bf16"


def test_training_row_is_the_median_of_the_rounds(monkeypatch) -> None:
    """6 timed steps in 2, 1, 4 s (plain: 3, 6, 1.5 steps/s) and 1, 1.5, 2 s (Lightning: 6, 4, 3): medians 3 and 4."""
    from omegaconf import OmegaConf

    from dynfly import build
    from dynfly.bench import config, training

    plain_s, light_s, seen, composed = iter([2.0, 1.0, 4.0]), iter([1.0, 1.5, 2.0]), [], []
    cfg = OmegaConf.create(
        {"trainer": {"gradient_clip_val": 1.0}, "head": {"_target_": "a.Head"}, "data": {"batch_size": 16}}
    )
    monkeypatch.setattr(config, "compose_train", lambda overrides: composed.append(overrides) or cfg)
    monkeypatch.setattr(build, "build_module", lambda cfg: torch.nn.Linear(2, 3))
    monkeypatch.setattr(training, "materialise_batches", lambda cfg, count: [None] * count)

    def fake_plain(module, batches, warmup, clip, algorithm):
        seen.append((len(batches), warmup))
        return next(plain_s)

    monkeypatch.setattr(training, "plain_loop_seconds", fake_plain)
    monkeypatch.setattr(training, "lightning_seconds", lambda module, batches, warmup, cfg: next(light_s))
    s = BenchSettings.smoke_run(train_rounds=3)  # 2 warm-up + 6 timed steps
    (row,) = training.run(s)
    assert (row.value, row.peer_value, row.ratio) == pytest.approx((4.0, 3.0, 4 / 3))
    assert row.details["rounds_plain"] == pytest.approx([3.0, 6.0, 1.5])
    assert row.details["rounds_lightning"] == pytest.approx([6.0, 4.0, 3.0])
    assert seen == [(8, 2)] * 3 and row.name == "Lightning Trainer (Head, batch 16)"
    assert composed == [["trainer=cpu", "trainer.precision=32-true", *s.train_overrides]]
    assert row.details["parameters"] == 9 and row.details["gradient_clip_algorithm"] == "norm"


def test_plain_loop_times_only_the_steps_after_warmup(monkeypatch) -> None:
    """Five steps of 1 s each on a fake clock, two of them warm-up: 3 s timed."""
    from dynfly.bench import training

    clock = SimpleNamespace(now=0.0)
    monkeypatch.setattr(training, "time", SimpleNamespace(perf_counter=lambda: clock.now))

    class OneSecondSteps(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, index: int) -> torch.Tensor:
            clock.now += 1.0
            return self.w.sum()

        def configure_optimizers(self) -> torch.optim.Optimizer:
            return torch.optim.SGD(self.parameters(), lr=0.1)

    seconds = training.plain_loop_seconds(OneSecondSteps(), [None] * 5, warmup=2, clip=None)
    assert seconds == pytest.approx(3.0)


def test_sampling_cpu_rows_measure_each_batch_against_its_own_floor(monkeypatch) -> None:
    """Batch b takes 2 b ms (fastest b ms), its roofline floor b ms and its products 0.5 b ms, b MFLOP: at batch 1
    2 ms vs a 1 ms floor; at batch 16 500 traj/s vs 2000 at the GEMM rate, 0.5 GFLOP/s achieved."""
    from dynfly.bench import sampling

    s = BenchSettings.smoke_run()
    head = sampling.paper_head(s)
    generated, floors = [], []

    def fake_generate(intent, *, steps=None, noise=None):
        generated.append((intent.context.shape[0], noise.shape[0], steps))

    def fake_measure(fn, **kw) -> Timing:
        fn()
        batch = generated[-1][0]
        return timing(2e-3 * batch, 1e-3 * batch)

    def fake_floor(head, s, batch):
        floors.append(batch)
        gemm = GemmFloor(seconds=0.5e-3 * batch, flops=10**6 * batch, per_shape=())
        return (1e-3 * batch, {"floor_batch": batch}), gemm

    monkeypatch.setattr(head, "generate", fake_generate)
    monkeypatch.setattr(sampling, "measure", fake_measure)
    monkeypatch.setattr(sampling, "_floor", fake_floor)
    monkeypatch.setattr(
        sampling, "native_block_row", lambda head, s, dtype, batch: skipped("1", "n", "ms", "x")
    )
    latency, _, throughput = sampling.cpu_rows(head, s, "float32")
    assert generated == [(1, 1, 4), (16, 16, 4)] and floors == [1, 16]
    assert latency.name == "batch-1 latency fp32" and latency.unit == "ms"
    assert (latency.value, latency.peer_value, latency.ratio) == pytest.approx((2.0, 1.0, 0.5))
    assert latency.details["best_ms"] == pytest.approx(1.0) and latency.details["floor_batch"] == 1
    assert throughput.name == "batch-16 throughput fp32" and throughput.unit == "traj/s"
    assert (throughput.value, throughput.peer_value, throughput.ratio) == pytest.approx((500.0, 2000.0, 0.25))
    assert throughput.details["achieved_gflops"] == pytest.approx(16e6 / 32e-3 / 1e9)
    assert throughput.details["floor_batch"] == 16 and throughput.details["batch"] == 16


class _DummyPolicy:
    """Stands in for the expert and the model: records the batch size of every call."""

    def __init__(self, *args, **kwargs) -> None:
        self.sizes: list[int] = []

    def __call__(self, batch):
        self.sizes.append(batch["x"].shape[0])
        return torch.zeros(batch["x"].shape[0], 7, 3)


class _FakeWorld:
    """``rollout`` calls the policy ``max_steps`` times on a batch of its episodes; each episode lasts 3 steps."""

    def __init__(self, *args) -> None:
        pass

    def rollout(self, policy, episodes, max_steps, batch_size, horizon=7, progress=False):
        for _ in range(max_steps):
            policy({"x": torch.zeros(min(batch_size, len(episodes)), 2)})
        return [SimpleNamespace(steps=3) for _ in episodes]


def test_policy_alone_row_is_calls_per_second_per_episode(monkeypatch) -> None:
    """8 single calls in 80 ms (10 ms each) against one call of 10 rows in 50 ms: 100 vs 200 ep-steps/s."""
    from dynfly.bench import closed_loop
    from dynfly.sim import policies

    monkeypatch.setattr(policies, "ExpertPolicy", _DummyPolicy)

    def fake_interleaved(fns, repeats, warmup):
        for fn in fns:
            fn()
        return [timing(closed_loop.SINGLE_CALLS * 0.01), timing(0.05)]

    monkeypatch.setattr(closed_loop, "measure_interleaved", fake_interleaved)
    policy = _DummyPolicy()
    row = closed_loop._model_alone_row(
        _FakeWorld(), policy, list(range(10)), BenchSettings.smoke_run(), "m", 2
    )
    assert policy.sizes == [1] * closed_loop.SINGLE_CALLS + [10]
    assert row.name == "the policy call alone, batch 10 vs 1, m"
    assert (row.value, row.peer_value, row.ratio) == pytest.approx((200.0, 100.0, 2.0))
    assert row.details == pytest.approx({"call_ms_batch_1": 10.0, "call_ms_batch_10": 50.0})


def test_closed_loop_rates_are_episode_steps_over_the_median_rollout(monkeypatch) -> None:
    """2 single episodes (6 steps) in 0.5 s against 8 lockstep ones (24 steps) in 0.25 s: 12 vs 96 ep-steps/s."""
    from dynfly.bench import closed_loop, floors, world
    from dynfly.sim import policies, rollout

    monkeypatch.setattr(
        world, "small_world", lambda n: ([SimpleNamespace(name="c")], {"a": [1, 2], "b": [3]})
    )
    monkeypatch.setattr(rollout, "ClosedLoopWorld", _FakeWorld)
    monkeypatch.setattr(policies, "ExpertPolicy", _DummyPolicy)
    monkeypatch.setattr(closed_loop, "NudgedExpertPolicy", _DummyPolicy)
    monkeypatch.setattr(floors, "cpu_bf16_native", lambda: False)
    monkeypatch.setattr(closed_loop, "_model_alone_row", lambda *a: skipped("5", "alone", "ep-steps/s", "x"))
    calls = []

    def fake_interleaved(fns, repeats, warmup=1):
        calls.append(repeats)
        for fn in fns:
            fn()
        return [timing(0.5, 0.1), timing(0.25, 0.05)]

    monkeypatch.setattr(closed_loop, "measure_interleaved", fake_interleaved)
    s = BenchSettings.smoke_run()  # 8 lockstep episodes, 2 single ones, 2 repeats
    rows = [r for r in closed_loop.run(s) if r.status == "ok"]
    assert [r.name for r in rows] == [
        "lockstep batch 8, the loop (expert policy)",
        "lockstep batch 8, with the base_dyn model",
    ]
    for row in rows:
        assert (row.value, row.peer_value, row.ratio) == pytest.approx((96.0, 12.0, 8.0))
        assert row.details["lockstep_episode_steps"] == 24 and row.details["single_episode_steps"] == 6
        assert row.details["distinct_episodes"] == 3 and row.target == closed_loop.TARGET
    assert calls == [s.repeats * closed_loop.LOOP_REPEATS_FACTOR, s.repeats]


def test_world_rendering_rate_counts_every_ray(monkeypatch) -> None:
    """Both rendering rows count poses x rays per pose over the median seconds; generation counts episodes."""
    from dynfly.bench import world
    from dynfly.data import episode
    from dynfly.sim import source
    from dynfly.sim.render import Renderer

    city = SimpleNamespace(size=100.0, boxes=np.zeros((0, 6)), semantic=np.zeros(0, np.uint8))
    splits = {"train": [SimpleNamespace(n_frames=10)] * 3, "val": [SimpleNamespace(n_frames=5)]}
    monkeypatch.setattr(world, "small_world", lambda n: ([city, city], splits))
    monkeypatch.setattr(source, "generate", lambda config: None)
    monkeypatch.setattr(episode, "EpisodeDataset", lambda eps, horizon, history: list(range(6)))
    monkeypatch.setattr(world, "measure", lambda fn, **kw: timing(0.5))
    s = BenchSettings.smoke_run()
    config = world.small_world_config(s.world_episodes)
    per_pose = Renderer(config.resolution).rays_per_pose
    poses = max(1, s.render_rays // per_pose)
    gen, samples, *render = world.run(s)
    assert gen.value == pytest.approx(4 / 0.5) and gen.details["frames_per_s"] == pytest.approx(35 / 0.5)
    assert samples.value == pytest.approx(6 / 0.5) and samples.details == {"samples": 6}
    assert len(render) == 2
    for row in render:
        assert row.unit == "rays/s" and row.value == pytest.approx(poses * per_pose / 0.5)
        assert row.details["rays"] == poses * per_pose and row.details["poses_per_s"] == pytest.approx(
            poses / 0.5
        )
