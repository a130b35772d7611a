"""dynfly: the motion layer of UAV vision-language navigation (DynFly), trained with Lightning, configured with Hydra.

``dynfly.MotionLayer`` is imported lazily: ``import dynfly`` stays cheap (the Hydra plugin hook imports it).
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["MotionLayer", "__version__"]


def __getattr__(name: str) -> Any:
    if name == "MotionLayer":
        from dynfly.motion_layer import MotionLayer

        return MotionLayer
    raise AttributeError(f"module 'dynfly' has no attribute {name!r}")
