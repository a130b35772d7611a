"""The sampler's inference settings (the config's ``inference`` node) and the head attributes they set.

Heads with fast inference paths (the Spline-DiT) take them as constructor arguments, which ``conf/head/*.yaml``
reads from ``inference.*``; :func:`apply_inference_settings` sets them on a built head, as ``python -m
dynfly.evaluate ckpt_path=... inference.dtype=bfloat16`` does for a checkpoint's head.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from dynfly.checks import flag
from dynfly.errors import ConfigError

#: accepted values of ``inference.dtype`` (a head's ``inference_dtype``)
INFERENCE_DTYPES: dict[str, torch.dtype] = {"float32": torch.float32, "bfloat16": torch.bfloat16}
#: ``inference.<key>`` -> the head attribute it sets
INFERENCE_ATTRIBUTES: dict[str, str] = {
    "dtype": "inference_dtype",
    "cuda_graph": "cuda_graph",
    "torch_compile": "torch_compile",
}


#: the value of each setting that asks for no fast path (``train.yaml``'s defaults)
NO_FAST_PATH: dict[str, Any] = {"dtype": "float32", "cuda_graph": False, "torch_compile": False}


def apply_inference_settings(head: nn.Module, settings: Mapping[str, Any] | None) -> dict[str, Any]:
    """Set the non-null ``settings`` (``{dtype, cuda_graph, torch_compile}``) on ``head``; returns those set.

    An unknown key, an unknown dtype, or a setting the head has no attribute for is a :class:`ConfigError` naming
    the setting, its value and the head.
    """
    applied = checked_inference_settings(head, settings)
    for key, value in applied.items():
        setattr(head, INFERENCE_ATTRIBUTES[key], value)
    return applied


def check_fast_paths_asked(head: nn.Module, settings: Mapping[str, Any] | None) -> None:
    """Training's check: the heads that have fast paths read ``inference.*`` from their yaml, a head without one
    reads nothing, so a setting that asks for one (a value other than :data:`NO_FAST_PATH`'s) is the same
    :class:`ConfigError` as in ``python -m dynfly.evaluate``, where it was silently ignored."""
    asked = {k: v for k, v in (settings or {}).items() if k not in NO_FAST_PATH or v != NO_FAST_PATH[k]}
    checked_inference_settings(head, asked)


def checked_inference_settings(head: nn.Module, settings: Mapping[str, Any] | None) -> dict[str, Any]:
    """The non-null ``settings`` checked against ``head`` (see :func:`apply_inference_settings`), as the values
    their attributes take."""
    applied: dict[str, Any] = {}
    for key, value in (settings or {}).items():
        if value is None:
            continue
        if key not in INFERENCE_ATTRIBUTES:
            raise ConfigError(
                f"inference.{key}={value!r}: unknown setting; known: {', '.join(INFERENCE_ATTRIBUTES)}"
            )
        attribute = INFERENCE_ATTRIBUTES[key]
        if not hasattr(head, attribute):
            raise ConfigError(
                f"inference.{key}={value!r}: the {type(head).__name__} has no {attribute} (its sampler has no such "
                "fast path; the Spline-DiT head has)"
            )
        if key == "dtype" and value not in INFERENCE_DTYPES:
            raise ConfigError(f"inference.dtype={value!r}: unknown; known: {', '.join(INFERENCE_DTYPES)}")
        applied[key] = str(value) if key == "dtype" else flag(f"inference.{key}", value)
    return applied
