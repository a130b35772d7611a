"""Hydra override strings: parsing, canonical order, the seed axis, and the jobs a sweep expects."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from omegaconf import DictConfig

SEED_KEY = "seed"
Overrides = tuple[str, ...]


def _parser() -> Any:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return OverridesParser.create()


def canonical(overrides: Iterable[str]) -> Overrides:
    """Concrete overrides re-spelt the way Hydra's sweeper spells them (``key=value``), in the given order."""
    parsed = _parser().parse_overrides([str(o) for o in overrides])
    return tuple(f"{o.get_key_element()}={o.get_value_element_as_str()}" for o in parsed)


def split_override(override: str) -> tuple[str, str]:
    """``'+experiment=mlp_head'`` -> ``('experiment', 'mlp_head')``: the key without ``+``/``++``/``~``."""
    key, _, value = override.partition("=")
    return key.lstrip("+~"), value


def without_seed(overrides: Overrides) -> Overrides:
    return tuple(o for o in overrides if split_override(o)[0] != SEED_KEY)


def value_string(value: Any) -> str:
    """A yaml value as it reads in an override (``true``, ``null``, ``0.25``, ``[test_seen,unseen_map]``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, list | tuple):
        return "[" + ",".join(value_string(v) for v in value) + "]"
    return str(value)


def same_value(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        return float(a) == float(b)
    except ValueError:
        return False


def expected_jobs(multirun: DictConfig) -> list[Overrides] | None:
    """The jobs a BasicSweeper multirun launches (each a tuple of overrides), or None for another sweeper."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    sweeper = multirun.hydra.get("sweeper") or {}
    target = str(sweeper.get("_target_", "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"))
    if not target.endswith("BasicSweeper"):
        return None
    params = sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + [str(o) for o in multirun.hydra.overrides.task]
    batches = BasicSweeper.split_arguments(_parser().parse_overrides(arguments), None)
    return [canonical(job) for batch in batches for job in batch]
