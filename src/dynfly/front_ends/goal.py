"""Where the goal lies: odometry since the episode start and the numbers of the instruction -> a goal token.

OpenUAV's instructions state the yaw angle (degrees, positive right) from the take-off heading to the trajectory
end ("The target is at a yaw angle of 37.0 degrees from you"); a VLM reads those digits, while hashed word ids
cannot. Together with the odometry (the current position in the start frame and the yaw change since then) the
angle fixes the goal's bearing in the current body frame up to the unknown goal distance. :func:`goal_features`
writes that geometry out as plain features; :class:`GoalEncoder` maps them to one token of width ``dim``.

Every instruction number is read as such an angle (masked where absent); frames as in :mod:`dynfly.data.schema`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from dynfly.data import schema

#: goal distances (metres) at which the bearing from the current pose is written out, see :func:`goal_features`.
DISTANCES: tuple[float, ...] = (25.0, 75.0, 150.0, 300.0)
_PER_NUMBER = 8 + 2 * len(DISTANCES)


def goal_inputs(batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
    """``(odometry [B, 4], numbers [B, K], mask [B, K] bool)`` of a batch; a clear error names a missing key."""
    missing = [
        k
        for k in (schema.ODOMETRY, schema.INSTRUCTION_NUMBERS, schema.INSTRUCTION_NUMBERS_MASK)
        if k not in batch
    ]
    if missing:
        raise KeyError(
            f"front_end: the batch has no {', '.join(repr(k) for k in missing)} "
            "(observations must come from dynfly.data.episode.make_observation)"
        )
    return (
        batch[schema.ODOMETRY].float(),
        batch[schema.INSTRUCTION_NUMBERS].float(),
        batch[schema.INSTRUCTION_NUMBERS_MASK].bool(),
    )


def goal_features(odometry: Tensor, numbers: Tensor, mask: Tensor, scale: float, bands: int) -> Tensor:
    """``[B, 3 + 6 * bands + 4 + K * (8 + 2 * len(DISTANCES))]`` features of odometry ``[B, 4]`` (start-frame
    position, metres, and yaw change, radians) and instruction numbers ``[B, K]`` (degrees) with ``mask`` ``[B, K]``.

    Odometry: ``p / scale``, Fourier features ``sin, cos(pi p / (scale 2^j))`` for ``j < bands``, ``sin, cos`` of
    the yaw change, and the start point in the current heading frame (``-Rz(dyaw)^T p_xy / scale``).
    Per number ``a`` (zero where masked): its mask, ``a / 180``, ``sin, cos(a)`` (bearing in the start frame),
    ``sin, cos(a - dyaw)`` (the same direction seen from the current heading), the along- and cross-track position
    on that start ray (``/ scale``), and ``sin, cos`` of the bearing from the current pose to the point at each
    distance of :data:`DISTANCES` along the ray (the displacement-corrected bearing for that goal distance).
    """
    p, dyaw = odometry[:, :3], odometry[:, 3:4]
    feats = [p / scale]
    for j in range(bands):
        arg = p * (math.pi / (scale * 2**j))
        feats += [torch.sin(arg), torch.cos(arg)]
    c, s = torch.cos(dyaw), torch.sin(dyaw)
    px, py = p[:, :1], p[:, 1:2]
    feats += [s, c, -(c * px + s * py) / scale, (s * px - c * py) / scale]
    m = mask.to(p.dtype)
    a = torch.deg2rad(numbers) * m  # [B, K]
    ua, va = torch.cos(a), torch.sin(a)  # start-frame unit ray of each number
    per = [m, numbers * m / 180.0, va, ua, torch.sin(a - dyaw), torch.cos(a - dyaw)]
    along, cross = px * ua + py * va, px * va - py * ua
    per += [along / scale, cross / scale]
    for d in DISTANCES:
        gx, gy = d * ua - px, d * va - py  # goal hypothesis minus position, start frame
        bearing = torch.atan2(gy, gx) - dyaw
        per += [torch.sin(bearing), torch.cos(bearing)]
    per_t = torch.stack(per, dim=-1) * m.unsqueeze(-1)  # [B, K, F]
    return torch.cat([*feats, per_t.flatten(1)], dim=1)


class GoalEncoder(nn.Module):
    """Odometry ``[B, 4]`` + instruction numbers ``[B, K]`` / mask -> goal token ``[B, dim]``.

    :func:`goal_features` then ``Linear -> GELU -> Linear -> GELU -> Linear`` (width ``hidden``).
    ``scale`` (metres) normalises positions; ``bands`` Fourier bands of the position; ``numbers`` = K.
    """

    def __init__(
        self,
        dim: int,
        hidden: int = 128,
        numbers: int = schema.INSTRUCTION_NUMBERS_K,
        scale: float = 100.0,
        bands: int = 2,
    ) -> None:
        super().__init__()
        if scale <= 0 or bands < 0:
            raise ValueError(
                f"front_end goal encoder: odometry_scale must be > 0 and odometry_bands >= 0, "
                f"got {scale!r}, {bands!r}"
            )
        self.numbers, self.scale, self.bands = int(numbers), float(scale), int(bands)
        self.in_dim = 3 + 6 * self.bands + 4 + self.numbers * _PER_NUMBER
        self.net = nn.Sequential(
            nn.Linear(self.in_dim, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, dim),
        )

    def forward(self, odometry: Tensor, numbers: Tensor, mask: Tensor) -> Tensor:
        if numbers.shape[-1] != self.numbers or odometry.shape[-1] != 4:
            raise ValueError(
                f"front_end goal encoder: expected odometry [B, 4] and {self.numbers} instruction numbers, "
                f"got odometry {tuple(odometry.shape)}, numbers {tuple(numbers.shape)}"
            )
        return self.net(goal_features(odometry, numbers, mask, self.scale, self.bands))
