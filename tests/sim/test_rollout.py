"""The closed loop: the expert succeeds, a fixed-forward policy mostly fails, every end rule fires where it should,
and the closed loop hands the policy exactly the dataset's observations along the reference."""

from __future__ import annotations

import numpy as np
import torch

from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.geometry import yaw_to_quat
from dynfly.sim.policies import ForwardPolicy
from dynfly.sim.rollout import ClosedLoopWorld


def success(log) -> bool:
    return log.stopped and float(np.linalg.norm(log.flown[-1] - log.target_position)) <= 20.0


def test_expert_succeeds_and_forward_policy_fails(tiny_source):
    world = tiny_source.world()
    for split in ("test_seen", "unseen_map", "unseen_object"):
        episodes = tiny_source.episodes(split)
        expert = world.rollout(world.expert_policy, episodes, split=split, progress=False)
        assert np.mean([success(log) for log in expert]) >= 0.8
        for log, e in zip(expert, episodes):
            assert log.split == split and log.episode_id == e.episode_id and log.difficulty == e.difficulty
            steps = np.linalg.norm(np.diff(log.flown, axis=0), axis=1)
            assert steps.max() <= 1.0 + 1e-6  # a state about every metre
            assert len(log.commanded) == 7 * log.steps
        forward = world.rollout(ForwardPolicy(), episodes, split=split, progress=False)
        assert np.mean([success(log) for log in forward]) <= 0.2
        for log in forward:
            np.testing.assert_allclose(log.flown[:, 2], log.flown[0, 2])  # level flight
            assert log.end_reason in ("collision", "diverging", "stuck", "step_limit", "stop")


def test_closed_loop_observations_equal_the_dataset_samples(tiny_source):
    episodes = tiny_source.episodes("test_seen")[:3]
    dataset = tiny_source.dataset("test_seen", horizon=7, history=4)
    seen: list[dict] = []

    def recording_expert(batch):
        seen.append({k: v.clone() for k, v in batch.items()})
        return batch[schema.WAYPOINTS]

    world = tiny_source.world()
    world.rollout(recording_expert, episodes, progress=False, max_steps=3)
    assert [len(b[schema.POSE]) for b in seen] == [3, 3, 3]  # one lockstep call per step for all episodes
    for frame in range(3):
        for e in range(3):
            sample = dataset[dataset.frames.index((e, frame))]
            for key, value in sample.items():
                got = seen[frame][key][e].numpy()
                if key == schema.EPISODE:
                    continue
                np.testing.assert_allclose(got, value, atol=2e-4, err_msg=f"{key} at frame {frame}")


def _straight_episode(target_box_row: int, target: np.ndarray, length: int = 60, yaw: float = 0.0) -> Episode:
    ref = np.stack([np.arange(length, dtype=np.float64), np.zeros(length), np.full(length, -5.0)], axis=1)
    return Episode(
        episode_id="hand",
        map_name="Hand",
        instruction="fly north",
        object_category="car",
        target_position=target,
        reference=ref,
        orientation=np.tile(yaw_to_quat(np.array(yaw)), (length, 1)),
        image_index=np.arange(0, length, 5),
        extras={"target_box": target_box_row},
    )


def test_collision_with_a_hand_placed_building(make_city):
    # a wall across the way at x = 30, the target object far beyond it
    city = make_city(
        [[30.0, -20.0, -40.0, 32.0, 20.0, 0.0], [150.0, -1.0, -2.0, 152.0, 1.0, 0.0]], object_rows=1
    )
    world = ClosedLoopWorld({"Hand": city}, resolution=4)
    log = world.rollout(
        ForwardPolicy(), [_straight_episode(1, np.array([151.0, 0.0, -1.0]))], progress=False
    )[0]
    assert log.end_reason == "collision" and not log.stopped
    np.testing.assert_allclose(log.flown[-1], [29.5, 0.0, -5.0], atol=1e-4)  # stopped at the inflated face
    assert log.steps == 6 and log.extras["collided_with"] == 0


def test_stop_stuck_and_diverging(make_city):
    city = make_city([[40.0, -1.0, -2.0, 42.0, 1.0, 0.0]], object_rows=1)
    world = ClosedLoopWorld({"Hand": city}, resolution=4)
    episode = _straight_episode(0, np.array([41.0, 0.0, -1.0]))
    stop = world.rollout(ForwardPolicy(), [episode], progress=False)[0]
    assert stop.end_reason == "stop" and stop.stopped
    # stops at the first step end closer than 18 m with the target in view: x = 25 (16.8 m away)
    np.testing.assert_allclose(stop.flown[-1], [25.0, 0.0, -5.0], atol=1e-6)
    stuck = world.rollout(lambda b: torch.zeros(len(b[schema.POSE]), 7, 3), [episode], progress=False)[0]
    assert stuck.end_reason == "stuck" and stuck.steps == 1
    facing_away = _straight_episode(0, np.array([41.0, 0.0, -1.0]), yaw=np.pi)
    back = world.rollout(ForwardPolicy(), [facing_away], progress=False)[0]
    assert back.end_reason == "diverging" and back.steps == 10
    np.testing.assert_allclose(back.flown[-1], [-50.0, 0.0, -5.0], atol=1e-6)
    capped = world.rollout(ForwardPolicy(), [facing_away], progress=False, max_steps=4)[0]
    assert capped.end_reason == "step_limit" and capped.steps == 4


def test_lockstep_batches_are_split_by_batch_size(tiny_source):
    sizes = []

    def expert(batch):
        sizes.append(len(batch[schema.POSE]))
        return batch[schema.WAYPOINTS]

    episodes = tiny_source.episodes("test_seen")
    logs = tiny_source.world().rollout(expert, episodes, progress=False, batch_size=5, max_steps=2)
    assert sizes == [5, 5, 3, 3] and len(logs) == len(episodes)
    assert [log.extras["episode_index"] for log in logs] == list(range(len(episodes)))
