"""The commands that complete a partly failed sweep (``--rerun-missing``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from dynfly.aggregate.overrides import SEED_KEY, Overrides, split_override, without_seed
from hydra_plugins.dynfly_searchpath.config_source import SCHEME as DYNFLY_FILE_SCHEME

#: the entry points a sweep is run with, by Hydra's job name
ENTRY_POINTS = ("train", "evaluate")
#: the schemes of a config folder on disk: Hydra's own, and the one dynfly's apps read their folders through
FILE_SCHEMAS = ("file", DYNFLY_FILE_SCHEME)


def rerun_commands(
    sweep_dir: Path, multirun: DictConfig, incomplete: Sequence[Overrides], entry: str | None = None
) -> list[list[str]]:
    """Commands that run exactly the ``incomplete`` jobs into ``SWEEP_DIR/rerun-<time>-<i>`` (one command per group
    of non-seed overrides, its seeds joined as one sweep; one command in all when the set is a full product),
    with ``python -m ENTRY`` (default: :func:`sweep_entry`)."""
    if not incomplete:
        return []
    job = multirun.hydra.job
    config_dir = _primary_config_dir(multirun)
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S-%f")
    base = ["python", "-m", entry or sweep_entry(multirun)]
    if config_dir:
        base += ["-cd", config_dir]
    base += ["-cn", str(job.config_name), "--multirun"]
    base += [str(o) for o in multirun.hydra.overrides.get("hydra", []) if _kept_in_rerun(str(o))]
    callback = OmegaConf.select(multirun, "hydra.callbacks.aggregate")
    if callback is not None:
        plus = "" if "sweep_dir" in callback else "+"
        base.append(f"{plus}hydra.callbacks.aggregate.sweep_dir={sweep_dir}")
    return [
        [*base, f"hydra.sweep.dir={sweep_dir / f'rerun-{stamp}-{i}'}", *combo]
        for i, combo in enumerate(_as_products(incomplete))
    ]


def _kept_in_rerun(override: str) -> bool:
    """Whether a sweep's hydra override goes into its rerun: not its folders or mode, nor the swept values (the
    rerun names each job's own), but a removed sweep axis (``~hydra.sweeper.params.seed``) stays removed, or the
    sweep file's values for it would be swept again (3 jobs run for 1 missing, none of them the sweep's)."""
    if override.startswith("~hydra.sweeper.params."):
        return True
    return not override.lstrip("+~").startswith(
        ("hydra.sweep.", "hydra.sweeper.params", "hydra.run.", "hydra.mode")
    )


def sweep_entry(multirun: DictConfig) -> str:
    """The entry point that ran the sweep, from Hydra's job name (``dynfly.evaluate`` for an evaluation sweep),
    ``dynfly.train`` when it names neither."""
    name = str(OmegaConf.select(multirun, "hydra.job.name", default="train"))
    return f"dynfly.{name}" if name in ENTRY_POINTS else "dynfly.train"


def _as_products(jobs: Sequence[Overrides]) -> list[Overrides]:
    """Sweep override lists whose cartesian products are exactly ``jobs``."""
    keys = [split_override(o)[0] for o in jobs[0]]
    if all([split_override(o)[0] for o in job] == keys for job in jobs):
        values = [list(dict.fromkeys(job[i] for job in jobs)) for i in range(len(keys))]
        size = math.prod(len(v) for v in values)
        if size == len(set(jobs)):
            return [tuple(_join(v) for v in values)]
    by_group: dict[Overrides, list[str]] = {}
    for job in jobs:
        by_group.setdefault(without_seed(job), []).extend(o for o in job if split_override(o)[0] == SEED_KEY)
    out = []
    for group, seeds in by_group.items():
        out.append(group + ((_join(list(dict.fromkeys(seeds))),) if seeds else ()))
    return out


def _join(overrides: list[str]) -> str:
    """``['seed=0', 'seed=2']`` -> ``'seed=0,2'`` (one override, a sweep when several)."""
    key = overrides[0].partition("=")[0]
    return f"{key}=" + ",".join(o.partition("=")[2] for o in overrides)


def _primary_config_dir(multirun: DictConfig) -> str | None:
    """The folder the sweep's primary config came from: ``-cd`` when given, else the app's config path."""
    listed = OmegaConf.select(multirun, "hydra.runtime.config_sources", default=None) or []
    sources = {str(s.get("provider")): s for s in listed}
    for provider in ("command-line", "main"):
        source = sources.get(provider)
        if source is not None and str(source.get("schema")) in FILE_SCHEMAS:
            path = Path(str(source.get("path")))
            try:
                return str(path.relative_to(Path.cwd()))
            except ValueError:
                return str(path)
    return None
