"""Instruction template (direction, yaw angle, distance, caption) and the episode plots."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.sim.instructions import (
    direction_word,
    horizontal_distance,
    make_instruction,
    relative_yaw_deg,
)
from dynfly.sim.plots import plot_episodes


@pytest.mark.parametrize(
    ("angle", "word"),
    [
        (0.0, "front"),
        (30.0, "right front"),
        (90.0, "right"),
        (-90.0, "left"),
        (180.0, "back"),
        (-150.0, "left back"),
        (-30.0, "left front"),
        (140.0, "right back"),
    ],
)
def test_direction_words(angle, word):
    assert direction_word(angle) == word


def test_instruction_from_pose_and_end():
    start = np.array([0.0, 0.0, -2.0])
    assert relative_yaw_deg(start, 0.0, np.array([10.0, 10.0, -5.0])) == pytest.approx(45.0)
    assert relative_yaw_deg(start, np.pi / 2, np.array([10.0, 0.0, -5.0])) == pytest.approx(-90.0)
    assert horizontal_distance(start, np.array([3.0, 4.0, -9.0])) == pytest.approx(
        5.0
    )  # 3-4-5, height ignored
    text = make_instruction(start, 0.0, np.array([10.0, 10.0 * np.tan(np.radians(37.0)), -5.0]), "A red car.")
    assert text == (
        "There is a target in the right front of uav. The target is at a yaw angle of 37.0 degrees from you, "
        "13 meters away. A red car. Please control the drone and find the target."
    )


def test_plot_episodes_writes_top_down_and_3d(tiny_source, tmp_path):
    world = tiny_source.world()
    logs = world.rollout(world.expert_policy, tiny_source.episodes("test_seen"), progress=False)
    paths = plot_episodes(logs, tmp_path / "episodes.png", n=3)
    assert [p.name for p in paths] == ["episodes.png", "episodes_3d.png"]
    import matplotlib.image as mpimg

    for p in paths:
        img = mpimg.imread(p)
        assert img.shape[0] > 200 and img.shape[1] > 600
        assert img[..., :3].std() > 0.05  # not a blank canvas
    with pytest.raises(ValueError, match="no episode logs"):
        plot_episodes([], tmp_path / "none.png")


def test_the_top_down_view_draws_the_evaluations_success_radius(tiny_source):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    from dynfly.sim.plots import _draw_top_down

    world = tiny_source.world()
    (log,) = world.rollout(world.expert_policy, tiny_source.episodes("test_seen")[:1], progress=False)
    fig, ax = plt.subplots()
    _draw_top_down(ax, log, success_radius=12.5)
    (circle,) = [p for p in ax.patches if isinstance(p, Circle)]
    assert circle.radius == 12.5 and circle.center == (log.target_position[1], log.target_position[0])
    plt.close(fig)
