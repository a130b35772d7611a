"""The trained motion layer as a component for any closed-loop evaluator (TravelUAV / AirSim or your own).

``MotionLayer.from_checkpoint(path)`` rebuilds the head (and optionally the front-end) of a dynfly checkpoint from
the resolved config stored in it (``checkpoint["dynfly_config"]``) and loads its ``head.*`` / ``front_end.*``
weights. Frames: waypoints are in the body frame of the current pose (x forward, y right, z down, metres);
:meth:`MotionLayer.to_world` maps them into the world (AirSim NED) with the pose's quaternion ``[x, y, z, w]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from torch import Tensor, nn

from dynfly.build import build_front_end, build_head
from dynfly.front_ends.base import FrontEnd
from dynfly.front_ends.checkpoint import load_prefixed, read_run_checkpoint
from dynfly.geometry import body_to_world
from dynfly.heads.base import TrajectoryHead
from dynfly.types import Intent


class MotionLayer(nn.Module):
    """A trajectory head (+ optionally its front-end) in eval mode, with a plain-tensor interface.

    ``head``: any :class:`~dynfly.heads.base.TrajectoryHead`; ``front_end``: the front-end it was trained with
    (needed by :meth:`plan` only); ``config``: the resolved run config (a dict).
    """

    def __init__(
        self, head: TrajectoryHead, front_end: FrontEnd | None = None, config: dict | None = None
    ) -> None:
        super().__init__()
        self.head, self.front_end = head, front_end
        self.config: dict = dict(config or {})
        self.eval()

    @property
    def horizon(self) -> int:
        return int(self.head.horizon)

    @property
    def context_dim(self) -> int:
        return int(getattr(self.head, "context_dim", self.config.get("front_end", {}).get("context_dim", 0)))

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, map_location: str | torch.device = "cpu", with_front_end: bool = False
    ) -> MotionLayer:
        """The head (and with ``with_front_end`` the front-end) of the dynfly checkpoint at ``path``."""
        config, ckpt = read_run_checkpoint(path, map_location)
        cfg = config_of(config)
        head = build_head(cfg)
        load_prefixed(head, ckpt, "head.", f"ckpt_path={str(path)!r}")
        front_end = None
        if with_front_end:
            front_end = build_front_end(cfg)
            load_prefixed(front_end, ckpt, "front_end.", f"ckpt_path={str(path)!r}")
        layer = cls(head, front_end, config)
        return layer.to(map_location)

    @torch.no_grad()
    def generate(
        self, context: Tensor, target: Tensor, steps: int | None = None, noise: Tensor | None = None
    ) -> Tensor:
        """Waypoints ``[B, T, 3]`` (body frame) for context ``[B, D]`` / ``[B, M, D]`` and local target ``[B, 3]``.

        ``steps``: sampler steps of flow heads (None: the head's default); ``noise``: the initial sampler state
        (e.g. ``[B, n_ctrl, 3]`` for Spline-DiT; None draws it).
        """
        return self.head.generate(Intent(context, target), steps=steps, noise=noise)

    @torch.no_grad()
    def plan(self, batch: dict[str, Tensor], steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Waypoints ``[B, T, 3]`` (body frame) for an observation batch (:mod:`dynfly.data.schema` keys)."""
        if self.front_end is None:
            raise ValueError(
                "MotionLayer.plan needs the front-end: load with from_checkpoint(..., with_front_end=True)"
            )
        intent = self.front_end(batch)
        return self.head.generate(intent.detached_target(), steps=steps, noise=noise)

    @staticmethod
    def to_world(waypoints: Tensor, position: Tensor, quat: Tensor) -> Tensor:
        """Body-frame waypoints ``[B, T, 3]`` of poses ``position [B, 3]`` / ``quat [B, 4]`` (xyzw) -> world NED."""
        return body_to_world(waypoints, position.to(waypoints.dtype), quat.to(waypoints.dtype))


def config_of(config: dict[str, Any] | DictConfig) -> DictConfig:
    """The stored run config as a DictConfig, with ``front_end.checkpoint`` cleared (the weights come from the
    checkpoint itself, and the path it was trained from may not exist here)."""
    cfg = OmegaConf.create(config) if not isinstance(config, DictConfig) else config.copy()
    for key in ("head", "loss", "front_end", "horizon"):
        if key not in cfg:
            raise ValueError(f"dynfly_config: key {key!r} missing (has {sorted(cfg)})")
    if "checkpoint" in cfg.front_end:
        cfg.front_end.checkpoint = None
    return cfg
