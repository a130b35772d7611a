"""Sizes and repeat counts of one benchmark run: the full run and the ``--smoke`` run (tiny, every row kept)."""

from __future__ import annotations

from dataclasses import dataclass, replace

#: overrides of ``conf/data/embedded.yaml``'s documented tiny setting (smoke runs generate it in seconds).
TINY_WORLD: tuple[str, ...] = (
    "data.source.map_size=200",
    "data.source.path_length=[40,160]",
    "data.source.n_maps=3",
    "data.source.unseen_maps=1",
    "data.source.episodes={train:6,val:2,test_seen:3,unseen_map:3,unseen_object:3}",
    "data.source.resolution=8",
)


@dataclass(frozen=True)
class BenchSettings:
    """Everything a section needs to know about how big and how often to measure.

    Sampler sizes default to the paper's Spline-DiT (hidden 512, depth 6, 8 heads, 8 control points, T = 7,
    10 Euler steps); ``large_batch`` is the throughput batch on the CPU, ``cuda_large_batch`` on CUDA.
    """

    smoke: bool = False
    compile: bool = False
    quality: bool = False
    ckpt: str | None = None
    repeats: int = 5
    warmup: int = 1
    # 1. sampler
    hidden_dim: int = 512
    depth: int = 6
    heads: int = 8
    n_ctrl: int = 8
    horizon: int = 7
    context_dim: int = 256
    sampler_steps: int = 10
    large_batch: int = 64
    cuda_large_batch: int = 4096
    copy_bytes: int = 1 << 30
    # 2. training
    train_steps: int = 20
    train_warmup_steps: int = 3
    #: alternating plain / Lightning runs, each side's median taken (two gave ratios 0.92-1.06 on a quiet machine)
    train_rounds: int = 5
    train_overrides: tuple[str, ...] = ()
    # 3. DTW
    dtw_short_pairs: int = 20000
    dtw_short_peer_pairs: int = 400
    dtw_long_pairs: int = 8
    dtw_long_lengths: tuple[int, int] = (300, 500)
    # 4. pseudo-label fitting
    fit_trajectories: int = 50000
    fit_scipy_subset: int = 400
    # 5. closed loop
    lockstep_episodes: int = 256
    single_episodes: int = 4
    rollout_max_steps: int = 12
    # 6. embedded world
    world_episodes: int = 8
    render_rays: int = 200000
    # 7. memory
    memory_subprocess: bool = True
    # --quality
    quality_steps: tuple[int, ...] = (1, 2, 4, 10)
    quality_solvers: tuple[str, ...] = ("euler", "midpoint", "heun")
    quality_train_seconds: float = 30.0
    #: the closed-loop test's splits and, per split, its first episodes (None: all) and model steps (None: the
    #: config's ``eval.max_steps``): by default exactly the test ``train`` / ``evaluate`` run
    quality_splits: tuple[str, ...] = ("test_seen", "unseen_map", "unseen_object")
    quality_episodes: int | None = None
    quality_val_samples: int = 512
    quality_max_steps: int | None = None

    @classmethod
    def full(cls, **overrides) -> BenchSettings:
        return replace(cls(), **overrides)

    @classmethod
    def smoke_run(cls, **overrides) -> BenchSettings:
        """Tiny sizes and 1-2 repeats: every row is still produced (the test suite runs this)."""
        tiny = cls(
            smoke=True,
            repeats=2,
            warmup=1,
            hidden_dim=64,
            depth=2,
            heads=4,
            context_dim=32,
            sampler_steps=4,
            large_batch=16,
            cuda_large_batch=256,
            copy_bytes=16 << 20,
            train_steps=6,
            train_warmup_steps=2,
            train_rounds=1,
            train_overrides=(
                "size.hidden_dim=32",
                "size.depth=1",
                "size.heads=2",
                "size.context_dim=32",
                "data.batch_size=16",
                *TINY_WORLD,
            ),
            dtw_short_pairs=500,
            dtw_short_peer_pairs=20,
            dtw_long_pairs=2,
            dtw_long_lengths=(60, 80),
            fit_trajectories=2000,
            fit_scipy_subset=20,
            lockstep_episodes=8,
            single_episodes=2,
            rollout_max_steps=4,
            world_episodes=2,
            render_rays=5000,
            quality_steps=(1, 2),
            quality_solvers=("euler", "heun"),
            quality_train_seconds=2.0,
            quality_splits=("test_seen", "unseen_map"),
            quality_episodes=2,
            quality_val_samples=32,
            quality_max_steps=4,
        )
        return replace(tiny, **overrides)
