"""Trajectory heads: the contract and the built-in heads (MLP, B-spline, Spline-DiT, fixed and random baselines)."""

from dynfly.heads.base import TrajectoryHead, pool_context
from dynfly.heads.baselines import FixedHead, RandomHead
from dynfly.heads.bspline import BSplineHead
from dynfly.heads.mlp import MLPHead
from dynfly.heads.spline_dit import SplineDiTHead

__all__ = [
    "BSplineHead",
    "FixedHead",
    "MLPHead",
    "RandomHead",
    "SplineDiTHead",
    "TrajectoryHead",
    "pool_context",
]
