"""Depth lifting into the body frame against hand-computed points; the gated alignment starts near the identity."""

from __future__ import annotations

import math

import pytest
import torch

from dynfly.data import schema
from dynfly.front_ends.lifting import lift_depth, pixel_rays, view_rotations
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd


def test_view_rotations_point_each_camera_axis():
    rot = view_rotations()
    axis = {v: rot[i] @ torch.tensor([1.0, 0.0, 0.0]) for i, v in enumerate(schema.VIEWS)}
    expected = {
        "front": [1, 0, 0],
        "rear": [-1, 0, 0],
        "left": [0, -1, 0],
        "right": [0, 1, 0],
        "down": [0, 0, 1],
    }
    for v, e in expected.items():
        torch.testing.assert_close(axis[v], torch.tensor(e, dtype=torch.float32))
    # the down camera's image top (-z camera) points forward; every rotation is proper
    torch.testing.assert_close(rot[4] @ torch.tensor([0.0, 0.0, -1.0]), torch.tensor([1.0, 0.0, 0.0]))
    torch.testing.assert_close(torch.linalg.det(rot), torch.ones(5))


def test_lift_pixel_centres_by_hand():
    # 2 x 2 views, FOV 90: f = 1 px, pixel centres at +-0.5 px -> rays (1, +-0.5, +-0.5)
    depth = torch.full((1, 5, 2, 2), 10.0)
    pts = lift_depth(depth, view_rotations(), "planar")
    # front view, top-left pixel: up-left of the optical axis -> body (10, -5, -5)
    torch.testing.assert_close(pts[0, 0, 0, 0], torch.tensor([10.0, -5.0, -5.0]))
    # right view, bottom-right pixel: camera (10, 5, 5) -> body (-5, 10, 5)
    torch.testing.assert_close(pts[0, 3, 1, 1], torch.tensor([-5.0, 10.0, 5.0]))
    # down view, top-left pixel: camera (10, -5, -5) -> body (5, -5, 10)
    torch.testing.assert_close(pts[0, 4, 0, 0], torch.tensor([5.0, -5.0, 10.0]))
    # rear view, top-left: camera (10, -5, -5) -> body (-10, 5, -5)
    torch.testing.assert_close(pts[0, 1, 0, 0], torch.tensor([-10.0, 5.0, -5.0]))
    persp = lift_depth(depth, view_rotations(), "perspective")
    assert torch.allclose(persp.norm(dim=-1), torch.full((1, 5, 2, 2), 10.0))


def test_edge_rays_span_the_fov():
    rays = pixel_rays(1, 1000, 90.0)
    assert math.isclose(float(rays[0, -1, 1]), 1.0, abs_tol=2e-3)  # the image edge is at 45 degrees
    with pytest.raises(ValueError, match="depth_kind"):
        pixel_rays(2, 2, kind="disparity")


def test_gate_starts_near_zero(batch):
    torch.manual_seed(0)
    fe = SpatialFlyFrontEnd(context_dim=32, hidden_dim=32, gate_init=0.0)
    assert torch.equal(fe.align.gate, torch.zeros(32))
    # with a closed gate the context ignores the geometry: changing only the depth of far points (not the
    # depth channel of the semantic tokens, which are the same) leaves the alignment output unchanged
    sem = fe.semantic(batch[schema.SEMANTIC], batch[schema.DEPTH])
    geo = fe.geometry(lift_depth(batch[schema.DEPTH], fe.rotations), batch[schema.DEPTH])
    out_a = fe.align(sem, geo)
    out_b = fe.align(sem, torch.randn_like(geo))  # other geometry (a constant shift the norms would remove)
    torch.testing.assert_close(out_a, out_b)
    assert (
        float(SpatialFlyFrontEnd(context_dim=32, hidden_dim=32).align.gate.detach().abs().max())
        <= 0.01 + 1e-9
    )
