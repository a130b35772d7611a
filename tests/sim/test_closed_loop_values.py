"""Hand-computed closed-loop flights in hand-made cities: the plan is turned into the world frame by the current
heading, the first ``execute`` waypoints are flown, the commanded log is the whole world-frame plan, the log keeps
its metre spacing across steps and ends where the drone is, a collision stops the drone at the contact point on
whichever segment it happens, stuck compares the ends of one step, and the step limit still lets the last step
stop."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.geometry import yaw_to_quat
from dynfly.sim.policies import ForwardPolicy
from dynfly.sim.rollout import ClosedLoopWorld
from dynfly.types import EpisodeLog

ALTITUDE = -5.0
FAR_OBJECT = [150.0, 150.0, -2.0, 152.0, 152.0, 0.0]  # a target object out of the detector's reach
NEAR_OBJECT = [40.0, -1.0, -2.0, 42.0, 1.0, 0.0]  # a target object ahead (north) of the take-off point


def _episode(target: Sequence[float], length: int = 60) -> Episode:
    """A northbound episode from the origin at ALTITUDE, heading north, whose target is the city's last box."""
    ref = np.stack([np.arange(length, dtype=np.float64), np.zeros(length), np.full(length, ALTITUDE)], axis=1)
    return Episode(
        episode_id="values",
        map_name="Hand",
        instruction="fly to the car",
        object_category="car",
        target_position=np.asarray(target, np.float64),
        reference=ref,
        orientation=np.tile(yaw_to_quat(np.array(0.0)), (length, 1)),
        image_index=np.arange(0, length, 5),
        extras={"target_box": -1},
    )


