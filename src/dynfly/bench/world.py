"""Section 6: the embedded world's throughput: generation (episodes and samples per second), cutting training samples
from episodes, and depth / semantic rendering by ray casting (rays per second): into float32 metres with hit rows,
and into the uint8 views the closed loop and the episodes keep. Informative rows (no peer)."""

from __future__ import annotations

import functools

import numpy as np
import torch

from dynfly.bench.report import Row
from dynfly.bench.settings import BenchSettings
from dynfly.bench.timing import measure

SECTION = "6 embedded world"


def yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """``[P, 4]`` quaternions ``[x, y, z, w]`` of pure yaw rotations (NED, z down)."""
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def small_world_config(episodes_per_split: int):
    """A three-map world with ``episodes_per_split`` training episodes and one per evaluation split."""
    from dynfly.sim.config import WorldConfig

    per_split = max(1, episodes_per_split)
    return WorldConfig.from_settings(
        seed=0,
        n_maps=3,
        unseen_maps=1,
        episodes={"train": per_split, "val": 1, "test_seen": 1, "unseen_map": 1, "unseen_object": 1},
    )


@functools.lru_cache(maxsize=2)
def small_world(episodes_per_split: int) -> tuple[list, dict]:
    """``(cities, splits)`` of :func:`small_world_config`, generated once per process."""
    from dynfly.sim.source import generate

    return generate(small_world_config(episodes_per_split))


def run(s: BenchSettings) -> list[Row]:
    from dynfly.data.episode import EpisodeDataset
    from dynfly.sim.render import Renderer
    from dynfly.sim.source import generate

    config = small_world_config(s.world_episodes)
    cities, splits = small_world(s.world_episodes)
    # after a warm-up generation: the first one in a process also loads the compiled kernels
    gen_s = measure(lambda: generate(config), repeats=max(1, s.repeats // 2), warmup=1, number=1).seconds
    episodes = [e for eps in splits.values() for e in eps]
    frames = sum(e.n_frames for e in episodes)
    rows = [
        Row(
            SECTION,
            "world generation (cities, plans, renders)",
            len(episodes) / gen_s,
            "episodes/s",
            details={
                "episodes": len(episodes),
                "image_frames": frames,
                "maps": len(cities),
                "seconds": gen_s,
                "frames_per_s": frames / gen_s,
            },
        ),
    ]

    dataset = EpisodeDataset(splits["train"], horizon=s.horizon, history=4)
    n = len(dataset)
    t = measure(lambda: [dataset[i] for i in range(n)], repeats=max(1, s.repeats // 2), warmup=1)
    rows.append(
        Row(SECTION, "training samples cut from episodes", n / t.seconds, "samples/s", details={"samples": n})
    )

    city = cities[0]
    renderer = Renderer(config.resolution)
    poses = max(1, s.render_rays // renderer.rays_per_pose)
    rng = np.random.default_rng(0)
    positions = np.column_stack(
        [rng.uniform(0, city.size, poses), rng.uniform(0, city.size, poses), rng.uniform(-60.0, -5.0, poses)]
    )
    quats = yaw_quaternions(rng.uniform(-np.pi, np.pi, poses))
    depth_u8, semantic_u8 = renderer.uint8_views(poses)
    every_row = np.arange(poses)
    paths = {  # float32 metres with hit rows (``render``), and the uint8 views the closed loop and the episodes keep
        "": lambda: renderer.render(positions, quats, city.boxes, city.semantic),
        ", uint8 views": lambda: renderer.render_uint8(
            positions, quats, city.boxes, city.semantic, depth_u8, semantic_u8, every_row
        ),
    }
    rays = poses * renderer.rays_per_pose
    for label, render in paths.items():
        t = measure(render, repeats=max(1, s.repeats // 2), warmup=1)
        rows.append(
            Row(
                SECTION,
                f"ray-cast rendering ({config.resolution}x{config.resolution} x 5 views{label})",
                rays / t.seconds,
                "rays/s",
                details={
                    "poses": poses,
                    "rays": rays,
                    "boxes": len(city.boxes),
                    "poses_per_s": poses / t.seconds,
                    "threads": torch.get_num_threads(),  # the renderer's default
                },
            )
        )
    return rows
