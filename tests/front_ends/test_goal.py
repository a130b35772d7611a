"""The goal encoder: hand-computed goal features, clear errors, and front-ends that read the instruction's angle."""

from __future__ import annotations

import math

import pytest
import torch

from dynfly.data import schema
from dynfly.front_ends.goal import (
    DISTANCES,
    NEAR_SCALE,
    STATED_FEATURES,
    GoalEncoder,
    goal_candidates,
    goal_features,
    goal_inputs,
    stated_goal,
)
from dynfly.front_ends.longfly import LongFlyFrontEnd
from dynfly.front_ends.oracle import OracleFrontEnd
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd

SMALL = {"context_dim": 32, "hidden_dim": 32, "heads": 4}
ODO_DIM = 3 + 6 * 2 + 4  # scale 100, bands 2


def _number_block(feats: torch.Tensor, k: int) -> torch.Tensor:
    per = 8 + 2 * len(DISTANCES)
    return feats[:, ODO_DIM + k * per : ODO_DIM + (k + 1) * per]


def test_features_at_the_start_are_the_instruction_angle():
    odo = torch.zeros(1, 4)
    f = goal_features(odo, torch.tensor([[90.0, 0.0]]), torch.tensor([[True, False]]), 100.0, 2)
    assert f.shape == (1, ODO_DIM + 2 * (8 + 2 * len(DISTANCES)) + STATED_FEATURES)
    torch.testing.assert_close(f[0, -STATED_FEATURES:], torch.zeros(STATED_FEATURES))  # no distance stated
    torch.testing.assert_close(f[0, :3], torch.zeros(3))
    fourier = torch.tensor(([0.0] * 3 + [1.0] * 3) * 2)  # sin, cos of a zero position, two bands
    torch.testing.assert_close(f[0, 3:15], fourier)
    torch.testing.assert_close(f[0, 15:19], torch.tensor([0.0, 1.0, 0.0, 0.0]))  # no turn; start = here
    a = _number_block(f, 0)[0]
    # mask, a / 180, sin a, cos a, sin(a - dyaw), cos(a - dyaw), along, cross, then the bearing at each distance
    expected = [1.0, 0.5, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0] + [1.0, 0.0] * len(DISTANCES)
    torch.testing.assert_close(a, torch.tensor(expected), atol=1e-6, rtol=0)
    torch.testing.assert_close(_number_block(f, 1), torch.zeros(1, 8 + 2 * len(DISTANCES)))  # masked


def test_features_after_moving_and_turning_by_hand():
    # 50 m to the right of the start, turned right by 90 degrees; the instruction said 45 degrees right
    odo = torch.tensor([[0.0, 50.0, -10.0, math.pi / 2]])
    f = goal_features(odo, torch.tensor([[45.0]]), torch.tensor([[True]]), 100.0, 2)
    torch.testing.assert_close(f[0, :3], torch.tensor([0.0, 0.5, -0.1]))
    p = torch.tensor([0.0, 50.0, -10.0])
    fourier = [torch.sin(p * math.pi / 100), torch.cos(p * math.pi / 100)]
    fourier += [torch.sin(p * math.pi / 200), torch.cos(p * math.pi / 200)]
    torch.testing.assert_close(f[0, 3:15], torch.cat(fourier), atol=1e-6, rtol=0)
    # sin, cos of the yaw change; the start point seen from the current heading: 50 m to the right of the start
    # and facing right, the start lies 50 m behind -> (-50, 0) / 100
    torch.testing.assert_close(f[0, 15:19], torch.tensor([1.0, 0.0, -0.5, 0.0]), atol=1e-6, rtol=0)
    a = _number_block(f, 0)[0]
    r = math.sqrt(0.5)
    torch.testing.assert_close(a[:4], torch.tensor([1.0, 0.25, r, r]), atol=1e-6, rtol=0)
    torch.testing.assert_close(
        a[4:6], torch.tensor([-r, r]), atol=1e-6, rtol=0
    )  # 45 deg left of the nose now
    # on the ray's right side: the cross-track position is positive to the ray's left
    along, cross = 50 * r / 100, -50 * r / 100
    torch.testing.assert_close(a[6:8], torch.tensor([along, cross]), atol=1e-6, rtol=0)
    for j, d in enumerate(DISTANCES):
        gx, gy = d * r, d * r - 50.0
        bearing = math.atan2(gy, gx) - math.pi / 2
        torch.testing.assert_close(
            a[8 + 2 * j : 10 + 2 * j], torch.tensor([math.sin(bearing), math.cos(bearing)]), atol=1e-6, rtol=0
        )