def _fixed_plan(body: Sequence[Sequence[float]]) -> Callable[[dict[str, torch.Tensor]], torch.Tensor]:
    """A policy planning the same body-frame waypoints ``body [T, 3]`` at every step."""
    plan = torch.tensor(body, dtype=torch.float32)

    def policy(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return plan.expand(len(batch[schema.POSE]), -1, -1).clone()

    return policy


def _fly_one(
    make_city, buildings: list[list[float]], target_box: list[float], policy, **kwargs
) -> EpisodeLog:
    """The log of :func:`_episode` flown by ``policy`` among ``buildings`` and the object ``target_box``."""
    city = make_city([*buildings, target_box], object_rows=1)
    city_target = [(a + b) / 2 for a, b in zip(target_box[:3], target_box[3:], strict=True)]
    world = ClosedLoopWorld({"Hand": city}, resolution=4)
    episode = _episode(city_target)
    episode.extras["target_box"] = len(buildings)
    return world.rollout(policy, [episode], progress=False, **kwargs)[0]


def _xy(*points: tuple[float, float]) -> np.ndarray:
    """``[m, 3]`` points at ALTITUDE from their north / east coordinates."""
    return np.array([[x, y, ALTITUDE] for x, y in points])


def test_plans_turn_with_the_current_heading(make_city) -> None:
    """A plan of 1..7 m to the body's right (east at take-off) is turned into the world by the heading at each step:
    the drone flies 5 m east (now facing east), then 5 m south (its right), then 5 m west; the commanded log holds
    each whole plan in the world frame and the flown log a point every metre of the three legs."""
    plan = [[0.0, t, 0.0] for t in range(1, 8)]
    log = _fly_one(make_city, [], FAR_OBJECT, _fixed_plan(plan), max_steps=3, execute=5)
    assert log.end_reason == "step_limit" and log.steps == 3
    t = np.arange(1.0, 8.0)
    expected = np.concatenate(
        [
            _xy(*[(0.0, v) for v in t]),  # facing north: the right is east
            _xy(*[(-v, 5.0) for v in t]),  # facing east: the right is south
            _xy(*[(-5.0, 5.0 - v) for v in t]),  # facing south: the right is west
        ]
    )
    np.testing.assert_allclose(log.commanded, expected, atol=1e-9)
    legs = (
        [(0.0, v) for v in range(6)]
        + [(-v, 5.0) for v in range(1, 6)]
        + [(-5.0, 5.0 - v) for v in range(1, 6)]
    )
    np.testing.assert_allclose(log.flown, _xy(*legs), atol=1e-9)


def test_the_first_execute_waypoints_are_flown_one_after_the_other(make_city) -> None:
    """With ``execute = 2`` the drone flies to the plan's first waypoint (2 m north), then to its second (2 m east
    of it), and never toward the third: the log walks the two legs of the L a metre at a time."""
    plan = [[2.0, 0.0, 0.0], [2.0, 2.0, 0.0], [9.0, 9.0, 0.0]]
    log = _fly_one(make_city, [], FAR_OBJECT, _fixed_plan(plan), max_steps=1, execute=2)
    assert log.steps == 1 and log.end_reason == "step_limit"
    np.testing.assert_allclose(log.flown, _xy((0, 0), (1, 0), (2, 0), (2, 1), (2, 2)), atol=1e-9)
    np.testing.assert_allclose(log.commanded, _xy((2, 0), (2, 2), (9, 9)), atol=1e-9)


def test_the_log_spacing_carries_over_steps_and_the_log_ends_at_the_drone(make_city) -> None:
    """Steps of 0.7 m (one waypoint executed) are each shorter than the log spacing: the metres carry over from
    step to step, so the log holds a point at every whole metre flown, then the end pose (3.5 m after 5 steps)."""
    log = _fly_one(make_city, [], FAR_OBJECT, ForwardPolicy(step=0.7), max_steps=5, execute=1)
    assert log.steps == 5 and log.end_reason == "step_limit"
    np.testing.assert_allclose(log.flown, _xy((0, 0), (1, 0), (2, 0), (3, 0), (3.5, 0)), atol=1e-9)


def test_whole_metre_steps_log_no_duplicate_end_point(make_city) -> None:
    """Two 5 m steps end on a logged point: the log is the 11 whole metres 0..10, the end pose not repeated."""
    log = _fly_one(make_city, [], FAR_OBJECT, ForwardPolicy(), max_steps=2, execute=5)
    np.testing.assert_allclose(log.flown, _xy(*[(v, 0) for v in range(11)]), atol=1e-9)


def test_a_collision_on_a_later_segment_stops_at_its_contact_point(make_city) -> None:
    """A wall east of the first waypoint (y from 3, inflated by the 0.5 m drone radius to 2.5) is hit on the
    second segment, 2 m north then east: the drone stops at (2, 2.5), does not fly the segments after it, and the
    log ends there."""
    wall = [-10.0, 3.0, -20.0, 10.0, 5.0, 0.0]
    plan = [[2.0, 0.0, 0.0], [2.0, 5.0, 0.0], [0.0, 0.0, 0.0], [-3.0, 0.0, 0.0]]
    log = _fly_one(make_city, [wall], FAR_OBJECT, _fixed_plan(plan), max_steps=3, execute=4)
    assert log.end_reason == "collision" and log.steps == 1 and log.extras["collided_with"] == 0
    np.testing.assert_allclose(log.flown, _xy((0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 2.5)), atol=1e-6)


def test_stuck_compares_the_poses_that_begin_and_end_one_step(make_city) -> None:
    """A drone that flies 5 m on its first step and then hovers is stuck after its second step (it moved 0 m in
    it), although it is 5 m from its take-off point; it ends where it hovers."""
    forward = ForwardPolicy()

    def forward_then_hover(batch: dict[str, torch.Tensor]) -> torch.Tensor:
        out = forward(batch)
        return out * (batch[schema.FRAME] == 0).to(out.dtype)[:, None, None]

    log = _fly_one(make_city, [], FAR_OBJECT, forward_then_hover, max_steps=10, execute=5)
    assert log.end_reason == "stuck" and log.steps == 2
    np.testing.assert_allclose(log.flown[-1], [5.0, 0.0, ALTITUDE], atol=1e-9)


def test_a_round_trip_within_one_step_is_stuck(make_city) -> None:
    """Flying 3 m north and back within one step moves the drone 0 m between the step's ends: stuck."""
    plan = [[3.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    log = _fly_one(make_city, [], FAR_OBJECT, _fixed_plan(plan), max_steps=5, execute=2)
    assert log.end_reason == "stuck" and log.steps == 1


def test_the_last_allowed_step_can_still_stop(make_city) -> None:
    """The detector fires after the fifth 5 m step (x = 25, 16.8 m from the target): a limit of 5 steps ends the
    episode as a stop there, a limit of 4 as the step limit at x = 20."""
    last = _fly_one(make_city, [], NEAR_OBJECT, ForwardPolicy(), max_steps=5, execute=5)
    assert last.end_reason == "stop" and last.stopped and last.steps == 5
    np.testing.assert_allclose(last.flown[-1], [25.0, 0.0, ALTITUDE], atol=1e-9)
    short = _fly_one(make_city, [], NEAR_OBJECT, ForwardPolicy(), max_steps=4, execute=5)
    assert short.end_reason == "step_limit" and not short.stopped and short.steps == 4
    np.testing.assert_allclose(short.flown[-1], [20.0, 0.0, ALTITUDE], atol=1e-9)
