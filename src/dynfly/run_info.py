"""What every run writes beside its outputs: ``metrics.json`` (results, chosen options, seed, git revision)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import Any

from dynfly.atomic import atomic_write_text


def git_revision(where: str | Path | None = None) -> str | None:
    """The commit checked out in the git work tree holding ``where`` (default: the running dynfly's own code,
    whichever directory the run starts from), with ``-dirty`` when tracked files have local changes (untracked
    files, e.g. a new plugin folder, do not count); None outside a git work tree (an installed wheel)."""
    cwd = Path(where) if where is not None else Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return rev.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def hydra_choices() -> dict[str, Any]:
    """The config-group options of the current Hydra run (``head: spline_dit`` ...), empty outside Hydra."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return {}
    choices = dict(HydraConfig.get().runtime.choices)
    return {k: v for k, v in choices.items() if not k.startswith("hydra/") and k != "hydra"}


def _clean(value: Any) -> Any:
    """JSON-safe: tensors -> floats, NaN/Inf -> None."""
    if hasattr(value, "item") and callable(value.item):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def write_metrics(path: str | Path, **fields: Any) -> Path:
    """Write ``metrics.json`` atomically (a partial file is never left behind)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, json.dumps(_clean(fields), indent=2, sort_keys=True))
