"""Where the goal lies: odometry since the episode start and the numbers of the instruction -> a goal token.

OpenUAV's instructions state the yaw angle (degrees, positive right) from the take-off heading to the trajectory
end ("The target is at a yaw angle of 37.0 degrees from you"); a VLM reads those digits, while hashed word ids
cannot. Together with the odometry (the current position in the start frame and the yaw change since then) the
angle fixes the goal's bearing in the current body frame up to the unknown goal distance. :func:`goal_features`
writes that geometry out as plain features; :class:`GoalEncoder` maps them to one token of width ``dim``.

Every instruction number is read as such an angle (masked where absent). Where the instruction also states the
distance as its second number (the embedded world's "..., 230 meters away"), the first two numbers fix the goal
itself (:func:`stated_goal`): its body-frame position and the distance left are written out too. Frames as in
:mod:`dynfly.data.schema`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from dynfly.data import schema
from dynfly.errors import ConfigError

#: goal distances (metres) at which the bearing from the current pose is written out, see :func:`goal_features`.
DISTANCES: tuple[float, ...] = (25.0, 75.0, 150.0, 300.0)
_PER_NUMBER = 8 + 2 * len(DISTANCES)
#: features of the stated goal, see :func:`goal_features`
STATED_FEATURES = 9
#: metres: the scale of the ``exp(-distance left / NEAR_SCALE)`` feature (when to descend onto the final leg)
NEAR_SCALE = 30.0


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


def stated_goal(odometry: Tensor, numbers: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """The goal the instruction states by its first two numbers, yaw angle ``a`` (degrees, start frame) and horizontal
    distance ``d`` (metres): ``(xy [B, 2], valid [B] bool)``, ``xy = Rz(dyaw)^T (d (cos a, sin a) - p_xy)`` in the
    current heading frame (metres; zero where not valid, i.e. fewer than two numbers)."""
    p, dyaw = odometry[:, :3], odometry[:, 3]
    if numbers.shape[1] < 2:
        return p.new_zeros(len(p), 2), torch.zeros(len(p), dtype=torch.bool, device=p.device)
    valid = mask[:, 0] & mask[:, 1]
    a, d = torch.deg2rad(numbers[:, 0]), numbers[:, 1].clamp(min=0.0)
    gx, gy = d * torch.cos(a) - p[:, 0], d * torch.sin(a) - p[:, 1]
    c, s = torch.cos(dyaw), torch.sin(dyaw)
    xy = torch.stack([c * gx + s * gy, -s * gx + c * gy], dim=-1)
    return xy * valid.unsqueeze(-1).to(xy.dtype), valid


def goal_features(odometry: Tensor, numbers: Tensor, mask: Tensor, scale: float, bands: int) -> Tensor:
    """``[B, 3 + 6 * bands + 4 + K * (8 + 2 * len(DISTANCES)) + STATED_FEATURES]`` features of odometry ``[B, 4]`` (start-frame
    position, metres, and yaw change, radians) and instruction numbers ``[B, K]`` (degrees) with ``mask`` ``[B, K]``.

    Odometry: ``p / scale``, Fourier features ``sin, cos(pi p / (scale 2^j))`` for ``j < bands``, ``sin, cos`` of
    the yaw change, and the start point in the current heading frame (``-Rz(dyaw)^T p_xy / scale``).
    Per number ``a`` (zero where masked): its mask, ``a / 180``, ``sin, cos(a)`` (bearing in the start frame),
    ``sin, cos(a - dyaw)`` (the same direction seen from the current heading), the along- and cross-track position
    on that start ray (``/ scale``; cross-track positive to the ray's left), and ``sin, cos`` of the bearing from
    the current pose to the point at each distance of :data:`DISTANCES` along the ray (the displacement-corrected
    bearing for that goal distance).
    Stated goal (:func:`stated_goal`, zero where not valid): valid, ``d / scale``, its body-frame ``xy / scale``, the
    distance left ``r / scale``, ``sin, cos`` of its bearing, ``exp(-r / NEAR_SCALE)`` and the fraction flown
    ``1 - r / d`` (clamped to ``[-1, 1]``).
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
    xy, valid = stated_goal(odometry, numbers, mask)
    v = valid.to(p.dtype).unsqueeze(-1)
    left = xy.norm(dim=-1, keepdim=True)
    told = numbers[:, 1:2].clamp(min=0.0) if numbers.shape[1] >= 2 else torch.zeros_like(left)
    bearing = torch.atan2(xy[:, 1:], xy[:, :1])
    flown = (1.0 - left / told.clamp(min=1.0)).clamp(-1.0, 1.0)
    near = torch.exp(-left / NEAR_SCALE)
    stated = torch.cat(
        [v, told / scale, xy / scale, left / scale, torch.sin(bearing), torch.cos(bearing), near, flown],
        dim=-1,
    )
    return torch.cat([*feats, per_t.flatten(1), stated * v], dim=1)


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
            raise ConfigError(
                f"front_end goal encoder: odometry_scale must be > 0 and odometry_bands >= 0, "
                f"got {scale!r}, {bands!r}"
            )
        self.numbers, self.scale, self.bands = int(numbers), float(scale), int(bands)
        self.in_dim = 3 + 6 * self.bands + 4 + self.numbers * _PER_NUMBER + STATED_FEATURES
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


#: initial logit of the step toward the stated goal (~0.8 of the weight against a dozen other valid candidates)
STATED_PRIOR = 4.0
#: metres ahead of each candidate target: the expert's local target lies ~5 m ahead (T = 7, r = 4, 1 m spacing).
CANDIDATE_STEP = 5.0


def goal_candidates(odometry: Tensor, numbers: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Candidate local targets ``[B, C, 3]`` (current body frame, metres, level) and their validity ``[B, C]``.

    Candidate 0 is :data:`CANDIDATE_STEP` straight ahead (always valid); candidate 1 the step toward the
    :func:`stated_goal` (valid where stated); then, per instruction number ``a`` (valid where present), the step
    along ``a - dyaw`` and along the bearing to the point at each distance of :data:`DISTANCES` on the start ray
    (as in :func:`goal_features`). ``C = 2 + K * (1 + len(DISTANCES))``.
    """
    p, dyaw = odometry[:, :3], odometry[:, 3:4]
    a = torch.deg2rad(numbers)  # [B, K]
    bearings = [a - dyaw]
    for d in DISTANCES:
        gx, gy = d * torch.cos(a) - p[:, :1], d * torch.sin(a) - p[:, 1:2]
        bearings.append(torch.atan2(gy, gx) - dyaw)
    b = torch.stack(bearings, dim=-1).flatten(1)  # [B, K * (1 + len(DISTANCES))]
    steps = torch.stack([torch.cos(b), torch.sin(b), torch.zeros_like(b)], dim=-1) * CANDIDATE_STEP
    ahead = steps.new_tensor([CANDIDATE_STEP, 0.0, 0.0]).expand(len(b), 1, 3)
    xy, stated_valid = stated_goal(odometry, numbers, mask.bool())
    sb = torch.atan2(xy[:, 1], xy[:, 0])
    toward = (
        torch.stack([torch.cos(sb), torch.sin(sb), torch.zeros_like(sb)], dim=-1)[:, None] * CANDIDATE_STEP
    )
    valid = mask.bool().repeat_interleave(1 + len(DISTANCES), dim=1)
    return (
        torch.cat([ahead, toward, steps], dim=1),
        torch.cat([torch.ones_like(valid[:, :1]), stated_valid[:, None], valid], dim=1),
    )


class CandidateTarget(nn.Module):
    """Context features ``[B, in_dim]`` -> local target ``[B, 3]`` (body frame, metres): a softmax mixture of the
    :func:`goal_candidates` plus a residual (in units of :data:`CANDIDATE_STEP`, e.g. the climb the candidates lack),
    both from one MLP whose output layer starts at zero but for the logit :data:`STATED_PRIOR` of the step toward the
    stated goal (so the untrained target is that step where the instruction states a distance, else the mean of the
    valid candidates). Predicting weights over candidates already in metres lets a small
    network turn the instruction's angle into a target within a few hundred steps."""

    def __init__(self, in_dim: int, hidden: int, numbers: int = schema.INSTRUCTION_NUMBERS_K) -> None:
        super().__init__()
        self.candidates = 2 + numbers * (1 + len(DISTANCES))
        self.net = nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, self.candidates + 3))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)
        with torch.no_grad():
            self.net[-1].bias[1] = (
                STATED_PRIOR  # lean toward the stated goal where the instruction states one
            )

    def forward(self, features: Tensor, odometry: Tensor, numbers: Tensor, mask: Tensor) -> Tensor:
        cand, valid = goal_candidates(odometry, numbers, mask)
        out = self.net(features)
        logits = out[:, : self.candidates].masked_fill(~valid, float("-inf"))
        weights = torch.softmax(logits, dim=-1)
        return (weights.unsqueeze(-1) * cand).sum(1) + CANDIDATE_STEP * out[:, self.candidates :]
