"""Plain data types shared by every room of dynfly (no torch modules, no Lightning).

Frames: world is AirSim NED (x north, y east, z down, metres); body is x forward, y right, z down.
Quaternions are ``[x, y, z, w]`` and rotate body vectors into the world frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from torch import Tensor

#: what flies an episode: a batch of samples (``dynfly.data.schema`` keys) -> waypoints ``[B, T, 3]``, body frame
Policy = Callable[[dict[str, Tensor]], Tensor]


@dataclass
class Intent:
    """What a front-end hands to the motion layer.

    context: ``[B, D]`` one embedding per sample, or ``[B, M, D]`` tokens.
    target:  ``[B, 3]`` local 3-D target ``g`` in the current body frame, metres.
    """

    context: Tensor
    target: Tensor

    def detached_target(self) -> Intent:
        """The same intent with the target cut out of the autograd graph."""
        return Intent(self.context, self.target.detach())


@dataclass
class EpisodeLog:
    """One closed-loop episode as flown; every array is in the world frame (NED, metres).

    reference:  ``[G, 3]`` the reference path at ~1 m spacing (its last point is the NE goal).
    target_position: ``[3]`` the target object's position (SR / OSR are measured to it).
    flown:      ``[N, 3]`` the flown positions logged every ~1 m, start included.
    commanded:  ``[M, 3]`` every waypoint the policy commanded, in order (OSR is measured over them).
    stopped:    the stop signal fired (the detector saw the target closer than its range).
    end_reason: one of ``stop``, ``collision``, ``stuck``, ``diverging``, ``step_limit``.
    """

    episode_id: str
    split: str
    difficulty: str
    reference: np.ndarray
    target_position: np.ndarray
    flown: np.ndarray
    commanded: np.ndarray
    stopped: bool
    end_reason: str
    steps: int
    extras: dict = field(default_factory=dict)
