"""OpenUAV-like instructions: a coarse direction, the yaw angle and the horizontal distance to the trajectory end,
one object caption. The angle is the instruction's first number, the distance its second."""

from __future__ import annotations

import math

import numpy as np

from dynfly.geometry import wrap_angle

TEMPLATE = (
    "There is a target in the {direction} of uav. The target is at a yaw angle of {angle:.1f} degrees from you, "
    "{distance:.0f} meters away. "
    "{caption} Please control the drone and find the target."
)
# eight 45-degree sectors, clockwise from the nose (NED yaw grows clockwise seen from above, i.e. to the right)
_SECTORS = ("front", "right front", "right", "right back", "back", "left back", "left", "left front")


def relative_yaw_deg(start: np.ndarray, start_yaw: float, end: np.ndarray) -> float:
    """Bearing of ``end`` seen from ``start`` (world ``[3]``) relative to the heading ``start_yaw`` (radians),
    degrees in ``[-180, 180)``, positive to the right."""
    bearing = math.atan2(float(end[1] - start[1]), float(end[0] - start[0]))
    return math.degrees(float(wrap_angle(bearing - start_yaw)))


def direction_word(angle_deg: float) -> str:
    """Coarse direction of a relative yaw (degrees, positive right): front, right front, right, ..., left front."""
    return _SECTORS[int(((angle_deg + 22.5) % 360.0) // 45.0)]


def horizontal_distance(start: np.ndarray, end: np.ndarray) -> float:
    """Distance (metres) from ``start`` to ``end`` (world ``[3]``) in the horizontal plane."""
    return math.hypot(float(end[0] - start[0]), float(end[1] - start[1]))


def make_instruction(start: np.ndarray, start_yaw: float, end: np.ndarray, caption: str) -> str:
    """The instruction of an episode starting at ``start`` with heading ``start_yaw`` whose reference ends at
    ``end``; ``caption`` describes the target object."""
    angle = relative_yaw_deg(start, start_yaw, end)
    return TEMPLATE.format(
        direction=direction_word(angle),
        angle=angle,
        distance=horizontal_distance(start, end),
        caption=caption,
    )
