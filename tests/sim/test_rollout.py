"""The closed loop: the expert succeeds, a fixed-forward policy mostly fails, every end rule fires where it should,
and the closed loop hands the policy exactly the dataset's observations along the reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfly.data import schema
from dynfly.data.episode import Episode, instruction_features, make_observation
from dynfly.front_ends.encoders import depth_code_metres
from dynfly.geometry import body_to_world, yaw_to_quat
from dynfly.metrics.navigation import navigation_values
from dynfly.sim import rollout as rollout_module
from dynfly.sim.policies import ForwardPolicy
from dynfly.sim.render import Renderer, depth_to_uint8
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
            assert steps.max() <= 1.0 + 1e-6  # a state every metre of path, the last step shorter
            assert np.median(steps) > 1.0 - 1e-3  # never a segment split in pieces
            assert len(log.commanded) == 7 * log.steps
        # the expert flies its reference, logged as the reference is (a point every metre): NDTW ~ 100
        assert navigation_values(expert)["NDTW"].min() > 99.0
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


@pytest.mark.parametrize(("stop_distance", "x"), [(10.0, 35.0), (30.0, 15.0)])
def test_the_stop_distance_is_the_flights(make_city, stop_distance: float, x: float) -> None:
    """The detector stops the drone at the first step end (every 5 m along x) within ``stop_distance`` of the
    target (41, 0, -1) with it in view: 10 m -> x = 35 (7.2 m; x = 30 is 11.7 m), 30 m -> x = 15 (26.3 m; x = 10
    is 31.3 m), where the default 18 m stops at x = 25."""
    city = make_city([[40.0, -1.0, -2.0, 42.0, 1.0, 0.0]], object_rows=1)
    world = ClosedLoopWorld({"Hand": city}, resolution=4)
    episode = _straight_episode(0, np.array([41.0, 0.0, -1.0]))
    log = world.rollout(ForwardPolicy(), [episode], progress=False, stop_distance=stop_distance)[0]
    assert log.end_reason == "stop"
    np.testing.assert_allclose(log.flown[-1], [x, 0.0, -5.0], atol=1e-6)


def test_a_log_keeps_the_boxes_near_its_flown_path_as_near_its_reference(make_city) -> None:
    """The plot boxes of a log are those within PLOT_MARGIN of the reference or of the flown path: a drone flying
    away from its reference (x 0..59) to x = -50 passes a building at x = -45 (45 m from the reference, 9 m from
    the path), which its plot must show; one 40 m off both is left out."""
    beside_path = [-46.0, 9.0, -10.0, -44.0, 11.0, 0.0]
    far_off = [-46.0, 49.0, -10.0, -44.0, 51.0, 0.0]
    city = make_city([beside_path, far_off, [40.0, -1.0, -2.0, 42.0, 1.0, 0.0]], object_rows=1)
    world = ClosedLoopWorld({"Hand": city}, resolution=4)
    facing_away = _straight_episode(2, np.array([41.0, 0.0, -1.0]), yaw=np.pi)
    log = world.rollout(ForwardPolicy(), [facing_away], progress=False)[0]
    assert log.end_reason == "diverging" and log.flown[:, 0].min() == pytest.approx(-50.0)
    kept = {tuple(box) for box in log.extras["boxes"].tolist()}
    assert tuple(beside_path) in kept and tuple(far_off) not in kept


def test_lockstep_batches_are_split_by_batch_size(tiny_source):
    sizes = []

    def expert(batch):
        sizes.append(len(batch[schema.POSE]))
        return batch[schema.WAYPOINTS]

    episodes = tiny_source.episodes("test_seen")
    logs = tiny_source.world().rollout(expert, episodes, progress=False, batch_size=5, max_steps=2)
    assert sizes == [5, 5, 3, 3] and len(logs) == len(episodes)
    assert [log.extras["episode_index"] for log in logs] == list(range(len(episodes)))


def _mixed_policy(batch):
    """Per episode (by index mod 5): the expert, the expert wobbling sideways, hovering, flying the expert's
    waypoints mirrored (away from the target), diving to the ground. A function of each row alone."""
    wp = batch[schema.WAYPOINTS].clone()
    episode, frame = batch[schema.EPISODE], batch[schema.FRAME]
    t = torch.arange(1, wp.shape[1] + 1, dtype=torch.float32)
    kind = episode % 5
    wobble = torch.sin(episode[:, None] * 1.3 + frame[:, None] * 0.7 + t)
    wp[kind == 1, :, 1] += 2.0 * wobble[kind == 1]
    wp[kind == 2] *= 0.01
    wp[kind == 3, :, :2] *= -1.0
    wp[kind == 4] = torch.stack([2.0 * t, 0.0 * t, 0.4 * t * t], dim=-1)
    return wp


def _recording_mixed_policy(rows: dict[tuple[int, int], dict[str, np.ndarray]]):
    """:func:`_mixed_policy`, keeping every batch row by ``(episode, frame)``."""

    def policy(batch):
        for i, (e, f) in enumerate(zip(batch[schema.EPISODE].tolist(), batch[schema.FRAME].tolist())):
            rows[e, f] = {key: value[i].numpy().copy() for key, value in batch.items()}
        return _mixed_policy(batch)

    return policy


def _assert_same_logs(a, b) -> None:
    assert (a.episode_id, a.split, a.difficulty, a.end_reason, a.stopped, a.steps) == (
        b.episode_id,
        b.split,
        b.difficulty,
        b.end_reason,
        b.stopped,
        b.steps,
    )
    np.testing.assert_array_equal(a.flown, b.flown)
    np.testing.assert_array_equal(a.commanded, b.commanded)
    assert a.extras.keys() == b.extras.keys()
    for key, value in a.extras.items():
        np.testing.assert_array_equal(value, b.extras[key], err_msg=key)


@pytest.mark.parametrize(("history", "horizon"), [(4, 7), (2, 5), (0, 7)])
def test_lockstep_flies_every_episode_as_alone(tiny_source, history, horizon):
    """Lockstep chunks of every size fly each episode exactly as alone: the same logs and, step by step, the
    same policy batches (every observation and expert key, bit for bit)."""
    episodes = tiny_source.episodes("test_seen") + tiny_source.episodes("unseen_map")  # two maps
    world = tiny_source.world()
    kwargs = {"progress": False, "max_steps": 24, "execute": 4, "history": history, "horizon": horizon}
    seen_together: dict = {}
    together = world.rollout(_recording_mixed_policy(seen_together), episodes, **kwargs)
    assert {log.end_reason for log in together} == {"stop", "stuck", "collision", "diverging", "step_limit"}
    for batch_size in (1, 5):
        seen_apart: dict = {}
        apart = world.rollout(_recording_mixed_policy(seen_apart), episodes, batch_size=batch_size, **kwargs)
        for a, b in zip(together, apart, strict=True):
            _assert_same_logs(a, b)
        assert seen_apart.keys() == seen_together.keys()
        for key, row in seen_together.items():
            assert row.keys() == seen_apart[key].keys()
            for name, value in row.items():
                other = seen_apart[key][name]
                assert value.dtype == other.dtype, name
                np.testing.assert_array_equal(value, other, err_msg=f"{name} of episode / frame {key}")
    for log in together:
        assert (log.extras["collided_with"] is not None) == (log.end_reason == "collision")
        assert len(log.commanded) == horizon * log.steps
    assert seen_together[0, 0][schema.SEMANTIC].dtype == np.uint8


def test_closed_loop_observations_are_the_single_pose_ones_bit_for_bit(tiny_source):
    """Every observation of the lockstep loop equals :func:`make_observation` (the datasets' single-pose path)
    of the pose the loop rendered, with views rendered anew one pose at a time and the history rebuilt from
    the episode's earlier poses."""
    episodes = tiny_source.episodes("test_seen") + tiny_source.episodes("unseen_map")
    world = tiny_source.world()
    history, res = 3, world.renderer.resolution
    poses: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    render_uint8 = world.renderer.render_uint8

    def recording_render(positions, quats, boxes, semantic, depth_out, semantic_out, rows):
        pending.append((np.array(positions), np.array(quats), np.array(rows)))
        render_uint8(positions, quats, boxes, semantic, depth_out, semantic_out, rows)

    batches: list[dict] = []

    def recording_policy(batch):
        episode, frame = batch[schema.EPISODE].numpy(), int(batch[schema.FRAME][0])
        for positions, quats, rows in pending:
            for p, row in enumerate(rows):
                poses[int(episode[row]), frame] = (positions[p], quats[p])
        pending.clear()
        batches.append({k: v.numpy().copy() for k, v in batch.items()})
        return _mixed_policy(batch)

    world.renderer.render_uint8 = recording_render
    logs = world.rollout(recording_policy, episodes, progress=False, max_steps=8, execute=2, history=history)
    assert max(log.steps for log in logs) == 8 and min(log.steps for log in logs) < 8
    reference = Renderer(res)
    views: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    for (e, frame), (position, quat) in poses.items():
        city = world.cities[episodes[e].map_name]
        rendered = reference.render(position[None], quat[None], city.boxes, city.semantic)
        views[e, frame] = depth_to_uint8(rendered.depth)[0], rendered.semantic[0]
    checked = 0
    for batch in batches:
        for row, (e, frame) in enumerate(zip(batch[schema.EPISODE].tolist(), batch[schema.FRAME].tolist())):
            position, quat = poses[e, frame]
            past = range(max(0, frame - history), frame)
            ids, numbers = instruction_features(
                episodes[e].instruction, world.instruction_length, world.vocab
            )
            expected = make_observation(
                position,
                quat,
                *views[e, frame],
                np.array([poses[e, f][0] for f in past]).reshape(-1, 3),
                np.array([views[e, f][0] for f in past], np.uint8).reshape(-1, 5, res, res),
                ids,
                history,
                start_position=poses[e, 0][0],
                start_quat=poses[e, 0][1],
                instruction_numbers=numbers,
            )
            for key, value in expected.items():
                assert batch[key][row].dtype == value.dtype, key
                np.testing.assert_array_equal(
                    batch[key][row], value, err_msg=f"{key}, episode {e}, frame {frame}"
                )
            checked += 1
    assert checked == sum(log.steps for log in logs)


def test_closed_loop_progress_waypoints_and_history_by_brute_force(tiny_source):
    """Re-derives every step's expert waypoints (nearest reference point from the progress so far on, the
    first on ties) and history (the last 3 observed positions and depth views) episode by episode from the
    logs."""
    episodes = tiny_source.episodes("test_seen")
    horizon, history, execute = 7, 3, 2
    seen: list[dict] = []

    def recording(batch):
        seen.append({k: v.clone() for k, v in batch.items()})
        return _mixed_policy(batch)

    world = tiny_source.world()
    logs = world.rollout(
        recording, episodes, progress=False, max_steps=9, execute=execute, history=history, horizon=horizon
    )
    jumps = set()
    for e, (episode, log) in enumerate(zip(episodes, logs)):
        ref = episode.reference
        # step s starts where step s - 1 ended: at its execute-th commanded waypoint (it did not collide)
        starts = [ref[0]] + [log.commanded[s * horizon + execute - 1] for s in range(log.steps - 1)]
        progress = 0
        for s, position in enumerate(starts):
            row = seen[s][schema.EPISODE].tolist().index(e)
            quat = seen[s][schema.POSE][row, 3:].double().numpy()
            before, progress = (
                progress,
                progress + int(np.argmin(np.linalg.norm(ref[progress:] - position, axis=1))),
            )
            jumps.add(progress - before)
            expected = ref[np.minimum(np.arange(progress + 1, progress + 1 + horizon), len(ref) - 1)]
            got = body_to_world(seen[s][schema.WAYPOINTS][row].double().numpy(), position, quat)
            np.testing.assert_allclose(got, expected, atol=1e-4, err_msg=f"episode {e} step {s}")
            k = min(s, history)
            assert seen[s][schema.HISTORY_MASK][row].tolist() == [i >= history - k for i in range(history)]
            hist = seen[s][schema.HISTORY][row].double().numpy()
            np.testing.assert_allclose(hist[: history - k], 0.0)
            np.testing.assert_allclose(
                body_to_world(hist[history - k :], position, quat),
                np.reshape(starts[s - k : s], (k, 3)),
                atol=1e-4,
            )
            for slot, past in zip(range(history - k, history), range(s - k, s)):
                past_row = seen[past][schema.EPISODE].tolist().index(e)
                np.testing.assert_allclose(
                    depth_code_metres(seen[s][schema.HISTORY_DEPTH][row, slot]),
                    seen[past][schema.DEPTH][past_row],
                    rtol=1e-6,
                )
    assert len(jumps) > 3  # the progress advanced by varying amounts, not the same every step


def test_malformed_policy_output_names_the_episodes(tiny_source):
    episodes = tiny_source.episodes("test_seen")[:4]
    assert len({e.episode_id for e in episodes}) == 4

    def nan_for_episode_2_after_episode_0_ended(batch):
        wp = batch[schema.WAYPOINTS].clone()
        episode, frame = batch[schema.EPISODE], batch[schema.FRAME]
        wp[episode == 0] = 0.0  # stuck: ends after step 0, so episode 2 is row 1 at step 1
        if int(frame[0]) == 1:
            wp[episode == 2] = float("nan")
        return wp

    world = tiny_source.world()
    with pytest.raises(
        ValueError, match=rf"non-finite waypoints for episodes \['{episodes[2].episode_id}'\]"
    ):
        world.rollout(nan_for_episode_2_after_episode_0_ended, episodes, progress=False)
    with pytest.raises(ValueError, match=r"policy returned shape \(4, 7\), expected \[4, T, 3\]"):
        world.rollout(lambda b: b[schema.WAYPOINTS][..., 0], episodes, progress=False)


def test_the_progress_bar_counts_the_episodes_that_end(tiny_source, monkeypatch):
    advanced: list[int] = []

    class Bar:
        def __init__(self, label, enabled):
            assert label == "closed loop" and enabled

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def add_task(self, description, total):
            assert description == "test_seen"
            advanced.append(-total)
            return 0

        def advance(self, task, ended):
            advanced.append(ended)

    monkeypatch.setattr(rollout_module, "progress_bar", Bar)
    episodes = tiny_source.episodes("test_seen")
    # chunks of 2 and max 3 steps: some end by stopping, the rest at the step limit, all are counted once
    tiny_source.world().rollout(ForwardPolicy(), episodes, split="test_seen", max_steps=3, batch_size=2)
    assert advanced[0] == -len(episodes) and sum(advanced[1:]) == len(episodes)
