"""Rendered values worked out by hand: each view's orientation, a hit at exactly the far clip, the renderer's
own far setting, and the output rows render_uint8 accepts."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.data import schema
from dynfly.geometry import yaw_to_quat
from dynfly.sim.raycast import MISS
from dynfly.sim.render import Renderer, Views, depth_to_uint8

#: (looks along, image right, image down) of each view in the body frame (x forward, y right, z down), in the
#: order of ``schema.VIEWS``, as the renderer documents them
VIEW_TABLE = {
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "rear": ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    "left": ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "down": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}
LEVEL = yaw_to_quat(np.array([0.0]))  # body frame = world frame


def _one_box(
    renderer: Renderer, position: np.ndarray, box: np.ndarray, cls: int = schema.SEMANTIC_BUILDING
) -> Views:
    return renderer.render(position[None], LEVEL, np.asarray(box, np.float64)[None], np.array([cls]))


@pytest.mark.parametrize("view", list(VIEW_TABLE))
def test_a_box_up_and_right_of_each_view_lands_in_its_upper_right_pixel(view: str) -> None:
    """A 2 m cube 20 m along a view's axis, 8 m to its image right and 8 m up (camera coordinates (20, 8, -8))
    is seen by that view in exactly one pixel of an 8 x 8 image, row 2 / column 5 (ray slopes -0.375 / +0.375),
    at the planar depth of its near face, 19 m."""
    assert tuple(schema.VIEWS) == tuple(VIEW_TABLE)
    forward, right, down = (np.array(a, np.float64) for a in VIEW_TABLE[view])
    position = np.array([0.0, 0.0, -50.0])  # high above the ground: no ground within 19 m in any view
    centre = position + 20.0 * forward + 8.0 * right - 8.0 * down
    views = _one_box(Renderer(8), position, np.concatenate([centre - 1.0, centre + 1.0]))
    v = schema.VIEWS.index(view)
    seen = views.semantic[0, v] == schema.SEMANTIC_BUILDING
    assert np.argwhere(seen).tolist() == [[2, 5]], view
    np.testing.assert_allclose(views.depth[0, v, 2, 5], 19.0, atol=1e-4)
    assert views.hit[0, v, 2, 5] == 0
    others = [u for u in range(len(schema.VIEWS)) if u != v]
    assert not (views.semantic[0, others] == schema.SEMANTIC_BUILDING).any()


def test_a_face_at_exactly_the_far_clip_is_seen_and_one_beyond_it_is_not() -> None:
    """A hit at exactly ``DEPTH_MAX`` counts: the one pixel of a 1 x 1 front view (its ray on the camera axis,
    planar factor 1) shows a face 100 m ahead with its class and box row, in metres and as uint8 alike; a face
    0.5 m farther is nothing (depth DEPTH_MAX, class NONE, MISS)."""
    renderer = Renderer(1)
    position = np.array([0.0, 0.0, -10.0])
    front = schema.VIEWS.index("front")
    at = [schema.DEPTH_MAX, -5.0, -20.0, schema.DEPTH_MAX + 4.0, 5.0, -1.0]
    views = _one_box(renderer, position, np.array(at))
    assert views.depth[0, front, 0, 0] == np.float32(schema.DEPTH_MAX)
    assert views.semantic[0, front, 0, 0] == schema.SEMANTIC_BUILDING and views.hit[0, front, 0, 0] == 0
    depth_u8, semantic_u8 = renderer.uint8_views(1)
    renderer.render_uint8(
        position[None],
        LEVEL,
        np.array([at]),
        np.array([schema.SEMANTIC_BUILDING]),
        depth_u8,
        semantic_u8,
        [0],
    )
    assert depth_u8[0, front, 0, 0] == 255 and semantic_u8[0, front, 0, 0] == schema.SEMANTIC_BUILDING
    beyond = np.array(at) + np.array([0.5, 0.0, 0.0, 0.5, 0.0, 0.0])
    views = _one_box(renderer, position, beyond)
    assert views.depth[0, front, 0, 0] == np.float32(schema.DEPTH_MAX)
    assert views.semantic[0, front, 0, 0] == schema.SEMANTIC_NONE and views.hit[0, front, 0, 0] == MISS


def test_the_far_setting_clips_depth_and_class() -> None:
    """``Renderer(far=30)``: a wall 40 m ahead is beyond the clip (depth 30, class NONE, MISS) in the rows that
    look above the ground, while the ground 10 m below in the bottom row (slope 0.75: 13.33 m) is seen; a wall at
    20 m is seen at 20 m. The uint8 path writes the rounded codes of the same clipped metres."""
    renderer = Renderer(4, far=30.0)
    position = np.array([0.0, 0.0, -10.0])
    front = schema.VIEWS.index("front")
    ground_row = 10.0 / 0.75
    for wall, seen in ((40.0, False), (20.0, True)):
        box = np.array([wall, -60.0, -80.0, wall + 5.0, 60.0, 0.0])
        views = _one_box(renderer, position, box)
        depth, semantic, hit = views.depth[0, front], views.semantic[0, front], views.hit[0, front]
        np.testing.assert_allclose(depth[3], ground_row, rtol=1e-5)
        assert (semantic[3] == schema.SEMANTIC_GROUND).all()
        if seen:
            np.testing.assert_allclose(depth[:3], 20.0, atol=1e-4)
            assert (semantic[:3] == schema.SEMANTIC_BUILDING).all() and (hit[:3] == 0).all()
        else:
            assert (depth[:3] == np.float32(30.0)).all()
            assert (semantic[:3] == schema.SEMANTIC_NONE).all() and (hit[:3] == MISS).all()
        depth_u8, semantic_u8 = renderer.uint8_views(1)
        renderer.render_uint8(
            position[None], LEVEL, box[None], np.array([schema.SEMANTIC_BUILDING]), depth_u8, semantic_u8, [0]
        )
        np.testing.assert_array_equal(depth_u8, depth_to_uint8(views.depth))
        np.testing.assert_array_equal(semantic_u8, views.semantic)


@pytest.mark.parametrize("bad_row", [-1, 3])
def test_render_uint8_refuses_rows_outside_the_outputs(bad_row: int) -> None:
    """Output rows must index the ``N`` given rows: ``N`` itself and ``-1`` are refused with a clear error
    (not written past the arrays), and the outputs are left as they were."""
    renderer = Renderer(4)
    depth_u8, semantic_u8 = renderer.uint8_views(3)
    depth_u8[:], semantic_u8[:] = 7, 9
    positions = np.array([[0.0, 0.0, -10.0], [5.0, 0.0, -10.0]])
    quats = yaw_to_quat(np.zeros(2))
    box = np.array([[10.0, -5.0, -20.0, 12.0, 5.0, 0.0]])
    with pytest.raises(ValueError, match="indices of the 3 output rows"):
        renderer.render_uint8(positions, quats, box, np.array([2]), depth_u8, semantic_u8, [0, bad_row])
    assert (depth_u8 == 7).all() and (semantic_u8 == 9).all()
