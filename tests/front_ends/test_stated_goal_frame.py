"""The stated goal is rotated into the current heading frame by ``Rz(dyaw)^T``: by hand after a turn, and against
SciPy's rotations on random poses."""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dynfly.front_ends.goal import stated_goal


def test_after_a_right_turn_the_take_off_heading_lies_to_the_left() -> None:
    """A flipped sign of the ``-s * gx`` term mirrored the goal after a turn: turned right by 90 degrees at the
    start, a goal 100 m along the take-off heading (yaw angle 0) lies 100 m to the left (y is right), not right."""
    odo = torch.tensor([[0.0, 0.0, -5.0, math.pi / 2], [0.0, 0.0, -5.0, -math.pi / 2]])
    numbers, mask = torch.tensor([[0.0, 100.0], [0.0, 100.0]]), torch.ones(2, 2, dtype=torch.bool)
    xy, valid = stated_goal(odo, numbers, mask)
    # turned left instead: the goal lies 100 m to the right
    torch.testing.assert_close(xy, torch.tensor([[0.0, -100.0], [0.0, 100.0]]), atol=1e-4, rtol=0)
    assert valid.tolist() == [True, True]


def test_stated_goal_is_the_start_frame_offset_seen_from_the_current_heading() -> None:
    """``xy = Rz(dyaw)^T (d (cos a, sin a) - p_xy)`` against SciPy's ``Rotation`` on random positions, turns, angles
    and distances (float64); a sign error in either row of the rotation moves the goal."""
    rng = np.random.default_rng(7)
    n = 64
    p = rng.uniform(-80.0, 80.0, size=(n, 3))
    dyaw = rng.uniform(-math.pi, math.pi, size=n)
    angle = rng.uniform(-180.0, 180.0, size=n)
    dist = rng.uniform(5.0, 300.0, size=n)
    odo = torch.from_numpy(np.concatenate([p, dyaw[:, None]], axis=1))
    numbers = torch.from_numpy(np.stack([angle, dist], axis=1))
    xy, valid = stated_goal(odo, numbers, torch.ones(n, 2, dtype=torch.bool))
    goal = np.stack([dist * np.cos(np.radians(angle)), dist * np.sin(np.radians(angle)), np.zeros(n)], axis=1)
    offset = goal - np.concatenate([p[:, :2], np.zeros((n, 1))], axis=1)
    rz_t = np.transpose(
        Rotation.from_euler("z", dyaw[:, None]).as_matrix(), (0, 2, 1)
    )  # start -> current heading frame
    expected = np.einsum("bij,bj->bi", rz_t, offset)[:, :2]
    assert valid.all()
    np.testing.assert_allclose(xy.numpy(), expected, atol=1e-9, rtol=0)
    np.testing.assert_allclose(xy.norm(dim=-1).numpy(), np.linalg.norm(offset, axis=1), atol=1e-9, rtol=0)
