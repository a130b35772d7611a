"""The episode plots put things where they are: top-down boxes as (y east, x north) rectangles, the 3-D view's
paths at height above the ground (-z)."""

from __future__ import annotations

from typing import Any

import matplotlib
import numpy as np
import pytest
from matplotlib.patches import Rectangle

from dynfly.data import schema
from dynfly.sim.plots import _draw_3d, _draw_top_down
from dynfly.types import EpisodeLog


@pytest.fixture
def plt() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (no display)."""
    matplotlib.use("Agg")
    from matplotlib import pyplot

    return pyplot


def _log() -> EpisodeLog:
    reference = np.array([[0.0, 0.0, -2.0], [10.0, 5.0, -8.0], [20.0, 8.0, -12.0]])
    flown = reference + np.array([0.5, -0.5, 1.0])
    boxes = np.array([[30.0, 40.0, -25.0, 36.0, 52.0, 0.0], [12.0, 2.0, -1.5, 16.0, 4.0, 0.0]])
    return EpisodeLog(
        episode_id="e0",
        split="test_seen",
        difficulty="easy",
        reference=reference,
        target_position=np.array([14.0, 3.0, -0.75]),
        flown=flown,
        commanded=reference[1:] + 0.25,
        stopped=True,
        end_reason="stop",
        steps=2,
        extras={
            "boxes": boxes,
            "box_semantic": np.array([schema.SEMANTIC_BUILDING, schema.SEMANTIC_OBJECT0], np.uint8),
        },
    )


def test_top_down_boxes_are_east_north_rectangles(plt: Any) -> None:
    """Box x in [30, 36], y in [40, 52]: its rectangle starts at (y, x) = (40, 30), 12 wide (east) and 6 high
    (north); buildings grey, objects olive."""
    fig, ax = plt.subplots()
    _draw_top_down(ax, _log(), success_radius=20.0)
    building, obj = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert building.get_xy() == (40.0, 30.0)
    assert (building.get_width(), building.get_height()) == (12.0, 6.0)
    assert obj.get_xy() == (2.0, 12.0) and (obj.get_width(), obj.get_height()) == (2.0, 4.0)
    assert building.get_facecolor()[:3] == matplotlib.colors.to_rgb("0.75")
    assert obj.get_facecolor()[:3] == matplotlib.colors.to_rgb("tab:olive")
    reference = next(line for line in ax.lines if line.get_label() == "reference")
    np.testing.assert_array_equal(reference.get_xdata(), [0.0, 5.0, 8.0])
    np.testing.assert_array_equal(reference.get_ydata(), [0.0, 10.0, 20.0])
    plt.close(fig)


def test_3d_paths_are_drawn_at_height_above_ground(plt: Any) -> None:
    log = _log()
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    _draw_3d(ax, log)
    lines = {line.get_label(): line for line in ax.lines}
    for name, points in (("reference", log.reference), ("flown", log.flown)):
        east, north, height = lines[name].get_data_3d()
        np.testing.assert_array_equal(east, points[:, 1])
        np.testing.assert_array_equal(north, points[:, 0])
        np.testing.assert_array_equal(height, -points[:, 2])
    assert np.all(lines["reference"].get_data_3d()[2] > 0)
    plt.close(fig)
