"""Value checks of the detector's frustum in the NED world frame at headings other than north."""

from __future__ import annotations

import math

import numpy as np

from dynfly.geometry import yaw_to_quat
from dynfly.sim.detector import target_visible

EAST = math.pi / 2  # NED: yaw 0 = north (+x), +pi/2 = east (+y)


def _visible(position: list[float], yaw: float, box: list[float]) -> bool:
    quats = yaw_to_quat(np.array([yaw]))
    out = target_visible(np.array([position]), quats, np.array([0]), np.array([box]))
    return bool(out[0])


def test_target_ahead_when_facing_east_is_visible() -> None:
    """Guards the world->body rotation being applied transposed (yaw +90 deg seen as -90 deg)."""
    assert _visible([11.0, -11.0, -5.0], EAST, [10.0, -1.0, -10.0, 12.0, 1.0, 0.0])


def test_target_behind_when_facing_east_is_not_visible() -> None:
    """Guards the detector firing for a target behind the drone at yaw +90 deg."""
    assert not _visible([11.0, 11.0, -5.0], EAST, [10.0, -1.0, -10.0, 12.0, 1.0, 0.0])


def test_target_steeply_above_is_not_visible() -> None:
    """Guards the front frustum accepting points far above its 45 deg half-angle (or the down camera looking up)."""
    assert not _visible([8.0, 0.0, -0.5], 0.0, [10.0, -1.0, -20.0, 12.0, 1.0, 0.0])