def test_stated_goal_by_hand():
    # the instruction said 90 degrees right, 100 m; the drone flew 30 m right and turned right by 90 degrees:
    # the goal lies 70 m straight ahead, 100 m were told, 30 % flown
    odo = torch.tensor([[0.0, 30.0, -20.0, math.pi / 2]])
    numbers, mask = torch.tensor([[90.0, 100.0]]), torch.tensor([[True, True]])
    xy, valid = stated_goal(odo, numbers, mask)
    torch.testing.assert_close(xy, torch.tensor([[70.0, 0.0]]), atol=1e-5, rtol=0)
    assert valid.tolist() == [True]
    f = goal_features(odo, numbers, mask, 100.0, 2)[0, -STATED_FEATURES:]
    expected = [1.0, 1.0, 0.7, 0.0, 0.7, 0.0, 1.0, math.exp(-70.0 / NEAR_SCALE), 0.3]
    torch.testing.assert_close(f, torch.tensor(expected), atol=1e-5, rtol=0)
    cand, ok = goal_candidates(odo, numbers, mask)
    assert cand.shape == (1, 2 + 2 * (1 + len(DISTANCES)), 3) and ok[0, :2].tolist() == [True, True]
    torch.testing.assert_close(
        cand[0, 1], torch.tensor([5.0, 0.0, 0.0]), atol=1e-5, rtol=0
    )  # toward the goal
    # one number only: no stated goal, its candidate masked
    _, valid = stated_goal(odo, numbers, torch.tensor([[True, False]]))
    assert valid.tolist() == [False]
    assert not goal_candidates(odo, numbers, torch.tensor([[True, False]]))[1][0, 1]


def test_missing_keys_and_bad_shapes_are_named(batch):
    b = {k: v for k, v in batch.items() if k != schema.ODOMETRY}
    with pytest.raises(KeyError, match="'odometry'"):
        goal_inputs(b)
    with pytest.raises(KeyError, match="'odometry'"):
        LongFlyFrontEnd(**SMALL)(b)
    with pytest.raises(ValueError, match="instruction numbers"):
        GoalEncoder(8)(torch.zeros(2, 4), torch.zeros(2, 3), torch.zeros(2, 3, dtype=torch.bool))
    with pytest.raises(ValueError, match="odometry_scale"):
        GoalEncoder(8, scale=0.0)


def _angle_batch(batch, seed: int) -> dict[str, torch.Tensor]:
    """The fixed batch with random instruction angles and yaw changes; the expert target points 5 m along the
    instruction's direction as seen from the current heading (angle - yaw change)."""
    g = torch.Generator().manual_seed(seed)
    n = batch[schema.TARGET].shape[0]
    angle = torch.rand(n, generator=g) * 360.0 - 180.0
    dyaw = torch.rand(n, generator=g) * 2 * math.pi - math.pi
    b = dict(batch)
    b[schema.INSTRUCTION_NUMBERS] = torch.zeros(n, 4)
    b[schema.INSTRUCTION_NUMBERS][:, 0] = angle
    b[schema.INSTRUCTION_NUMBERS_MASK] = torch.zeros(n, 4, dtype=torch.bool)
    b[schema.INSTRUCTION_NUMBERS_MASK][:, 0] = True
    b[schema.ODOMETRY] = torch.zeros(n, 4)
    b[schema.ODOMETRY][:, 3] = dyaw
    rel = torch.deg2rad(angle) - dyaw
    b[schema.TARGET] = 5.0 * torch.stack([torch.cos(rel), torch.sin(rel), torch.zeros(n)], dim=-1)
    return b


@pytest.mark.parametrize("cls", [LongFlyFrontEnd, SpatialFlyFrontEnd])
def test_learned_front_ends_read_the_instruction_angle(cls, batch):
    """No view, word or history carries the direction; an angle-blind predictor errs by >= ~5 m on average."""
    torch.manual_seed(0)
    fe = cls(**SMALL)
    opt = torch.optim.Adam(fe.parameters(), lr=3e-3)
    for step in range(60):
        b = _angle_batch(batch, step)
        opt.zero_grad()
        fe.loss(fe(b), b)["intent"].backward()
        opt.step()
    held_out = _angle_batch(batch, 99)
    with torch.no_grad():
        err = float((fe(held_out).target - held_out[schema.TARGET]).norm(dim=-1).mean())
    assert err < 2.0, err


def test_oracle_context_carries_the_goal(batch):
    b1, b2 = _angle_batch(batch, 1), _angle_batch(batch, 2)
    fe = OracleFrontEnd(context_dim=32)
    with torch.no_grad():
        assert not torch.allclose(fe(b1).context, fe(b2).context)
