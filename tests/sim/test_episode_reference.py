"""An episode's reference and instruction: the expert path is cut where the detector fires, refused when it passes
a box closer than the drone's radius, and the instruction's numbers describe that path's own end."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dynfly.geometry import quat_to_yaw, yaw_to_quat
from dynfly.sim.episodes import _flyable_reference
from dynfly.sim.instructions import horizontal_distance, relative_yaw_deg

TARGET = [70.0, 9.0, -2.0, 72.0, 11.0, 0.0]


def _straight_path() -> tuple[np.ndarray, np.ndarray]:
    """``[61, 3]`` points 1 m apart along +x at y = 10, 5 m up, heading north (toward the target)."""
    path = np.stack([np.arange(61.0), np.full(61, 10.0), np.full(61, -5.0)], axis=1)
    return path, yaw_to_quat(np.zeros(61))


def _wall_at(y_min: float) -> list[float]:
    return [20.0, y_min, -20.0, 30.0, y_min + 2.0, 0.0]


@pytest.mark.parametrize(("wall_y", "flyable"), [(10.3, False), (11.0, True)])
def test_a_reference_passing_a_wall_within_the_drone_radius_is_refused(make_city, wall_y, flyable) -> None:
    """The path flies 0.3 m (refused) or 1.0 m (kept) beside a wall, with a drone radius of 0.5 m."""
    city = make_city([_wall_at(wall_y), TARGET], object_rows=1)
    path, quats = _straight_path()
    kept = _flyable_reference(path, quats, city, 1, (10.0, 200.0), 18.0, 0.5)
    assert (kept is not None) == flyable


def test_the_reference_ends_where_the_detector_first_fires(make_city) -> None:
    """Target centre (71, 10, -1), 4 m below the path: the detector fires at the first point closer than 18 m,
    x = 54 (17.5 m), and the reference stops there; a length window that excludes its 54 m refuses it."""
    city = make_city([_wall_at(11.0), TARGET], object_rows=1)
    path, quats = _straight_path()
    kept = _flyable_reference(path, quats, city, 1, (10.0, 200.0), 18.0, 0.5)
    assert kept is not None
    cut, cut_quats = kept
    np.testing.assert_array_equal(cut, path[:55])
    np.testing.assert_array_equal(cut_quats, quats[:55])
    assert _flyable_reference(path, quats, city, 1, (55.0, 200.0), 18.0, 0.5) is None
    assert _flyable_reference(path, quats, city, 1, (10.0, 53.5), 18.0, 0.5) is None


def test_instruction_numbers_describe_the_references_end(tiny_source) -> None:
    """The angle and distance in every embedded episode's instruction are those of the reference's last point seen
    from its first point and heading (printed to 0.1 degree and 1 m)."""
    pattern = re.compile(r"yaw angle of (-?[\d.]+) degrees from you, (\d+) meters away")
    episodes = tiny_source.episodes("test_seen") + tiny_source.episodes("unseen_map")
    assert episodes
    for episode in episodes:
        angle, distance = map(float, pattern.search(episode.instruction).groups())
        start, end = episode.reference[0], episode.reference[-1]
        yaw = float(quat_to_yaw(episode.orientation[0]))
        assert angle == pytest.approx(relative_yaw_deg(start, yaw, end), abs=0.05 + 1e-9)
        assert distance == pytest.approx(horizontal_distance(start, end), abs=0.5 + 1e-9)
